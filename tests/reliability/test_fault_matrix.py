"""The fault matrix in virtual time: every fault the emulator can inject, through the stepped
full stack (stepped_faults), at the Ethernet loops' 1 kHz (IFTSTSMC) and at the serial loop's
200 Hz (PD).

Each cell states the designed outcome and asserts it to the cycle: either tolerated (the run
completes, exit 0, the failures counted) or detected (exit 1 after exactly the stated number of
cycles from the first faulted one, the stop reason in the result and in the log's stop event).
The runs are deterministic for the config's seed, so the counts are exact; where a count is a
consequence of the design (a timeout per cycle, a reply per delay) it is computed, not copied.
Every cell also asserts: the log complete and read back, its last `stopped:` event equal to the
result's stop reason, and every motor killed in the emulator at the end (when it is still there).

Over real sockets and processes: test_fault_matrix_sockets.py (the TCP close in the default
run, where the fault lives in the socket layer; the whole matrix with -m slow).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import pytest
from stepped_faults import (
    CFG,
    Inject,
    VirtualOutcome,
    emulator_gone,
    faulted_run,
    plc_kill,
    set_faults,
)

from umac_ctrl.config import override

DURATION = 0.4  # virtual seconds
MAX_FAIL = CFG.safety.max_comm_failures
TIMEOUT_MS = CFG.transport.timeout_ms
# Corrupted replies: measured 16 cycles to the abort; replies that still parse may delay it,
# never by more than a few runs of failures.
CORRUPT_BOUND = 4 * MAX_FAIL


@dataclass(frozen=True)
class Loop:
    """A loop configuration of the matrix, with its fault's start and its delay cell."""

    cfg: object
    after: int  # the fault is applied once this cycle is done (0.1 s into the run)
    delay_ms: float  # beyond the loop period, within the transport timeout

    @property
    def period_s(self) -> float:
        return 1.0 / self.cfg.loop.rate_hz


LOOPS = {
    "1kHz": Loop(CFG, 100, 5.0),
    "200Hz-pd": Loop(override(override(CFG, "loop.rate_hz", 200.0), "controller.name", "pd"),
                     20, 15.0),
}


@dataclass(frozen=True)
class Fault:
    inject: Inject | None  # None: the loop's delay cell
    tolerated: bool
    cause: str = "comm_failures"
    # Cycles from the first faulted one to the stop, per loop (detected faults; None: not a
    # design figure, see "corrupt").
    to_stop: dict[str, int] | None = None
    emulator_survives: bool = True
    times_out: bool = False  # no reply ever comes in time: each failure waits out the timeout


EVERY_FAILS = {"1kHz": MAX_FAIL, "200Hz-pd": MAX_FAIL}  # every faulted exchange fails
FAULTS = {
    "drop": Fault(set_faults(drop=0.05), tolerated=True),
    "delay": Fault(None, tolerated=True),
    "delay-timeout": Fault(set_faults(delay_ms=2 * TIMEOUT_MS), tolerated=False,
                           to_stop=EVERY_FAILS, times_out=True),
    # Some corrupted replies still parse (a flipped digit) and restart the failure count, so
    # when the fifth failure in a row comes depends on the replies' digits (16 cycles at both
    # rates with this seed and this plant): check_comm_abort asserts it to the cycle, and
    # CORRUPT_BOUND bounds it.
    "corrupt": Fault(set_faults(corrupt=1.0), tolerated=False),
    "truncate": Fault(set_faults(truncate=1.0), tolerated=False, to_stop=EVERY_FAILS),
    # A duplicate arrives with its original and is discarded before the next request.
    "duplicate": Fault(set_faults(duplicate=1.0), tolerated=True),
    # The heartbeat read back at the end of each reply ties it to its request.
    "stale": Fault(set_faults(stale=1.0), tolerated=False, to_stop=EVERY_FAILS),
    "stall": Fault(set_faults(stall=True), tolerated=False, to_stop=EVERY_FAILS,
                   times_out=True),
    "emulator-gone": Fault(emulator_gone, tolerated=False, to_stop=EVERY_FAILS,
                           emulator_survives=False, times_out=True),
    # The amplifier bits are read before the line's #nO writes. The PLC is downloaded before
    # the first faulted cycle's request and scans in the servo ticks after it, so the second
    # faulted cycle's line reads the kill.
    "plc-kill": Fault(plc_kill, tolerated=False, cause="motors_killed",
                      to_stop={"1kHz": 2, "200Hz-pd": 2}),
}
# The seeded drop cells: every dropped reply is one failed cycle, none is fatal.
DROPPED = {"1kHz": 7, "200Hz-pd": 2}
CELLS = [(loop, name) for loop in LOOPS for name in FAULTS]


def check_common(out: VirtualOutcome, fault: Fault) -> None:
    result, log = out.result, out.log
    assert log.complete
    assert log.stop_reason == result.stop_reason
    assert log.cycles == result.loop["cycles"]
    assert log.events[-2]["message"] == f"stopped: {result.stop_reason}"
    if fault.emulator_survives:
        assert out.motors_killed
    else:
        assert not out.motors_killed  # nothing reached it: its clock stopped with it
        assert result.stop_reason.endswith("relying on the watchdog PLC"), result.stop_reason


