"""`umac-ctrl bench`: micro-benchmarks judged as ratios to a calibration of the same run, the
whole-run figures scaled to the reference machine, and a prompt stop on SIGINT/SIGTERM."""

from __future__ import annotations

import json
import signal
import subprocess
import time

import pytest
from reliability_helpers import CLI

from umac_ctrl import bench
from umac_ctrl.bench import REFERENCE_CAL_US, Calibration, calibrate, calibration_line


def test_a_micro_benchmark_is_its_time_over_the_calibration(monkeypatch):
    monkeypatch.setattr(bench, "median_us", lambda fn, n, warmup=None: 30.0)
    figure = bench._timed_figure(1.2, lambda: (lambda: None), 10, 10)
    fast, slow = Calibration(python_us=50.0, rtt_us=20.0), Calibration(python_us=20.0,
                                                                       rtt_us=20.0)
    m = figure(True, fast)
    assert m.value == pytest.approx(0.6) and m.passed and m.detail == "30.0 us"
    # The same 30 us on a machine twice as fast per Python operation is a miss.
    m = figure(True, slow)
    assert m.value == pytest.approx(1.5) and not m.passed


def test_slowdown_is_relative_to_the_reference_machine():
    assert Calibration(REFERENCE_CAL_US * 2.5, 80.0).slowdown == pytest.approx(2.5)
    line = calibration_line([Calibration(34.0, 80.0), Calibration(51.0, 90.0)])
    assert line.startswith("calibration: 1 cal = 34.0-51.0 us")
    assert "2.00-3.00x slower" in line and "bare UDP round trip 80.0-90.0 us" in line


def test_calibration_measures_a_workload_and_a_loopback_round_trip():
    cal = calibrate(quick=True)
    assert cal.python_us > 0 and cal.rtt_us > 0
    assert bench.python_workload() == bench.python_workload()  # a fixed workload


def test_json_carries_the_calibration_of_each_figure():
    proc = subprocess.run([*CLI, "bench", "--quick", "--only", "codec,log-handoff", "--json"],
                          capture_output=True, text=True, timeout=120, check=False)
    assert proc.returncode in (0, 1), proc.stderr
    out = json.loads(proc.stdout)
    assert out["reference_cal_us"] == REFERENCE_CAL_US and out["interrupted"] is None
    assert len(out["calibration"]) == 2
    for row, cal in zip(out["figures"], out["calibration"], strict=True):
        assert row["unit"] == "cal" and row["target"].endswith(" cal")
        absolute_us = float(row["detail"].split()[0])
        assert row["value"] == pytest.approx(absolute_us / cal["python_us"], rel=0.01)


@pytest.mark.parametrize(("sig", "figure", "after"), [(signal.SIGINT, "loop-udp", "loop-tcp"),
                                                      (signal.SIGTERM, "monte-carlo", "codec")])
def test_a_signal_stops_the_bench_at_once(sig, figure, after):
    """loop-udp runs a real-time session (which takes the signal itself); monte-carlo is a long
    in-process computation. Either way the bench ends within seconds, exit 1, saying why, and
    runs no further figure."""
    proc = subprocess.Popen([*CLI, "bench", "--only", f"{figure},{after}"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL)
    try:
        line = proc.stderr.readline()
        assert line.startswith(f"measuring {figure}"), line
        time.sleep(2.0)  # well inside the figure (20 s and about a minute long)
        sent = time.monotonic()
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
        took = time.monotonic() - sent
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, err
    assert f"stopped by {sig.name} after 0 of 2 figures" in err
    assert f"measuring {after}" not in err and "Traceback" not in err
    assert out.startswith("| figure")
    assert took < 20.0  # generous: the figure itself would take far longer


def test_figures_compared_with_each_other_are_timed_in_turn():
    calls: list[str] = []
    medians = bench.medians_us([lambda: calls.append("bare"), lambda: calls.append("ours")], 20,
                               warmup=2)
    assert calls == ["bare", "ours"] * 22  # two untimed rounds, then 20 timed, interleaved
    assert len(medians) == 2
    assert all(m >= 0.0 for m in medians)
