"""When the next host request is due: the rhythm of a host's fixed-rate cycle.

A control loop sends its cycle line on absolute deadlines, so the gaps between requests are
nearly constant. Knowing when the next one is due lets the emulator's I/O thread do two things
a sleeping server cannot (hil_sim.servers):

- be awake and polling when it arrives: waking a process out of ``select`` costs a round trip
  about 90 µs on a 2-core VM, and its caches are cold by then (docs/benchmarks.md);
- integrate the plant of the servo ticks due before it right after the previous reply, while
  the host computes (``Emulator.step_ahead``), so those ticks no longer stand in its way.

Beside its host on one CPU the emulator does not poll; it uses the prediction to keep its servo
ticks out of the host's turns (``EmulatorServer._host_turn_end``), and once the host has
computed after a reply, while it sleeps, it runs the ticks due before the next request can
come — before the lower envelope of the arrivals (``earliest``): a host is late on its
deadlines by varying amounts, never early — and integrates the plant of those due by when it
is expected (``EmulatorServer._ahead_of_request``).

A wrong prediction changes only when a host is answered, never what it sees of a tick before
the tick's time: a request that comes before the deadline of a tick run ahead waits for that
deadline and is answered as if it had come then (``Emulator.run_ahead``).
"""

from __future__ import annotations

#: Gaps longer than this are not a cycle: the host paused, or it is not a control loop.
MAX_PERIOD_S = 0.02
#: Weight of the newest gap in the smoothed period.
SMOOTHING = 0.1
#: How long before the expected arrival to start polling, and how long after it to give up.
POLL_LEAD_S = 250e-6
POLL_TAIL_S = 300e-6
#: How fast the earliest-arrival envelope rises per request towards later arrivals (it falls
#: to an earlier one at once): a host whose phase moves later is followed within a second.
FLOOR_CREEP_S = 1e-6


class RequestRhythm:
    """The smoothed period of the host's requests and the expected time of the next one.

    ``arrived(t)`` is told each request's arrival (``time.monotonic()``); ``expected(now)``
    is when the next one is due, or None when there is no rhythm to follow: fewer than two
    requests, a gap over ``MAX_PERIOD_S``, or the expected one already ``POLL_TAIL_S`` late.
    """

    def __init__(self) -> None:
        self.last: float | None = None
        self.period: float | None = None
        # The lower envelope of the arrivals, carried along the period grid to the last one:
        # where the requests of this cycle would be without the host's lateness.
        self.floor: float | None = None

    def arrived(self, t: float) -> None:
        if self.last is not None:
            gap = t - self.last
            if gap > MAX_PERIOD_S:
                self.period = None
            elif self.period is None:
                self.period = gap
            else:
                self.period += SMOOTHING * (gap - self.period)
        if self.period is None or self.floor is None:
            self.floor = t
        else:  # a host that skipped cycles is still on the grid, whole periods on
            periods = max(1, round((t - self.floor) / self.period))
            self.floor = min(t, self.floor + periods * self.period + FLOOR_CREEP_S)
        self.last = t

    def expected(self, now: float) -> float | None:
        if self.period is None or self.last is None:
            return None
        due = self.last + self.period
        return due if now <= due + POLL_TAIL_S else None

    def earliest(self, now: float) -> float | None:
        """The earliest the next request is expected: on the lower envelope of the arrivals
        (a host is late by varying amounts, never early on its deadlines), or None when
        ``expected(now)`` is."""
        due = self.expected(now)
        if due is None:
            return None
        return min(due, self.floor + self.period)  # type: ignore[operator]  # set with due

    def poll_window(self, now: float) -> tuple[float, float] | None:
        """(from, until): when to poll for the next request instead of sleeping, or None."""
        due = self.expected(now)
        return None if due is None else (due - POLL_LEAD_S, due + POLL_TAIL_S)
