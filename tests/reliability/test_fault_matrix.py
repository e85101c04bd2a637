"""The fault matrix: every transport × every fault the emulator can inject, through a real
`umac-ctrl dry-run` process (see fault_harness).

Each cell states the designed outcome and asserts it: either tolerated (the run completes,
exit 0, the failures counted) or detected (exit 1 within a stated number of cycles, the stop
reason in --json and in the log's stop event). Every cell also asserts: no traceback on stderr,
the log complete and read back, and the motors killed in the emulator at the end (read through
its control endpoint) where the emulator is still there to ask. Cells where the code does not
do what is designed are strict xfails naming the defect, so a fix turns them into failures to
be removed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pytest
from fault_harness import (
    CFG,
    FaultedDryRun,
    Outcome,
    kill_emulator,
    plc_kill,
    pulse_faults,
    set_faults,
)
from reliability_helpers import Control

DURATION = 2.0
MAX_FAIL = CFG.safety.max_comm_failures
# The fault is applied between two cycles and its start is read back a moment later, so the
# count of cycles from it to the stop may include one or two cycles run before it took effect.
SLACK = 2
COMM_BOUND = MAX_FAIL + SLACK
CORRUPT_BOUND = 3 * MAX_FAIL  # some corrupted replies still parse (a flipped digit)
# A flipped byte that still parses is caught by a plausibility check instead of the parser.
CORRUPT_CAUSES = ("comm_failures", "heartbeat_echo", "following_error", "joint_limit")


@dataclass(frozen=True)
class Fault:
    name: str
    inject: Callable[[Control, int], None]
    tolerated: bool
    causes: tuple[str, ...] = ("comm_failures",)
    bound: int = COMM_BOUND
    emulator_survives: bool = True


FAULTS = {
    "drop": Fault("dropped replies (5 %)", set_faults(drop=0.05), tolerated=True),
    "delay": Fault("delay 5 ms (beyond the 1-ms cycle)", set_faults(delay_ms=5.0),
                   tolerated=True),
    "delay-timeout": Fault("delay 40 ms (beyond the 20-ms timeout)",
                           set_faults(delay_ms=40.0), tolerated=False),
    "corrupt": Fault("corrupted bytes (every reply)", set_faults(corrupt=1.0), tolerated=False,
                     causes=CORRUPT_CAUSES, bound=CORRUPT_BOUND),
    "truncate": Fault("truncated replies", set_faults(truncate=1.0), tolerated=False),
    "duplicate": Fault("duplicated replies", set_faults(duplicate=1.0), tolerated=True),
    "stale": Fault("reply to the previous request", set_faults(stale=1.0), tolerated=False,
                   causes=("heartbeat_echo",)),
    "stall": Fault("silent controller", set_faults(stall=True), tolerated=False),
    "close": Fault("connection closed (TCP)", pulse_faults(0.05, close_after=1),
                   tolerated=True),
    "kill-emulator": Fault("emulator process killed", kill_emulator, tolerated=False,
                           emulator_survives=False),
    "plc-kill": Fault("PLC-side kill while running", plc_kill, tolerated=False,
                      causes=("motors_killed",)),
}
TRANSPORTS = ("udp", "tcp", "serial")

DEFECTS = {
    ("serial", "delay-timeout"): "serial: a reply later than the timeout arrives after the "
    "resync's quiet period and is taken for the next request's reply; the run goes on",
    ("serial", "corrupt"): "serial: each failed exchange costs a ^X resync of ~0.2 s, so a "
    "link answering only garbage is often not stopped within the bound (the run may even "
    "complete)",
    ("serial", "kill-emulator"): "serial_link._recv_raw lets OSError (EIO from in_waiting on a "
    "closed pty) escape as a non-PmacCommError: traceback, no --json (when the hang-up lands "
    "inside a request; test_link_loss reproduces it deterministically)",
    **{(t, "stale"): "replies one request old are accepted: the echo then lags by one more "
       "cycle, far inside heartbeat_echo_max_lag (no request tag on the wire)"
       for t in TRANSPORTS},
    **{(t, "plc-kill"): "the loop does not notice that the controller killed its motors: the "
       "next #nO re-enables them in open loop and the run completes" for t in TRANSPORTS},
}
# Defects that show only in some runs (timing): not strict, or the cell would be flaky.
# The serial hang-up is reproduced deterministically in test_link_loss.
INTERMITTENT = {("serial", "kill-emulator"), ("serial", "corrupt")}
CELLS = [(t, f) for t in TRANSPORTS for f in FAULTS if not (f == "close" and t != "tcp")]


def _warmup(transport: str) -> int:
    return 60 if transport == "serial" else 300  # about 0.3 s into the run


def check_common(out: Outcome, fault: Fault) -> None:
    assert "Traceback" not in out.stderr, out.stderr
    assert out.result is not None, out.stderr
    assert out.log is not None and out.log.complete
    assert out.log.stop_reason == out.stop_reason
    assert out.log.cycles == out.result["loop"]["cycles"]
    assert out.log.events[-2]["message"] == f"stopped: {out.stop_reason}"
    if fault.emulator_survives:
        assert out.motors_killed, out.last_state
    else:
        assert "relying on the watchdog PLC" in out.stop_reason


def check_tolerated(out: Outcome) -> None:
    # While the fault lasts, the reply to the stop path's kill may be lost too; the kill still
    # reached the controller (asserted in check_common) and the reason says so.
    assert out.exit_code == 0 and out.stop_reason.split(";")[0] == "completed", out.stop_reason
    failures = out.result["loop"]["comm_failures"]
    assert failures == int(out.log.loop["comm_fail"].sum())
    assert failures < out.result["loop"]["cycles"] // 10


def check_detected(out: Outcome, fault: Fault) -> None:
    assert out.exit_code == 1, out.stop_reason
    assert any(out.stop_reason.startswith(f"abort: {c}") for c in fault.causes), out.stop_reason
    assert out.cycles_to_stop() <= fault.bound, out.cycles_to_stop()


def check_no_reenable(out: Outcome) -> None:
    """Once the controller killed the motors, no later snapshot shows them enabled."""
    killed = [s["all_killed"] for s in out.states]
    first = killed.index(True) if True in killed else len(killed)
    assert all(killed[first:]), "the host re-enabled motors the controller had killed"


def run_cell(tmp_path, transport: str, name: str) -> Outcome:
    fault = FAULTS[name]
    out = FaultedDryRun(tmp_path, transport, DURATION).run(fault.inject, _warmup(transport))
    check_common(out, fault)
    if name == "plc-kill":
        check_no_reenable(out)
    if fault.tolerated:
        check_tolerated(out)
        if name == "drop":
            assert out.comm_failures_after_injection() > 0
        if name == "delay":
            assert out.result["loop"]["missed"] > 0
    else:
        check_detected(out, fault)
    return out


def _params():
    for t, f in CELLS:
        strict = (t, f) not in INTERMITTENT
        marks = [pytest.mark.xfail(strict=strict, reason=DEFECTS[t, f])] \
            if (t, f) in DEFECTS else []
        yield pytest.param(t, f, id=f"{t}-{f}", marks=marks)


@pytest.mark.parametrize(("transport", "name"), list(_params()))
def test_fault_matrix(tmp_path, transport, name):
    run_cell(tmp_path, transport, name)


@pytest.mark.slow
@pytest.mark.parametrize("repeat", range(5))
@pytest.mark.parametrize(("transport", "name"), [c for c in CELLS if c not in DEFECTS])
def test_fault_matrix_repeated(tmp_path, transport, name, repeat):
    run_cell(tmp_path, transport, name)
