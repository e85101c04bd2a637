"""The scheduler in virtual time: deadline arithmetic, overrun skipping, measured period."""

from __future__ import annotations

import pytest

from umac_ctrl.runtime.clock import MonotonicClock, VirtualClock
from umac_ctrl.runtime.scheduler import Scheduler

PERIOD = 1_000_000


def make(start_ns: int = 5_000) -> tuple[Scheduler, VirtualClock]:
    clock = VirtualClock(start_ns)
    sched = Scheduler(PERIOD, clock)
    sched.start()
    return sched, clock


def test_deadlines_are_absolute_and_on_time_cycles_are_not_late():
    sched, clock = make()
    for k in range(5):
        assert sched.wait() == 0
        assert sched.cycle == k
        assert clock.now_ns() == 5_000 + k * PERIOD
        assert sched.nominal_ns == k * PERIOD
        clock.advance(300_000)  # work shorter than a period
    assert sched.missed == 0


def test_lateness_does_not_drift_the_next_deadline():
    sched, clock = make(0)
    sched.wait()
    clock.advance(PERIOD + 250_000)  # overran into the next period by a quarter
    assert sched.wait() == 250_000
    assert sched.cycle == 1
    assert sched.period_ns_measured == PERIOD + 250_000
    # The following deadline is still at 2·period, not 1.25 + 1.
    assert sched.wait() == 0
    assert clock.now_ns() == 2 * PERIOD
    assert sched.period_ns_measured == 750_000


def test_overrun_skips_whole_periods_and_counts_them():
    sched, clock = make(0)
    sched.wait()
    clock.advance(3 * PERIOD + 100)  # deadlines 1, 2 and 3 passed during this cycle
    late = sched.wait()
    assert late == 100
    assert sched.cycle == 3  # deadlines 1 and 2 were skipped, 3 runs late
    assert sched.missed == 2
    assert sched.nominal_ns == 3 * PERIOD
    sched.wait()
    assert sched.cycle == 4 and clock.now_ns() == 4 * PERIOD  # no catch-up burst


def test_exactly_one_period_late_is_one_missed():
    sched, clock = make(0)
    sched.wait()
    clock.advance(2 * PERIOD)
    assert sched.wait() == 0
    assert (sched.cycle, sched.missed) == (2, 1)


def test_at_rate_rounds_to_whole_nanoseconds():
    assert Scheduler.at_rate(1000.0, VirtualClock()).period_ns == 1_000_000
    assert Scheduler.at_rate(3.0, VirtualClock()).period_ns == 333_333_333
    with pytest.raises(ValueError):
        Scheduler.at_rate(0.0, VirtualClock())
    with pytest.raises(ValueError):
        Scheduler(0, VirtualClock())


def test_virtual_clock_reports_every_advance_and_refuses_to_go_back():
    moves: list[int] = []
    clock = VirtualClock(10, on_advance=moves.append)
    clock.sleep_until(5)  # in the past: no move
    clock.sleep_until(25)
    clock.advance(3)
    assert moves == [15, 3] and clock.now_ns() == 28
    with pytest.raises(ValueError):
        clock.advance(-1)


def test_monotonic_clock_never_returns_before_the_deadline():
    clock = MonotonicClock(spin_ns=200_000)
    for _ in range(20):
        deadline = clock.now_ns() + 300_000
        clock.sleep_until(deadline)
        assert clock.now_ns() >= deadline
    with pytest.raises(ValueError):
        MonotonicClock(-1)
