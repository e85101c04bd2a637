"""The loop's compute and round-trip times: percentiles in the snapshot, the table and --json."""

from __future__ import annotations

import math

from hypothesis import given
from hypothesis import strategies as st

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.runtime.runcmd import table, to_json
from umac_ctrl.runtime.service import RunResult
from umac_ctrl.runtime.stats import TIMING_BINS_PER_DECADE, LoopStats, Timing

BIN = 10 ** (1 / TIMING_BINS_PER_DECADE)


@given(st.lists(st.floats(0.5, 1e6), min_size=1, max_size=300))
def test_timing_percentiles_are_within_one_fine_bin_above_the_exact_ones(xs):
    timing = Timing()
    for x in xs:
        timing.add(x)
    snap = timing.snapshot()
    for key, p in (("p50", 0.5), ("p99", 0.99)):
        exact = sorted(xs)[max(1, math.ceil(p * len(xs))) - 1]
        assert exact <= snap[key] <= exact * BIN * (1 + 1e-12)
    assert snap["count"] == len(xs) and snap["max"] == max(xs) and snap["min"] == min(xs)


def _stats() -> LoopStats:
    stats = LoopStats(period_ns=1_000_000)
    stats.started_ns, stats.last_ns = 0, 1_000_000_000
    for i in range(1000):
        # 1 % slow cycles; the first exchange failed and has no round trip.
        stats.record(lateness_us=5.0, period_us=1000.0, compute_us=400.0 if i % 100 == 99
                     else 80.0, rtt_us=-1.0 if i == 0 else 250.0 if i % 4 == 3 else 150.0)
    stats.round_trips = 1000
    return stats


def test_snapshot_has_compute_and_round_trip_percentiles():
    snap = _stats().snapshot()
    comp, rtt = snap["compute_us"], snap["rtt_us"]
    assert 80.0 <= comp["p50"] <= 80.0 * BIN and comp["max"] == 400.0
    assert 80.0 <= comp["p99"] <= 80.0 * BIN  # the 1 % of slow cycles lie just above p99
    assert rtt["count"] == 999
    assert 150.0 <= rtt["p50"] <= 150.0 * BIN and 250.0 <= rtt["p99"] <= 250.0 * BIN
    assert rtt["max"] == 250.0


def test_table_and_json_carry_where_the_cycle_time_goes():
    cfg = load_config(default_config_path())
    snap = _stats().snapshot()
    result = RunResult("iftstsmc", "completed", True, False, loop=snap)
    loop = to_json(result, cfg)["loop"]
    for name in ("rtt_us", "compute_us"):
        assert loop[name] == {k: snap[name][k] for k in ("p50", "p99", "max")}
    line = next(ln for ln in table(result, cfg).splitlines() if ln.startswith("loop time"))
    assert f"round trip p50 {snap['rtt_us']['p50']:.1f} / p99 {snap['rtt_us']['p99']:.1f} / " \
           "max 250.0 us" in line
    assert f"compute p50 {snap['compute_us']['p50']:.1f} / " in line and "max 400.0 us" in line
