"""Host loss: the loop's host gone mid-move; the emulator's watchdog PLC must kill the
motors on its own within safety.watchdog_timeout_ms, and keep them killed.

In virtual time (the stepped full stack, stepped_faults.HostDiesAt) the property is exact:
for every phase of the last heartbeat against the servo ticks and of the death within the
loop period, the motors are killed T (the timeout) to T + one PLC scan (the emulator scans
its background PLCs every servo tick) of emulator time after the last heartbeat was written,
and not before.

Over real processes (the loop SIGKILLed, the emulator its own process with the real
watchdog PLC) the bounds are physical: the watchdog tripped (P1003) and killed every motor
within its timeout plus a second of emulator time, and the tripped watchdog keeps them
killed. The exact figure is the virtual test's: a loaded machine can stall the loop before the
kill, which moves its last heartbeat an unknown time before any snapshot the test can take.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from dataclasses import dataclass

import pytest
from reliability_helpers import EMULATOR_CONFIG, Control
from stepped_faults import all_killed, host_dies

from umac_ctrl.config import load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.emulator_process import EmulatorProcess

CFG = load_config(EMULATOR_CONFIG)
TIMEOUT_S = CFG.safety.watchdog_timeout_ms * 1e-3
TICK_S = 1.0 / CFG.plant.servo_hz
HEARTBEAT = CFG.safety.heartbeat_var
TRIPPED = 1003  # WD_TRIPPED of firmware/watchdog.pmc
MID_MOVE = 1000  # heartbeat (= loop cycle) at which the real host is killed: 1 s into the cycle
# Physical bound of the real test, in emulator time from the last snapshot before the kill to
# the first one showing the kill: the watchdog's timeout plus a second, which covers this
# test's own polling stalled on a loaded machine and is still short against the 26-s cycle's
# moves (the virtual test holds the exact figure).
SLACK_S = 1.0


# ---------------------------------------------------------------------------------------------
# Virtual time: exact

# Consecutive cycles put the heartbeat at every phase against the 2.2586-kHz servo ticks (a
# quarter of a tick apart); the death falls at several points of the loop period after it.
CYCLES = (100, 101, 102, 103)
PHASES = (0.0, 0.3, 0.6, 0.999)


@pytest.mark.parametrize("phase", PHASES)
@pytest.mark.parametrize("cycle", CYCLES)
def test_host_loss_in_virtual_time(cycle, phase):
    link = host_dies(CFG, cycle, phase)
    emu = link.emulator
    assert link.last_heartbeat == cycle
    assert not all_killed(emu), "killed before the timeout"
    while not all_killed(emu):
        assert emu.time - link.heartbeat_time < TIMEOUT_S, "killed before the timeout"
        emu.advance_ticks(1)
    latency = emu.time - link.heartbeat_time
    # >= T within float rounding of tick counts (113 ticks = 50.03 ms for T = 50 ms).
    assert TIMEOUT_S - 1e-9 <= latency <= TIMEOUT_S + TICK_S, latency
    assert emu.get_var("P", TRIPPED) == 1  # the watchdog did it
    # Latched: an output written now is killed again by the next scan.
    assert emu.command("#1O10") == b"\x06"
    emu.advance_ticks(1)
    assert all_killed(emu), "the tripped watchdog let a motor be re-enabled"


# ---------------------------------------------------------------------------------------------
# Real processes: one SIGKILL, physical bounds

LOOP = """
import sys
from umac_ctrl.config import load_config
from umac_ctrl.runtime.session import run_session
cfg = load_config(sys.argv[1])
result = run_session(cfg, sys.argv[2], expect_emulator=True, log_path=sys.argv[3])
print(result.stop_reason, result.abort_cause, result.loop, flush=True)  # why it ended by itself
"""


@dataclass(frozen=True)
class Trial:
    emu_latency_max_s: float  # first killed snapshot − last snapshot before the kill
    wall_latency_s: float
    last_heartbeat: int  # the heartbeat the host wrote last (read after its death)
    last_logged_cycle: int


def _state_after_ticks(ctl: Control, ticks: int) -> dict:
    """The emulator's state once it has run ``ticks`` more servo ticks (generous deadline)."""
    start = ctl.state()["ticks"]
    deadline = time.monotonic() + 10.0
    while True:
        state = ctl.state()
        if state["ticks"] >= start + ticks:
            return state
        assert time.monotonic() < deadline, "the emulator's servo clock stopped"
        time.sleep(0.005)