def check_tolerated(out: VirtualOutcome) -> None:
    result = out.result
    assert result.exit_code == 0 and result.stop_reason == "completed", result.stop_reason
    failures = result.loop["comm_failures"]
    assert failures == int(out.log.loop["comm_fail"].sum()) == out.failures_after_injection
    assert failures < result.loop["cycles"] // 10


def check_timeouts(out: VirtualOutcome, loop: Loop) -> None:
    """Each failed cycle waits out its request's timeout and then its resync FLUSH's, in
    virtual time: the fifth failure's cycle starts 4 · 2 timeouts after the first's."""
    last = int(out.log.state["cycle"][-1])
    per_failure = round(2 * TIMEOUT_MS * 1e-3 / loop.period_s)
    assert last - out.link.inject_cycle == (MAX_FAIL - 1) * per_failure


def check_detected(out: VirtualOutcome, fault: Fault, loop: str) -> None:
    result = out.result
    assert result.exit_code == 1 and result.aborted, result.stop_reason
    assert result.abort_cause == fault.cause, result.stop_reason
    assert result.stop_reason.startswith(f"abort: {fault.cause}: ")
    if fault.to_stop is not None:
        assert out.cycles_to_stop == fault.to_stop[loop]
    else:
        assert out.cycles_to_stop <= CORRUPT_BOUND
    if fault.cause == "comm_failures":
        check_comm_abort(out)


def check_comm_abort(out: VirtualOutcome) -> None:
    """The abort comes with the max_comm_failures-th failure in a row, not one cycle earlier
    or later: the faulted cycles end in exactly one such run."""
    cycles = out.log.state["cycle"]
    failed = out.log.loop["comm_fail"][cycles >= out.link.inject_cycle].astype(bool).tolist()
    runs, streak = [], 0
    for f in failed:
        streak = streak + 1 if f else 0
        runs.append(streak)
    assert runs[-1] == MAX_FAIL and max(runs[:-1], default=0) < MAX_FAIL, runs


def check_no_reenable(out: VirtualOutcome) -> None:
    """Once the controller killed the motors, the host re-enables them only with the one line
    that read the kill (its #nO writes follow the amplifier reads), until the stop's ^K."""
    killed = [k for _, k in out.states]
    assert True in killed
    last_cycle = int(out.log.state["cycle"][-1])
    for heartbeat, all_killed in out.states[killed.index(True):]:
        assert all_killed or heartbeat == last_cycle, \
            "the host re-enabled motors the controller had killed"


def check_delay(out: VirtualOutcome, loop: Loop) -> None:
    """Each cycle waits for its reply, then skips the deadlines that passed meanwhile: one
    cycle per delay from the fault to the end, the rest counted as missed."""
    delay_s = loop.delay_ms * 1e-3
    remaining_s = DURATION - out.link.inject_cycle * loop.period_s
    assert out.cycles_to_stop == math.ceil(remaining_s / delay_s - 1e-9)
    n_cycles = round(DURATION / loop.period_s)
    assert out.result.loop["missed"] == n_cycles - out.result.loop["cycles"] > 0


@pytest.mark.parametrize(("loop", "name"), CELLS, ids=[f"{lp}-{f}" for lp, f in CELLS])
def test_fault_matrix(tmp_path, loop, name):
    lp, fault = LOOPS[loop], FAULTS[name]
    inject = fault.inject or set_faults(delay_ms=lp.delay_ms)
    out = faulted_run(lp.cfg, tmp_path, inject, lp.after, DURATION,
                      watch=name == "plc-kill")
    check_common(out, fault)
    if fault.tolerated:
        check_tolerated(out)
    else:
        check_detected(out, fault, loop)
    if fault.times_out:
        check_timeouts(out, lp)
    if name == "drop":
        assert out.failures_after_injection == DROPPED[loop]
    elif name == "delay":
        check_delay(out, lp)
    elif name == "duplicate":
        assert out.result.loop["cycles"] == round(DURATION / lp.period_s)  # costs no time
    elif name == "plc-kill":
        check_no_reenable(out)


def test_a_faulted_cell_is_repeatable(tmp_path):
    """Same seed, same fault, same cycle: the same run, bit for bit."""
    lp = LOOPS["1kHz"]
    a, b = (faulted_run(lp.cfg, tmp_path / d, set_faults(corrupt=1.0), lp.after, 0.15)
            for d in "ab")
    assert a.result.stop_reason == b.result.stop_reason
    assert (a.log.state["q"] == b.log.state["q"]).all()
    assert (a.log.loop["comm_fail"] == b.log.loop["comm_fail"]).all()


def test_the_heartbeat_is_the_cycle(tmp_path):
    """The harness's fault start is read from the heartbeat: it must be the loop's cycle."""
    lp = LOOPS["1kHz"]
    out = faulted_run(lp.cfg, tmp_path, lambda link: None, lp.after, 0.15)
    assert out.link.inject_cycle == lp.after + 1
    assert out.link.heartbeat() == out.log.state["cycle"][-1]
