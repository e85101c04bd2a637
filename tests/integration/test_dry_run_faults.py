"""Every abort cause provoked through the emulator process's fault injection.

The loop runs in this process in real time over UDP against a separate emulator process; a
fault is switched on through the emulator's control endpoint one second into the run (from
the loop's once-a-second statistics hook). Each run must end with every motor killed in the
emulator (read back through the control endpoint) and a closed log naming the reason.
"""

from __future__ import annotations

import math
import signal
import subprocess
import sys
import time

import pytest

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.emulator_process import EmulatorProcess
from umac_ctrl.runtime.session import run_session


@pytest.fixture
def emulator():
    with EmulatorProcess(default_config_path(), tcp=True, udp=True) as emu:
        yield emu


def _all_killed(emu: EmulatorProcess, within_s: float = 1.0) -> bool:
    # When the link is broken the kill cannot be confirmed by a reply; the emulator executes
    # it anyway, or its watchdog PLC kills the motors once the heartbeat stops (50 ms).
    deadline = time.monotonic() + within_s
    while time.monotonic() < deadline:
        if emu.control({"cmd": "state"})["all_killed"]:
            return True
        time.sleep(0.02)
    return False


def _run_with_fault(emu, tmp_path, request, scheme="udp", duration=4.0):
    cfg = load_config(default_config_path())
    seconds = []

    def on_stats(_snap):
        seconds.append(1)
        if len(seconds) == 1:
            emu.control(request)

    log = tmp_path / "run.mcap"
    result = run_session(cfg, f"{scheme}://{emu.endpoints[scheme]}", expect_emulator=True,
                         duration=duration, log_path=log, on_stats=on_stats)
    return result, read_log(log)


# A flipped byte may still parse (a wrong digit): then a plausibility check catches the wrong
# value instead of the parser — the echo ahead of the heartbeat, a jump past a limit.
CORRUPT_CAUSES = {"comm_failures", "heartbeat_echo", "following_error", "joint_limit"}
FAULTS = [
    ("stall", {"cmd": "faults", "set": {"stall": True}}, {"comm_failures"}, "PmacTimeout"),
    ("corrupt", {"cmd": "faults", "set": {"corrupt": 1.0}}, CORRUPT_CAUSES, ""),
    ("limit", {"cmd": "offset", "joint": 0, "delta": 0.4}, {"joint_limit"}, "left_slider_1"),
    ("following", {"cmd": "offset", "joint": 5, "delta": 0.5}, {"following_error"},
     "right_wheel"),
    ("echo", {"cmd": "command", "line": "DISABLE PLC 1"}, {"heartbeat_echo"}, "watchdog PLC"),
]


@pytest.mark.parametrize(("request_", "causes", "words"), [f[1:] for f in FAULTS],
                         ids=[f[0] for f in FAULTS])
def test_fault_aborts_and_kills_every_motor(emulator, tmp_path, request_, causes, words):
    result, log = _run_with_fault(emulator, tmp_path, request_)
    assert result.aborted and result.abort_cause in causes, result.stop_reason
    assert words in result.stop_reason
    assert result.exit_code == 1
    assert _all_killed(emulator)
    assert log.complete and log.stop_reason == result.stop_reason


def test_a_nan_in_the_plant_aborts(emulator, tmp_path):
    # A NaN pushed into the plant never reaches the controller as NaN: the emulated encoder
    # turns it into an absurd count (as a broken encoder would) that the limit check refuses,
    # and a literal "nan" in a reply would be refused by the client's strict number parsing
    # (a failed exchange). The supervisor's own non-finite checks are unit-tested.
    result, log = _run_with_fault(emulator, tmp_path,
                                  {"cmd": "offset", "joint": 1, "delta": math.nan})
    assert result.aborted and result.abort_cause in {"joint_limit", "comm_failures",
                                                     "non_finite_state"}, result.stop_reason
    assert _all_killed(emulator)
    assert log.complete and log.stop_reason == result.stop_reason


def test_dropped_replies_are_survived_and_counted(emulator, tmp_path):
    result, log = _run_with_fault(emulator, tmp_path, {"cmd": "faults", "set": {"drop": 0.05}},
                                  duration=2.5)
    assert result.completed, result.stop_reason
    assert result.loop["comm_failures"] > 0
    assert int(log.loop["comm_fail"].sum()) == result.loop["comm_failures"]
    assert _all_killed(emulator)


CHILD = """
import json, sys
from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.runtime.session import run_session
cfg = load_config(default_config_path())
r = run_session(cfg, sys.argv[1], expect_emulator=True, duration=20.0, log_path=sys.argv[2],
                on_stats=lambda s: print("tick", flush=True))
print(json.dumps({"stop_reason": r.stop_reason, "exit": r.exit_code}), flush=True)
"""


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_to_the_loop_process_kills_every_motor(emulator, tmp_path, sig):
    log = tmp_path / "run.mcap"
    child = subprocess.Popen([sys.executable, "-c", CHILD, f"udp://{emulator.endpoints['udp']}",
                              str(log)], stdout=subprocess.PIPE, text=True)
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
