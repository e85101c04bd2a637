"""The fault matrix over real sockets: every transport × every fault the emulator can inject,
through a real `umac-ctrl dry-run` process (see fault_harness).

The logic of every cell is asserted exactly, in virtual time, by test_fault_matrix.py. Here the
default run keeps only the TCP close, whose fault lives in the socket layer (the connection
drops and the client reconnects); the whole matrix, with wall-clock bounds that a busy machine
can break, runs by hand with ``-m realtime`` (five times over with ``-m "slow and realtime"``).

Each cell states the designed outcome and asserts it: either tolerated (the run completes,
exit 0, the failures counted) or detected (exit 1 within a stated number of cycles, the stop
reason in --json and in the log's stop event). Every cell also asserts: no traceback on stderr,
the log complete and read back, and the motors killed in the emulator at the end (read through
its control endpoint) where the emulator is still there to ask.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import pytest
from fault_harness import (
    CFG,
    HEARTBEAT,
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
# A fault whose start cannot be read back (the emulator killed) counts from the first failed
# exchange; its heartbeat is read just before it, and on a loaded machine the kill takes
# effect some cycles later: 100 cycles is 0.1 s at 1 kHz.
ONSET_CYCLES = 100
# Some corrupted replies still parse (a flipped digit) and restart the failure count, so the
# stop comes after a random number of cycles. In 112 runs over UDP and TCP (2026-12-18): median
# 9-13, 6 % over 20, 1.2 % over 40, at most 55; each 20 further cycles leave about a fifth of
# the runs still going, so 150 is passed less than once in 100,000 runs. A loop that never stopped
# would run all of the faulted 1.7 s. (In virtual time, 100 starting cycles: at most 26.)
CORRUPT_BOUND = 30 * MAX_FAIL
# A flipped byte that still parses is caught by a plausibility check instead of the parser;
# an amplifier bit flipped from 1 to 0 reads as a kill by the controller (a safe false alarm).
CORRUPT_CAUSES = ("comm_failures", "heartbeat_echo", "following_error", "joint_limit",
                  "motors_killed")


@dataclass(frozen=True)
class Fault:
    name: str
    inject: Callable[[Control, int], None]
    tolerated: bool
    causes: tuple[str, ...] = ("comm_failures",)
    bound: int = COMM_BOUND
    emulator_survives: bool = True
    start_read_back: bool = True  # else the bound counts from the first failed exchange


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
    # The heartbeat read back at the end of each reply ties it to its request.
    "stale": Fault("reply to the previous request", set_faults(stale=1.0), tolerated=False),
    "stall": Fault("silent controller", set_faults(stall=True), tolerated=False),
    "close": Fault("connection closed (TCP)", pulse_faults(0.05, close_after=1),
                   tolerated=True),
    "kill-emulator": Fault("emulator process killed", kill_emulator, tolerated=False,
                           bound=MAX_FAIL, emulator_survives=False, start_read_back=False),
    # The amplifier bits are read before the line's #nO writes: the first cycle after the
    # PLC's scan sees the kill. The PLC is downloaded and enabled through the control socket
    # while the loop runs, so its first scan lands a cycle or two after the fault's start.
    "plc-kill": Fault("PLC-side kill while running", plc_kill, tolerated=False,
                      causes=("motors_killed",), bound=3 + SLACK),
}
TRANSPORTS = ("udp", "tcp", "serial")

# Designed outcomes that are neither "tolerated" nor "detected within a bound of cycles".
SLOW = {
    # Each failed exchange costs a ^X resync with a ~0.2-s quiet period, so the loop runs only
    # ~4 cycles a second; five failures in a row take over a second of the 1.7-s faulted run,
    # and a corrupted reply that still parses restarts the count. Designed: the link is
    # degraded (most cycles fail), the run ends safely either by an abort or by its end.
    ("serial", "corrupt"),
}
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
        # The dry-run stops its emulator right after the stop path; when a loaded machine keeps
        # this watcher from its last moments, the stop reason is the evidence: it names every
        # kill the controller did not acknowledge.
        assert out.motors_killed or ";" not in out.stop_reason, out.last_state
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
    if fault.start_read_back:
        assert out.cycles_to_stop() <= fault.bound, out.cycles_to_stop()
        return
    first = out.first_failure_cycle()
    assert first is not None and first - out.inject_cycle <= ONSET_CYCLES, first
    assert out.cycles_to_stop(first) <= fault.bound, out.cycles_to_stop(first)


def check_slow(out: Outcome, fault: Fault) -> None:
    if out.exit_code == 1:
        assert any(out.stop_reason.startswith(f"abort: {c}") for c in fault.causes), \
            out.stop_reason
    else:
        assert out.stop_reason.split(";")[0] == "completed", out.stop_reason
    assert out.comm_failures_after_injection() > 0


def check_no_reenable(out: Outcome) -> None:
    """Once the controller killed the motors, the host re-enables them only with the one line
    that read the kill (its #nO writes follow the amplifier reads), until the stop's ^K."""
    killed = [s["all_killed"] for s in out.states]
    first = killed.index(True) if True in killed else len(killed)
    last_cycle = int(out.log.state["cycle"][-1])
    for s in out.states[first:]:
        assert s["all_killed"] or s["p"][str(HEARTBEAT)] == last_cycle, \
            "the host re-enabled motors the controller had killed"


def run_cell(tmp_path, transport: str, name: str, config=None) -> Outcome:
    fault = FAULTS[name]
    out = FaultedDryRun(tmp_path, transport, DURATION, config).run(fault.inject,
                                                                   _warmup(transport))
    check_common(out, fault)
    if name == "plc-kill":
        check_no_reenable(out)
    if (transport, name) in SLOW:
        check_slow(out, fault)
    elif fault.tolerated:
        check_tolerated(out)
        if name == "drop":
            assert out.comm_failures_after_injection() > 0
        if name == "delay":
            assert out.result["loop"]["missed"] > 0
    else:
        check_detected(out, fault)
    return out


def test_tcp_close_reconnects(tmp_path, smoke_config):
    # The smoke config's relaxed limits: "completes" must not depend on this machine's load.
    run_cell(tmp_path, "tcp", "close", smoke_config)


@pytest.mark.realtime
@pytest.mark.parametrize(("transport", "name"), CELLS, ids=[f"{t}-{f}" for t, f in CELLS])
def test_fault_matrix(tmp_path, transport, name):
    run_cell(tmp_path, transport, name)


@pytest.mark.slow
@pytest.mark.realtime
@pytest.mark.parametrize("repeat", range(5))
@pytest.mark.parametrize(("transport", "name"), CELLS, ids=[f"{t}-{f}" for t, f in CELLS])
def test_fault_matrix_repeated(tmp_path, transport, name, repeat):
    run_cell(tmp_path, transport, name)
