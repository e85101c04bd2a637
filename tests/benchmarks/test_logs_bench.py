"""Run-log figures: loop-side hand-off cost, writer throughput and log size, replay speed.

Run: python -m pytest tests/benchmarks/test_logs_bench.py -m benchmark --benchmark-enable -q -s
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "logs"))
from logs_synth import NAMES, N, synthetic_run

from umac_ctrl.logs import RunLogger
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.replay import replay

pytestmark = pytest.mark.benchmark


def _filled_logger(path: Path, queue_size: int) -> RunLogger:
    logger = RunLogger.start(path, n_joints=N, joint_names=NAMES, metadata={},
                             queue_size=queue_size)
    logger.row()[:] = np.random.default_rng(0).standard_normal(logger.layout.width)
    return logger


def test_commit_cost(benchmark, tmp_path):
    """Loop side: one commit (copy of an 86-float row into shared memory), writer running."""
    logger = _filled_logger(tmp_path / "run.mcap", 1 << 17)
    try:
        benchmark.pedantic(logger.commit, rounds=50_000, iterations=1, warmup_rounds=1000)
        assert logger.dropped == 0
    finally:
        logger.close("benchmark")


def test_writer_throughput_and_log_size_per_minute(benchmark, tmp_path):
    """One minute of 1 kHz rows committed at once: how fast the writer drains them and how
    large the file is."""
    cycles = 60_000
    paths = iter(tmp_path / f"run{i}.mcap" for i in range(100))

    def one_minute():
        logger = _filled_logger(next(paths), cycles)
        lay = logger.layout
        row = logger.row()
        for k in range(cycles):
            row[lay.cycle] = k
            row[lay.t] = k * 1e-3
            row[lay.t_wall] = k * 1e-3
            row[lay.q] += 1e-6  # values that change like a real run's
            logger.commit()
        start = time.perf_counter()
        result = logger.close("benchmark", timeout_s=120.0)
        assert result.complete and result.drops == 0
        return time.perf_counter() - start, result.path.stat().st_size

    drain_s, size = benchmark.pedantic(one_minute, rounds=3, iterations=1)
    benchmark.extra_info["rows_per_s_after_commit"] = cycles / drain_s
    benchmark.extra_info["mbytes_per_minute"] = size / 1e6
    print(f"\nlog size at 1 kHz: {size / 1e6:.1f} MB/min; writer drained the backlog at "
          f"≥ {cycles / drain_s:.0f} rows/s")


@pytest.mark.parametrize("controller", ["iftstsmc", "ftstsmc", "pd"])
def test_replay_speed(benchmark, tmp_path, controller):
    """Replay of a 26-s run at 1 kHz (stepping and comparing; reading timed apart)."""
    path = tmp_path / "run.mcap"
    assert synthetic_run(path, 26_000, controller, queue_size=30_000).complete
    start = time.perf_counter()
    log = read_log(path)
    read_s = time.perf_counter() - start
    result = benchmark.pedantic(replay, args=(log,), rounds=3, iterations=1)
    assert result.identical
    speed = 26.0 / benchmark.stats.stats.median
    benchmark.extra_info.update(read_s=read_s, speed_x=speed)
    print(f"\n{controller}: replay {speed:.0f}x real time (read {read_s:.2f} s, "
          f"{26.0 / (read_s + benchmark.stats.stats.median):.0f}x including it)")
