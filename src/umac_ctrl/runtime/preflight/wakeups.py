"""Wake-up lateness of the loop's scheduler at a fixed rate (what rt-tests' cyclictest
measures), with an optional piece of work per cycle whose duration is recorded too."""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

from umac_ctrl.runtime.clock import Clock
from umac_ctrl.runtime.scheduler import Scheduler
from umac_ctrl.runtime.stats import TIMING_BINS_PER_DECADE, LogHistogram


def timing_histogram() -> LogHistogram:
    """A histogram for durations, as fine as the loop's own compute and round-trip figures."""
    return LogHistogram(per_decade=TIMING_BINS_PER_DECADE)


def percentiles(hist: LogHistogram) -> dict[str, float]:
    """p50, p99 and max of ``hist`` (the loop's own estimator: a bin's upper edge)."""
    return {"p50": hist.percentile(0.5), "p99": hist.percentile(0.99), "max": hist.max}


@dataclass
class WakeupRun:
    """One timed run: ``cycles`` served of ``deadlines``, the rest skipped (``missed``)."""

    rate_hz: float
    deadlines: int
    cycles: int = 0
    lateness_us: LogHistogram = field(default_factory=LogHistogram)
    work_us: LogHistogram = field(default_factory=timing_histogram)

    @property
    def missed(self) -> int:
        return self.deadlines - self.cycles

    def summary(self) -> dict:
        """JSON-able figures."""
        out = {"cycles": self.cycles, "missed": self.missed,
               "lateness_us": percentiles(self.lateness_us)}
        if self.work_us.total:
            out["compute_us"] = percentiles(self.work_us)
        return out


def measure_wakeups(rate_hz: float, clock: Clock, duration_s: float,
                    work: Callable[[int], int] | None = None) -> WakeupRun:
    """Serve ``duration_s`` of deadlines at ``rate_hz`` on ``clock`` with the loop's scheduler.

    ``work(cycle)`` runs after each wake-up, as the loop's cycle would, and returns the
    nanoseconds of it to record (it may leave set-up it does not want timed out of that figure).
    Deadlines skipped because a wake-up came a whole period late are missed, as in the loop.
    """
    sched = Scheduler.at_rate(rate_hz, clock)
    run = WakeupRun(rate_hz, max(1, round(duration_s * rate_hz)))
    sched.start()
    while True:
        late_ns = sched.wait()
        if sched.cycle >= run.deadlines:
            break
        run.lateness_us.add(late_ns * 1e-3)
        if work is not None:
            run.work_us.add(work(sched.cycle) * 1e-3)
        run.cycles += 1
    return run
