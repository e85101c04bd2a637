"""Clocks for the control loop: the wall clock, and a virtual one for tests and stepped runs.

Both count integer nanoseconds, so deadline arithmetic is exact and never drifts.
"""

from __future__ import annotations

import time
from collections.abc import Callable
from typing import Protocol


class Clock(Protocol):
    """What the scheduler needs from a clock."""

    def now_ns(self) -> int:
        """The current time in nanoseconds (any fixed origin)."""
        ...

    def sleep_until(self, deadline_ns: int) -> None:
        """Return at or after ``deadline_ns`` (immediately if it has passed)."""
        ...


class MonotonicClock:
    """``time.perf_counter_ns`` with sleep-then-spin waits.

    ``time.sleep`` overshoots by the kernel's timer slack and scheduling latency (tens of
    microseconds on a stock kernel), so it sleeps until ``spin_ns`` before the deadline and
    busy-waits the rest.
    """

    def __init__(self, spin_ns: int) -> None:
        if spin_ns < 0:
            raise ValueError(f"spin_ns must be >= 0, got {spin_ns}")
        self.spin_ns = int(spin_ns)

    def now_ns(self) -> int:
        return time.perf_counter_ns()

    def sleep_until(self, deadline_ns: int) -> None:
        clock = time.perf_counter_ns
        coarse = deadline_ns - self.spin_ns - clock()
        if coarse > 0:
            time.sleep(coarse * 1e-9)
        while clock() < deadline_ns:
            pass


class VirtualClock:
    """A clock that moves only when asked to: sleeping jumps straight to the deadline.

    ``on_advance(delta_ns)`` is called for every forward move, which is how a stepped run
    advances the in-process emulator exactly as far as the loop's time moved.
    """

    def __init__(self, start_ns: int = 0, on_advance: Callable[[int], None] | None = None) -> None:
        self._now = int(start_ns)
        self._on_advance = on_advance

    def now_ns(self) -> int:
        return self._now

    def sleep_until(self, deadline_ns: int) -> None:
        if deadline_ns > self._now:
            self.advance(deadline_ns - self._now)

    def advance(self, delta_ns: int) -> None:
        """Move time forward by ``delta_ns`` (work that takes time, in a test)."""
        if delta_ns < 0:
            raise ValueError(f"a clock cannot go back ({delta_ns} ns)")
        self._now += delta_ns
        if self._on_advance is not None:
            self._on_advance(delta_ns)
