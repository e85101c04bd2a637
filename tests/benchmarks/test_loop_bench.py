"""Loop figures: real-time runs against the emulator process over UDP and TCP.

Run by hand (not in the default run):
    python -m pytest tests/benchmarks/test_loop_bench.py -m benchmark --benchmark-enable -q -s
Each case runs the electro-coating cycle for LOOP_BENCH_SECONDS (default 20 s) at each rate
of LOOP_BENCH_RATES (default "1000,500") and reports missed cycles, lateness p50/p99/max and
round trips per cycle in ``extra_info`` (and on stdout with -s). LOOP_BENCH_FIFO=1 applies
SCHED_FIFO (needs root or CAP_SYS_NICE).
"""

from __future__ import annotations

import dataclasses
import os

import pytest

from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.runtime.clock import MonotonicClock
from umac_ctrl.runtime.emulator_process import EmulatorProcess
from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime
from umac_ctrl.runtime.scheduler import Scheduler
from umac_ctrl.runtime.session import run_session
from umac_ctrl.runtime.stats import LoopStats

SECONDS = float(os.environ.get("LOOP_BENCH_SECONDS", "20"))
RATES = [float(r) for r in os.environ.get("LOOP_BENCH_RATES", "1000,500").split(",")]
FIFO = os.environ.get("LOOP_BENCH_FIFO", "0") == "1"


def _run(scheme: str, rate_hz: float, tmp_path):
    cfg = load_config(default_config_path())
    cfg = override(cfg, "loop.rate_hz", rate_hz)
    cfg = override(cfg, "loop.realtime.sched_fifo", FIFO)
    cfg = override(cfg, "logging.dir", str(tmp_path))
    with EmulatorProcess(cfg.source, tcp=scheme == "tcp", udp=scheme == "udp") as emu:
        if FIFO:  # as dry-run does: the emulator just below the loop
            assert emu.make_realtime(cfg.loop.realtime.priority - 10) is None
        return run_session(cfg, f"{scheme}://{emu.endpoints[scheme]}", expect_emulator=True,
                           duration=SECONDS)


@pytest.mark.benchmark
@pytest.mark.parametrize("rate_hz", RATES)
@pytest.mark.parametrize("scheme", ["udp", "tcp"])
def test_loop_figures(benchmark, scheme, rate_hz, tmp_path):
    result = benchmark.pedantic(_run, args=(scheme, rate_hz, tmp_path), rounds=1, iterations=1)
    loop = result.loop
    figures = {
        "scheme": scheme, "rate_hz": rate_hz, "sched_fifo": FIFO,
        "cycles": loop["cycles"], "missed": loop["missed"],
        "missed_pct": 100 * loop["missed_fraction"],
        "lateness_p50_us": loop["lateness_us"]["p50"],
        "lateness_p99_us": loop["lateness_us"]["p99"],
        "lateness_max_us": loop["lateness_us"]["max"],
        "rtt_mean_us": loop["rtt_us"]["mean"], "compute_mean_us": loop["compute_us"]["mean"],
        "round_trips_per_cycle": loop["round_trips_per_cycle"],
        "comm_failures": loop["comm_failures"], "stop_reason": result.stop_reason,
        "realtime": result.realtime,
    }
    benchmark.extra_info.update(figures)
    print("\n" + " ".join(f"{k}={v}" for k, v in figures.items()))
    assert result.completed, result.stop_reason
    # Every request on the wire is counted, so a failed exchange adds its recovery (FLUSH).
    if loop["comm_failures"] == 0:
        assert loop["round_trips_per_cycle"] == 1.0


def _wakeups(rate_hz: float, seconds: float, fifo: bool) -> dict:
    cfg = load_config(default_config_path())
    options = dataclasses.replace(RealtimeOptions.from_config(cfg.loop.realtime), sched_fifo=fifo)
    setup = apply_realtime(options)
    try:
        sched = Scheduler.at_rate(rate_hz, MonotonicClock(cfg.loop.spin_us * 1000))
        stats = LoopStats(sched.period_ns)
        sched.start()
        for _ in range(int(rate_hz * seconds)):
            late = sched.wait()
            stats.record(late * 1e-3, sched.period_ns_measured * 1e-3, 0.0, 0.0)
        stats.missed = sched.missed
    finally:
        setup.restore()
    snap = stats.snapshot()
    return {"fifo_applied": any(a.startswith("SCHED_FIFO") for a in setup.applied),
            "missed": snap["missed"], **{f"lateness_{k}_us": v
                                         for k, v in snap["lateness_us"].items()},
            "period_std_us": snap["period_us"]["std"]}


@pytest.mark.benchmark
@pytest.mark.parametrize("fifo", [False, True])
def test_scheduler_wakeup_lateness(benchmark, fifo):
    """The OS part of the lateness: the scheduler alone at 1 kHz, no I/O, no emulator."""
    figures = benchmark.pedantic(_wakeups, args=(1000.0, min(SECONDS, 10.0), fifo),
                                 rounds=1, iterations=1)
    benchmark.extra_info.update(figures)
    print("\n" + " ".join(f"{k}={v}" for k, v in figures.items()))
