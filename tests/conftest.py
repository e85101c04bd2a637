"""Shared fixtures. The leak check fails any test that leaves a thread, child process or
file descriptor (socket, pty) behind — tests that leak hide the bugs they should find."""

from __future__ import annotations

import os
import threading
import time

import pytest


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
