"""End-of-run metrics in constant memory: the figures of tracking_metrics, memory flat in time.

Issue #8: the service kept every cycle's t and e for the final metrics, 56 bytes per cycle
that the kernel mapped in as the run wrote them, so a dry-run's resident memory grew with its
duration. These tests pin both halves of the fix: the running figures equal the batch ones,
and what a run sets aside does not depend on how long it is.
"""

from __future__ import annotations

import math
import tracemalloc

import numpy as np
import pytest
from allocations import retained_bytes
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.control.metrics import tracking_metrics
from umac_ctrl.pmac import Pmac, open_transport
from umac_ctrl.runtime.clock import VirtualClock
from umac_ctrl.runtime.service import ControlService
from umac_ctrl.runtime.session import controller_from_config
from umac_ctrl.runtime.stepped import make_emulator
from umac_ctrl.runtime.tracking import DEFAULT_BLOCK, RunningMetrics
from umac_ctrl.trajectory import load_csv

DT = 1e-3
T_SS = 0.3
TANK = (0.45, 0.6)
THRESHOLD = [1e-3, 2e-3, 5e-3]
NAMES = ["a", "b", "c"]


def _batch(t, e, threshold=THRESHOLD):
    return _nan_as_text(tracking_metrics(t, e, NAMES[:e.shape[1]], T_SS, TANK, threshold))


def _nan_as_text(rows: list[dict]) -> list[dict]:
    """The rows with NaN spelt out, so that == compares them value by value (NaN != NaN)."""
    return [{k: "nan" if isinstance(v, float) and math.isnan(v) else v for k, v in r.items()}
            for r in rows]


def _running(t, e, block, threshold=THRESHOLD):
    acc = RunningMetrics(NAMES[:e.shape[1]], T_SS, TANK, threshold, block=block)
    for ti, ei in zip(t, e, strict=True):
        acc.add(ti, ei)
    assert acc.count == t.size
    return _nan_as_text(acc.result())


def _decaying_errors(n_samples: int, seed: int) -> tuple[np.ndarray, np.ndarray]:
    """Errors that start above the thresholds, decay, and cross them more than once."""
    rng = np.random.default_rng(seed)
    t = np.arange(n_samples) * DT
    e = (0.02 * np.exp(-t / 0.1)[:, None] * rng.standard_normal((n_samples, 3))
         + 1e-3 * rng.standard_normal((n_samples, 3)))
    return t, e


@pytest.mark.parametrize("block", [1, 7, 64, 1024])
def test_the_running_figures_are_the_batch_ones_bit_for_bit(block):
    t, e = _decaying_errors(1500, seed=block)
    assert _running(t, e, block) == _batch(t, e)


@settings(max_examples=60, deadline=None)
@given(block=st.integers(1, 12),
       above=st.lists(st.lists(st.booleans(), min_size=3, max_size=3), min_size=1,
                      max_size=40),
       seed=st.integers(0, 2**16))
def test_convergence_time_across_block_boundaries(block, above, seed):
    # Any pattern of samples above and below the threshold, cut into blocks anywhere.
    rng = np.random.default_rng(seed)
    flags = np.array(above)
    magnitude = np.where(flags, rng.uniform(1.0, 3.0, flags.shape),
                         rng.uniform(0.0, 0.99, flags.shape))
    e = magnitude * np.where(rng.random(flags.shape) < 0.5, -1.0, 1.0) * 1e-3
    t = 0.25 + np.arange(len(above)) * 0.025  # spans t_ss and the tank window
    assert _running(t, e, block, threshold=1e-3) == _batch(t, e, threshold=1e-3)


def test_windows_without_samples_report_nan_like_the_batch():
    t, e = _decaying_errors(100, seed=1)  # all before t_ss
    running = _running(t, e, 16)
    assert running == _batch(t, e)
    assert all(r["masse"] == r["masse_ex_tank"] == "nan" for r in running)


def test_one_joint_agrees_to_rounding():
    # numpy sums a single column pairwise, the running sum in order: equal up to rounding.
    t, e = _decaying_errors(3000, seed=2)
    one = e[:, :1]
    running, batch = _running(t, one, 256, threshold=1e-3), _batch(t, one, threshold=1e-3)
    assert running[0]["rmse"] == pytest.approx(batch[0]["rmse"], rel=1e-13)
    assert {k: v for k, v in running[0].items() if k != "rmse"} == \
        {k: v for k, v in batch[0].items() if k != "rmse"}


def test_no_samples():
    acc = RunningMetrics(NAMES, T_SS, TANK, THRESHOLD)
    [first, *_] = acc.result()
    assert acc.count == 0
    assert math.isnan(first["rmse"]) and first["convergence_time"] is None


def test_adding_samples_keeps_no_memory():
    acc = RunningMetrics(NAMES, T_SS, TANK, THRESHOLD, block=64)
    e = np.array([1e-3, -2e-3, 4e-3])
    clock = iter(range(10**9))

    def step() -> None:
        acc.add(next(clock) * DT, e)

    # 2000 samples fold the block 31 times; one float kept per sample would be 16 kB.
    assert retained_bytes(step, 2000) < 1024


def _service_for(tmp_path, seconds: float) -> ControlService:
    cfg = load_config(default_config_path())
    csv = tmp_path / f"hold-{seconds:g}.csv"
    start = "0.35,0.45,0,0.35,0.45,0"
    csv.write_text(f"t,q1,q2,q3,q4,q5,q6\n0,{start}\n{seconds:g},{start}\n")
    transport = open_transport("sim://", timeout_s=0.02, sim_peer=make_emulator(cfg))
    return ControlService(cfg, Pmac(transport), controller_from_config(cfg),
                          load_csv(csv, cfg.n_joints), clock=VirtualClock(),
                          expect_emulator=True, realtime=False)


def _held_by_a_service(tmp_path, seconds: float) -> int:
    tracemalloc.start()
    try:
        before = tracemalloc.get_traced_memory()[0]
        service = _service_for(tmp_path, seconds)
        held = tracemalloc.get_traced_memory()[0] - before
    finally:
        tracemalloc.stop()
    service.pmac.close()
    return held


def test_what_a_run_sets_aside_does_not_grow_with_its_duration(tmp_path):
    short = _held_by_a_service(tmp_path, 10.0)
    long = _held_by_a_service(tmp_path, 3600.0)
    # An hour at 1 kHz is 3.6 million cycles: a history of even one float per cycle would
    # be 29 MB more than for ten seconds.
    assert long - short < 64 * 1024, (short, long)


@pytest.mark.benchmark
def test_add_cost(benchmark):
    """Mean cost of one cycle's add, folds included (a run of DEFAULT_BLOCK adds per round)."""
    acc = RunningMetrics(["j1", "j2", "j3", "j4", "j5", "j6"], 3.0, (3.8, 6.0), 1e-3)
    e = np.full(6, 2e-3)
    clock = iter(range(10**12))

    def one_block() -> None:
        for _ in range(DEFAULT_BLOCK):
            acc.add(5.0 + next(clock) * DT, e)

    benchmark(one_block)
    benchmark.extra_info["adds_per_round"] = DEFAULT_BLOCK
