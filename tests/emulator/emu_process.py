"""`umac-ctrl emulator` as a second process: start it on loopback, wait for its ready file."""

from __future__ import annotations

import json
import signal
import subprocess
import sys
import time

import pytest

READY_TIMEOUT_S = 30


def start(tmp_path, *args: str) -> tuple[subprocess.Popen, dict]:
    """Start the emulator with ``args``; returns the process and its ready-file endpoints."""
    ready = tmp_path / "ready.json"
    proc = subprocess.Popen(
        [sys.executable, "-m", "umac_ctrl.cli", "emulator", "--ready-file", str(ready), *args],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE,
    )  # fmt: skip
    deadline = time.monotonic() + READY_TIMEOUT_S
    while not ready.exists():
        if proc.poll() is not None or time.monotonic() > deadline:
            proc.kill()
            _out, err = proc.communicate()
            pytest.fail(f"emulator did not become ready: {err.decode()}")
        time.sleep(0.05)
    return proc, json.loads(ready.read_text())


def stop(proc: subprocess.Popen, sig: int = signal.SIGTERM) -> tuple[int, bytes]:
    """Signal the emulator and wait for it: (exit code, stderr)."""
    proc.send_signal(sig)
    _out, err = proc.communicate(timeout=30)
    return proc.returncode, err
