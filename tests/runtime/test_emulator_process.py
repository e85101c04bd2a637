"""An emulator started for a run never outlives the process that started it."""

import os
import signal
import subprocess
import sys
import time

from umac_ctrl.config import default_config_path

PARENT = """
import sys, time
from umac_ctrl.runtime.emulator_process import EmulatorProcess
proc = EmulatorProcess(sys.argv[1], tcp=False, udp=True)
proc.start()
print(proc.process.pid, flush=True)
time.sleep(120)
"""


def _alive(pid: int) -> bool:
    try:
        with open(f"/proc/{pid}/stat") as fh:
            return fh.read().split(")")[-1].split()[0] != "Z"
    except FileNotFoundError:
        return False


def test_emulator_is_terminated_when_its_parent_is_killed():
    parent = subprocess.Popen([sys.executable, "-c", PARENT, str(default_config_path())],
                              stdout=subprocess.PIPE, text=True)
    try:
        emulator_pid = int(parent.stdout.readline())
        assert _alive(emulator_pid)
        parent.send_signal(signal.SIGKILL)  # no stop path runs in the parent
        parent.wait(timeout=10)
        deadline = time.monotonic() + 10
        while _alive(emulator_pid) and time.monotonic() < deadline:
            time.sleep(0.05)
        orphaned = _alive(emulator_pid)
        if orphaned:
            os.kill(emulator_pid, signal.SIGKILL)
        assert not orphaned, "the emulator outlived the process that started it"
    finally:
        if parent.poll() is None:
            parent.kill()
            parent.wait()
        parent.stdout.close()
