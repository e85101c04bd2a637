"""Constant-memory running statistics of the loop (O(1) per cycle, no per-cycle allocation).

Lateness, compute and round-trip times go into log-binned histograms (fixed bins, so
percentiles cost nothing per cycle and are read once a second); compute and round-trip times
also into Welford accumulators (mean, spread, extremes).
"""

from __future__ import annotations

import bisect
import itertools
import math


class Welford:
    """Running mean, variance, min and max (Welford's algorithm, numerically stable)."""

    __slots__ = ("_m2", "count", "max", "mean", "min")

    def __init__(self) -> None:
        self.count = 0
        self.mean = 0.0
        self._m2 = 0.0
        self.min = math.inf
        self.max = -math.inf

    def add(self, x: float) -> None:
        self.count += 1
        delta = x - self.mean
        self.mean += delta / self.count
        self._m2 += delta * (x - self.mean)
        if x < self.min:
            self.min = x
        if x > self.max:
            self.max = x

    @property
    def variance(self) -> float:
        """Sample variance (0 for fewer than two values)."""
        return self._m2 / (self.count - 1) if self.count > 1 else 0.0

    def snapshot(self) -> dict[str, float]:
        if not self.count:
            return {"count": 0, "mean": 0.0, "std": 0.0, "min": 0.0, "max": 0.0}
        return {
            "count": self.count,
            "mean": self.mean,
            "std": math.sqrt(self.variance),
            "min": self.min,
            "max": self.max,
        }


class LogHistogram:
    """Counts of non-negative values in logarithmic bins.

    Bin 0 holds everything below ``lo``; then ``per_decade`` bins per decade up to ``hi``; the
    last bin everything above. A percentile is reported as the upper edge of its bin (so it
    errs high by at most one bin width, 10^(1/per_decade) − 1 ≈ 12 % for 20 bins per decade),
    clamped to the exact maximum seen.
    """

    def __init__(self, lo: float = 0.1, hi: float = 1e7, per_decade: int = 20) -> None:
        if not 0 < lo < hi or per_decade < 1:
            raise ValueError("need 0 < lo < hi and per_decade >= 1")
        self.lo = lo
        self.per_decade = per_decade
        self._log_lo = math.log10(lo)
        self._n_inner = math.ceil((math.log10(hi) - self._log_lo) * per_decade)
        self.counts = [0] * (self._n_inner + 2)
        self.total = 0
        self.max = 0.0

    def add(self, x: float) -> None:
        if x < self.lo:
            i = 0
        else:
            i = 1 + int((math.log10(x) - self._log_lo) * self.per_decade)
            if i > self._n_inner:
                i = self._n_inner + 1
        self.counts[i] += 1
        self.total += 1
        if x > self.max:
            self.max = x

    def upper_edge(self, i: int) -> float:
        """Upper edge of bin ``i`` (inf for the overflow bin)."""
        if i > self._n_inner:
            return math.inf
        return 10.0 ** (self._log_lo + i / self.per_decade)

    def percentile(self, p: float) -> float:
        """The value below which a fraction ``p`` (0..1] of the samples lies (0 when empty)."""
        if not self.total:
            return 0.0
        rank = max(1, math.ceil(p * self.total))
        # The first bin whose running count reaches the rank; accumulate and bisect run in C,
        # so a snapshot stays far below a cycle's time even with hundreds of bins.
        i = bisect.bisect_left(list(itertools.accumulate(self.counts)), rank)
        return min(self.upper_edge(i), self.max)


# Bins per decade for compute and round-trip times: a percentile then errs high by at most
# 10^(1/100) − 1 ≈ 2.3 %, fine enough to compare a p50 of about 100 µs with its target.
TIMING_BINS_PER_DECADE = 100


class Timing:
    """A duration's running figures: Welford's moments plus a histogram for percentiles."""

    __slots__ = ("hist", "moments")

    def __init__(self) -> None:
        self.moments = Welford()
        self.hist = LogHistogram(per_decade=TIMING_BINS_PER_DECADE)

    def add(self, x: float) -> None:
        self.moments.add(x)
        self.hist.add(x)

    def snapshot(self) -> dict[str, float]:
        """Welford's snapshot plus ``p50`` and ``p99`` (0 when empty)."""
        return {**self.moments.snapshot(), "p50": self.hist.percentile(0.5),
                "p99": self.hist.percentile(0.99)}


class LoopStats:
    """Everything the loop reports about itself: cycles, misses, lateness, the measured
    period between wake-ups, compute and round-trip times."""

    def __init__(self, period_ns: int) -> None:
        self.period_ns = period_ns
        self.cycles = 0
        self.missed = 0
        self.comm_failures = 0
        self.saturated_cycles = 0
        self.round_trips = 0
        self.lateness_us = LogHistogram()
        self.period_us = Welford()
        self.compute_us = Timing()
        self.rtt_us = Timing()
        self.started_ns = 0
        self.last_ns = 0

    def record(self, lateness_us: float, period_us: float, compute_us: float,
               rtt_us: float) -> None:
        """Account one executed cycle (``rtt_us`` < 0 when the exchange failed; the first
        cycle's ``period_us`` is 0, there being no wake-up before it)."""
        self.cycles += 1
        self.lateness_us.add(lateness_us)
        if self.cycles > 1:
            self.period_us.add(period_us)
        self.compute_us.add(compute_us)
        if rtt_us >= 0.0:
            self.rtt_us.add(rtt_us)

    def snapshot(self) -> dict:
        """A JSON-able summary (logged once a second and printed at the end)."""
        elapsed_s = (self.last_ns - self.started_ns) * 1e-9
        served = self.cycles + self.missed
        return {
            "rate_hz": 1e9 / self.period_ns,
            "achieved_hz": self.cycles / elapsed_s if elapsed_s > 0 else 0.0,
            "cycles": self.cycles,
            "missed": self.missed,
            "missed_fraction": self.missed / served if served else 0.0,
            "comm_failures": self.comm_failures,
            "saturated_cycles": self.saturated_cycles,
            "lateness_us": {
                "p50": self.lateness_us.percentile(0.5),
                "p99": self.lateness_us.percentile(0.99),
                "max": self.lateness_us.max,
            },
            "period_us": self.period_us.snapshot(),
            "compute_us": self.compute_us.snapshot(),
            "rtt_us": self.rtt_us.snapshot(),
            "round_trips_per_cycle": self.round_trips / self.cycles if self.cycles else 0.0,
        }