def one_trial(emulator: EmulatorProcess, ctl: Control, config, tmp_path, k: int) -> Trial:
    log = tmp_path / f"host{k}.mcap"
    child = subprocess.Popen([sys.executable, "-c", LOOP, str(config),
                              f"udp://{emulator.endpoints['udp']}", str(log)],
                             stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                             stderr=subprocess.PIPE)
    try:
        while True:
            before = ctl.state([HEARTBEAT])
            if before["p"][str(HEARTBEAT)] >= MID_MOVE:
                break
            assert child.poll() is None, child.communicate()
            time.sleep(0.005)
        assert not before["all_killed"]
        wall0 = time.monotonic()
        os.kill(child.pid, signal.SIGKILL)
        child.wait()
        while True:
            now = ctl.state([HEARTBEAT, TRIPPED])
            if now["all_killed"]:
                break
            assert time.monotonic() - wall0 < 10.0, "the watchdog never killed the motors"
            time.sleep(0.002)
        wall = time.monotonic() - wall0
        assert now["p"][str(TRIPPED)] == 1, "the motors were killed, not by the watchdog"
        # Tripped, the watchdog kills on every scan: an output written now does not stick.
        assert "ERR" not in ctl.command("#1O10#2J/")
        assert _state_after_ticks(ctl, 2)["all_killed"], \
            "the tripped watchdog let a motor be re-enabled"
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
        child.stdout.close()
        child.stderr.close()
    # The host died without closing its log: what was flushed must still read back.
    cycles = read_log(log).state["cycle"]
    return Trial(now["time"] - before["time"], wall, int(now["p"][str(HEARTBEAT)]),
                 int(cycles[-1]) if len(cycles) else -1)


def host_loss(tmp_path, trials: int, config=EMULATOR_CONFIG,
              bound_s: float | None = None) -> list[Trial]:
    """``trials`` SIGKILLs of a loop on ``config``; the kill within ``bound_s`` of emulator time
    (default: the config's watchdog timeout + SLACK_S)."""
    cfg = load_config(config)
    if bound_s is None:
        bound_s = cfg.safety.watchdog_timeout_ms * 1e-3 + SLACK_S
    results = []
    for k in range(trials):
        # A fresh emulator per trial: the start-up check wants the machine at the start pose.
        with EmulatorProcess(config, tcp=False, udp=True) as emu, \
                Control(emu.endpoints["control"]) as ctl:
            results.append(one_trial(emu, ctl, config, tmp_path, k))
    worst_emu = max(r.emu_latency_max_s for r in results)
    worst_wall = max(r.wall_latency_s for r in results)
    print(f"\nhost loss, {trials} trials: watchdog kill within {worst_emu * 1e3:.1f} ms emulator "
          f"time of the last snapshot before the kill, {worst_wall * 1e3:.1f} ms wall, worst case")
    for r in results:
        assert r.emu_latency_max_s <= bound_s, r
        # docs/DESIGN.md: a crash loses at most one second of the log (logging.flush_interval_s
        # is 0.5 s); counted from the last heartbeat the host actually wrote.
        assert r.last_logged_cycle >= r.last_heartbeat - cfg.loop.rate_hz * 1.0, r
    return results


def test_host_killed_mid_move_watchdog_kills_motors(tmp_path, smoke_config):
    # The smoke config's 500-ms watchdog and relaxed limits: a loaded machine's stalls must not
    # end the run before the kill (the 50-ms figure is the virtual test's and -m realtime's).
    host_loss(tmp_path, 1, smoke_config)


@pytest.mark.slow
def test_host_killed_mid_move_watchdog_kills_motors_20_trials(tmp_path):
    host_loss(tmp_path, 20)


@pytest.mark.realtime
def test_host_loss_latency_on_an_idle_machine(tmp_path):
    # The figure of the README: within T + a scan + 10 ms of polling from the last snapshot
    # before the kill, which holds only when nothing stalls the loop, the emulator or the test.
    host_loss(tmp_path, 5, bound_s=TIMEOUT_S + 2 * TICK_S + 0.01)
