"""Running statistics: Welford against numpy, histogram percentiles within a bin."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.runtime.stats import LogHistogram, LoopStats, Welford


@given(st.lists(st.floats(-1e6, 1e6), min_size=2, max_size=200))
def test_welford_matches_numpy(xs):
    w = Welford()
    for x in xs:
        w.add(x)
    assert w.count == len(xs)
    assert w.mean == pytest.approx(np.mean(xs), rel=1e-9, abs=1e-6)
    assert w.variance == pytest.approx(np.var(xs, ddof=1), rel=1e-7, abs=1e-3)
    assert (w.min, w.max) == (min(xs), max(xs))


def test_examples_have_no_deadline():
    # tests/conftest.py's profile: an example's time is not what these tests measure.
    assert settings.default.deadline is None


def test_empty_welford_snapshot_is_zeros():
    assert Welford().snapshot() == {"count": 0, "mean": 0.0, "std": 0.0, "min": 0.0, "max": 0.0}


@given(st.lists(st.floats(0.0, 5e6), min_size=1, max_size=300), st.sampled_from([0.5, 0.9, 0.99]))
def test_histogram_percentile_is_within_one_bin_above_the_exact_one(xs, p):
    h = LogHistogram(lo=0.1, hi=1e7, per_decade=20)
    for x in xs:
        h.add(x)
    exact = sorted(xs)[max(1, math.ceil(p * len(xs))) - 1]
    got = h.percentile(p)
    assert got >= exact or got == h.max
    assert got <= max(exact * 10 ** (1 / 20), 0.1) * (1 + 1e-12)
    assert h.max == max(xs)


def test_histogram_overflow_and_empty():
    h = LogHistogram(lo=1.0, hi=10.0, per_decade=1)
    assert h.percentile(0.99) == 0.0
    h.add(1e9)
    assert h.counts[-1] == 1 and h.percentile(0.5) == 1e9
    with pytest.raises(ValueError):
        LogHistogram(lo=10.0, hi=1.0)


def test_loop_stats_snapshot():
    s = LoopStats(period_ns=1_000_000)
    s.started_ns, s.last_ns = 0, 2_000_000_000
    for i in range(2000):
        late = 10.0 if i % 100 else 500.0
        s.record(lateness_us=late, period_us=1000.0 + (i % 2), compute_us=50.0,
                 rtt_us=-1.0 if i == 0 else 80.0)
    s.missed = 10
    s.round_trips = 2000
    snap = s.snapshot()
    assert snap["cycles"] == 2000 and snap["missed"] == 10
    assert snap["achieved_hz"] == pytest.approx(1000.0)
    assert snap["missed_fraction"] == pytest.approx(10 / 2010)
    assert 10.0 <= snap["lateness_us"]["p50"] <= 11.3
    assert snap["lateness_us"]["max"] == 500.0
    assert snap["rtt_us"]["count"] == 1999  # the failed exchange has no round-trip time
    assert snap["period_us"]["count"] == 1999  # no period before the first cycle
    assert snap["period_us"]["mean"] == pytest.approx(1000.5, abs=1e-3)
    assert snap["round_trips_per_cycle"] == 1.0
