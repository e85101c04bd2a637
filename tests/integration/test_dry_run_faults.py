"""A signal to the loop's process: the loop in a child process in real time over UDP against a
separate emulator process; SIGTERM or SIGINT one second into the run must end it with every
motor killed in the emulator (read back through its control endpoint) and a closed log naming
the signal.

The abort causes the emulator can provoke (a stalled or corrupting link, a joint past its limit,
a following error, the echo stopping, a NaN in the plant, dropped replies) are asserted in
virtual time, exactly: tests/runtime/test_stepped.py and tests/reliability/test_fault_matrix.py.
"""

from __future__ import annotations

import signal
import subprocess
import sys
import time

import pytest

from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.emulator_process import EmulatorProcess


def _all_killed(emu: EmulatorProcess, within_s: float = 5.0) -> bool:
    # When the link is broken the kill cannot be confirmed by a reply; the emulator executes
    # it anyway, or its watchdog PLC kills the motors once the heartbeat stops.
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        if emu.control({"cmd": "state"})["all_killed"]:
            return True
        time.sleep(0.02)
    return False


CHILD = """
import json, sys
from umac_ctrl.config import load_config
from umac_ctrl.runtime.session import run_session
cfg = load_config(sys.argv[1])
r = run_session(cfg, sys.argv[2], expect_emulator=True, duration=20.0, log_path=sys.argv[3],
                on_stats=lambda s: print("tick", flush=True))
print(json.dumps({"stop_reason": r.stop_reason, "exit": r.exit_code}), flush=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_loop_process_kills_every_motor(tmp_path, smoke_config, sig):
    log = tmp_path / "run.mcap"
    with EmulatorProcess(smoke_config, tcp=False, udp=True) as emulator:
        child = subprocess.Popen([sys.executable, "-c", CHILD, str(smoke_config),
                                  f"udp://{emulator.endpoints['udp']}", str(log)],
                                 stdout=subprocess.PIPE, text=True)
        try:
            assert child.stdout.readline().strip() == "tick"  # one second into the run
            assert not emulator.control({"cmd": "state"})["all_killed"]
            child.send_signal(sig)
            out, _ = child.communicate(timeout=30)
        finally:
            if child.poll() is None:
                child.kill()
                child.communicate()
        last = out.strip().splitlines()[-1]
        assert f'"stop_reason": "signal {sig.name}", "exit": 1' in last
        assert _all_killed(emulator)
    closed = read_log(log)
    assert closed.complete and closed.stop_reason == f"signal {sig.name}"
