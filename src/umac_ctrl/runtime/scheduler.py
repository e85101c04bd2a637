"""Fixed-rate scheduling on absolute deadlines.

Deadline k is ``t0 + k·period``: the next deadline is the previous one plus the period, never
"now plus the period", so lateness does not accumulate into drift. A cycle that starts after
one or more later deadlines already passed skips them (they are counted as missed) instead of
running a burst of cycles to catch up — a burst would send stale outputs back to back.
"""

from __future__ import annotations

from umac_ctrl.runtime.clock import Clock


class Scheduler:
    """Wait for successive deadlines of a fixed period on ``clock``.

    After each :meth:`wait`, ``cycle`` is the index of the deadline being served (it jumps
    over skipped ones), ``lateness_ns`` how late the wake-up was, ``period_ns_measured`` the
    measured time since the previous wake-up (the real dt, for the supervisor and the log),
    and ``missed`` the total number of skipped deadlines.
    """

    def __init__(self, period_ns: int, clock: Clock) -> None:
        if period_ns <= 0:
            raise ValueError(f"period must be positive, got {period_ns} ns")
        self.period_ns = int(period_ns)
        self.clock = clock
        self.t0_ns = 0
        self.cycle = -1
        self.lateness_ns = 0
        self.period_ns_measured = 0
        self.missed = 0
        self._deadline_ns = 0
        self._last_wake_ns = 0

    @classmethod
    def at_rate(cls, rate_hz: float, clock: Clock) -> Scheduler:
        """A scheduler for ``rate_hz`` (rounded to a whole nanosecond period)."""
        if not rate_hz > 0:
            raise ValueError(f"rate must be positive, got {rate_hz} Hz")
        return cls(round(1e9 / rate_hz), clock)

    def start(self) -> None:
        """Make now deadline 0; the first :meth:`wait` returns at once with cycle 0."""
        now = self.clock.now_ns()
        self.t0_ns = now
        self._deadline_ns = now
        self._last_wake_ns = now
        self.cycle = -1
        self.missed = 0

    def wait(self) -> int:
        """Sleep until the next deadline; return the lateness of this wake-up in ns."""
        clock = self.clock
        clock.sleep_until(self._deadline_ns)
        now = clock.now_ns()
        late = now - self._deadline_ns
        if late >= self.period_ns:
            skipped = late // self.period_ns
            self.missed += skipped
            self.cycle += skipped
            self._deadline_ns += skipped * self.period_ns
            late -= skipped * self.period_ns
        self.cycle += 1
        self.lateness_ns = late
        self.period_ns_measured = now - self._last_wake_ns
        self._last_wake_ns = now
        self._deadline_ns += self.period_ns
        return late

    @property
    def nominal_ns(self) -> int:
        """Nominal time of the current cycle since start: ``cycle · period``."""
        return self.cycle * self.period_ns
