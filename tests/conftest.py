"""Shared fixtures. The leak check fails any test that leaves a thread, child process or
file descriptor (socket, pty) behind — tests that leak hide the bugs they should find."""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path

import pytest
import yaml
from hypothesis import settings

# A test's time is not what Hypothesis tests here: on a loaded 2-core machine one example can
# take longer than the default 200-ms deadline (tests that time something say so themselves).
settings.register_profile("umac_ctrl", deadline=None)
settings.load_profile("umac_ctrl")

EMULATOR_CONFIG = Path(__file__).resolve().parents[1] / "config" / "emulator.yaml"
# Real-time smoke tests check that the stack works end to end over real links and processes,
# not that this machine keeps 1 kHz: on a loaded 2-core machine replies take milliseconds and
# the loop or the emulator can stall for a hundred (README, soak), which with the product's
# limits trips the 20-ms request timeout (fatal during start-up), the 50-ms watchdog, the
# wheel's following-error limit, the echo lag or the failure count by design. Those limits
# are asserted exactly in virtual time (tests/reliability, tests/runtime/test_stepped.py).
SMOKE_LIMITS = {
    "transport": {"timeout_ms": 100.0},
    "safety": {
        "watchdog_timeout_ms": 500,
        "heartbeat_echo_max_lag": 1000,
        "max_comm_failures": 50,
        "following_error_limit": [0.05, 0.05, 0.6],
    },
}


@pytest.fixture(scope="session")
def smoke_config(tmp_path_factory) -> Path:
    """config/emulator.yaml with the limits of SMOKE_LIMITS, for real-time smoke tests."""
    doc = yaml.safe_load(EMULATOR_CONFIG.read_text())
    for section, keys in SMOKE_LIMITS.items():
        doc[section].update(keys)
    path = tmp_path_factory.mktemp("smoke") / "smoke.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    return path


def _open_fds() -> set[int]:
    try:
        return {int(fd) for fd in os.listdir("/proc/self/fd")}
    except FileNotFoundError:  # not Linux
        return set()


def _children() -> set[int]:
    try:
        with open(f"/proc/{os.getpid()}/task/{os.getpid()}/children") as fh:
            return {int(p) for p in fh.read().split()}
    except FileNotFoundError:
        return set()


@pytest.fixture(autouse=True)
def no_leaks(request):
    """Fail the test if it leaves threads, child processes or file descriptors open."""
    if request.node.get_closest_marker("allow_leaks"):
        yield
        return
    threads = set(threading.enumerate())
    fds = _open_fds()
    kids = _children()
    yield
    deadline = time.monotonic() + 2.0
    while True:
        new_threads = [t for t in threading.enumerate() if t not in threads and t.is_alive()]
        new_fds = _open_fds() - fds
        new_kids = _children() - kids
        if not (new_threads or new_kids or new_fds) or time.monotonic() > deadline:
            break
        time.sleep(0.02)
    # Re-check descriptors: some were the listing's own.
    new_fds = {fd for fd in new_fds if os.path.exists(f"/proc/self/fd/{fd}")}
    problems = []
    if new_threads:
        problems.append(f"threads left running: {[t.name for t in new_threads]}")
    if new_kids:
        problems.append(f"child processes left running: {sorted(new_kids)}")
    if new_fds:
        targets = []
        for fd in sorted(new_fds):
            try:
                targets.append(f"{fd}->{os.readlink(f'/proc/self/fd/{fd}')}")
            except OSError:
                targets.append(str(fd))
        problems.append(f"file descriptors left open: {targets}")
    if problems:
        pytest.fail("; ".join(problems), pytrace=False)
