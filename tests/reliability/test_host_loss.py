"""Host loss: the loop process SIGKILLed mid-move; the emulator's watchdog PLC must kill the
motors on its own within safety.watchdog_timeout_ms, and keep them killed.

The latency is bracketed in emulator time (servo ticks / servo clock) by the last snapshot
before the kill and the first snapshot showing every motor killed, and asserted against the
timeout plus one servo-tick scan; the wall-clock latency is reported, not asserted.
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

from umac_ctrl.config import load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.emulator_process import EmulatorProcess

CFG = load_config(EMULATOR_CONFIG)
TIMEOUT_S = CFG.safety.watchdog_timeout_ms * 1e-3
SCAN_S = 2.0 / CFG.plant.servo_hz  # the PLC sees the timer expire within a tick or two
HEARTBEAT = CFG.safety.heartbeat_var
MID_MOVE = 1000  # heartbeat (= loop cycle) at which the host is killed: 1 s into the cycle

LOOP = """
import sys
from umac_ctrl.config import load_config
from umac_ctrl.runtime.session import run_session
cfg = load_config(sys.argv[1])
run_session(cfg, sys.argv[2], expect_emulator=True, log_path=sys.argv[3])
"""


@dataclass(frozen=True)
class Trial:
    emu_latency_max_s: float  # first killed snapshot − last snapshot before the kill
    emu_latency_min_s: float  # last unkilled snapshot after the kill − the same start
    wall_latency_s: float
    last_logged_cycle: int


def one_trial(emulator: EmulatorProcess, ctl: Control, tmp_path, k: int) -> Trial:
    log = tmp_path / f"host{k}.mcap"
    child = subprocess.Popen([sys.executable, "-c", LOOP, str(EMULATOR_CONFIG),
                              f"udp://{emulator.endpoints['udp']}", str(log)],
                             stdin=subprocess.DEVNULL, stdout=subprocess.DEVNULL,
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
        last_alive = before
        while True:
            now = ctl.state()
            if now["all_killed"]:
                break
            last_alive = now
            assert time.monotonic() - wall0 < 5.0, "the watchdog never killed the motors"
        wall = time.monotonic() - wall0
        # Tripped, the watchdog kills on every scan: an output written now does not stick.
        assert "ERR" not in ctl.command("#1O10#2J/")
        time.sleep(0.02)
        assert ctl.state()["all_killed"], "the tripped watchdog let a motor be re-enabled"
    finally:
        if child.poll() is None:
            child.kill()
        child.wait()
        child.stderr.close()
    # The host died without closing its log: what was flushed must still read back.
    cycles = read_log(log).state["cycle"]
    return Trial(now["time"] - before["time"], last_alive["time"] - before["time"], wall,
                 int(cycles[-1]) if len(cycles) else -1)


def host_loss(tmp_path, trials: int) -> list[Trial]:
    results = []
    for k in range(trials):
        # A fresh emulator per trial: the start-up check wants the machine at the start pose.
        with EmulatorProcess(EMULATOR_CONFIG, tcp=False, udp=True) as emu, \
                Control(emu.endpoints["control"]) as ctl:
            results.append(one_trial(emu, ctl, tmp_path, k))
    worst_emu = max(r.emu_latency_max_s for r in results)
    worst_wall = max(r.wall_latency_s for r in results)
    print(f"\nhost loss, {trials} trials: watchdog kill within {worst_emu * 1e3:.1f} ms emulator "
          f"time (bracket low {min(r.emu_latency_min_s for r in results) * 1e3:.1f} ms), "
          f"{worst_wall * 1e3:.1f} ms wall, worst case")
    for r in results:
        assert r.emu_latency_max_s <= TIMEOUT_S + SCAN_S + 0.01, r
        # Not earlier than the timeout allows (the last heartbeat came at most one loop
        # cycle before the first snapshot): the PLC's timeout did it, not something else.
        assert r.emu_latency_max_s >= TIMEOUT_S - 2e-3, r
        # DESIGN.md: a crash loses at most one second of the log.
        assert r.last_logged_cycle >= MID_MOVE - CFG.loop.rate_hz * 1.0, r
    return results


def test_host_killed_mid_move_watchdog_kills_motors(tmp_path):
    host_loss(tmp_path, 3)


@pytest.mark.slow
def test_host_killed_mid_move_watchdog_kills_motors_20_trials(tmp_path):
    host_loss(tmp_path, 20)
