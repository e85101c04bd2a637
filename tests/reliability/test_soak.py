"""Soak: a long `umac-ctrl dry-run` at 1 kHz (30 minutes by default; SOAK_SECONDS=N to change).

Not in CI (@slow). The electro-coating cycle lasts 26 s and turns each wheel by 6π, so the
soak runs a CSV trajectory that plays the cycle forwards and then backwards, over and over.
Reported and asserted: missed cycles, the dry-run's resident memory at half time versus at
the end (start-up, which builds the 30-minute trajectory and peaks near 0.5 GB, can take more
than ten seconds on a slow machine; by half time it is long over), and the log's integrity
(complete, every executed cycle present, no drops). Also reported: the CPU time the hypervisor
took from this machine during the run ("steal" in /proc/stat), because on a virtual machine
that, not the service, stalls both processes.

It runs with the product's own limits: the 50-ms watchdog, the default echo lag and the
wheels' 0.2-rad following-error limit. On a VM that stalls both processes for tens of
milliseconds now and then (the Xeon VM of 2026-12-14 did, every few minutes:
docs/benchmarks.md#soak) those limits end the run, safely and by design;
SOAK_WATCHDOG_MS=N (the echo lag follows it) and SOAK_WHEEL_LIMIT=rad relax them there. The
50-ms path itself (motors killed, abort, log complete) is what the host-loss and fault-matrix
tests assert.
"""

from __future__ import annotations

import json
import os
import re
import subprocess
import time
from pathlib import Path

import numpy as np
import pytest
from reliability_helpers import CLI, EMULATOR_CONFIG

from umac_ctrl.config import load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.trajectory import trajectory_from_config

SECONDS = float(os.environ.get("SOAK_SECONDS", "1800"))
CSV_HZ = 200.0  # the trajectory is a spline through these samples
WARMUP_S = 10.0  # RSS is sampled from here on
MAX_MISSED = 0.005  # the loop target (≤ 0.5 % missed at 1 kHz)
MAX_RSS_GROWTH_MB = 20.0
# Relaxed limits for a VM that stalls (module docstring); unset, the product's own.
WATCHDOG_MS = int(os.environ["SOAK_WATCHDOG_MS"]) if "SOAK_WATCHDOG_MS" in os.environ else None
WHEEL_LIMIT = float(os.environ["SOAK_WHEEL_LIMIT"]) if "SOAK_WHEEL_LIMIT" in os.environ else None


def back_and_forth_csv(path: Path, seconds: float) -> None:
    """The 26-s cycle forwards, then time-reversed (wheels turn back), repeated."""
    cycle = trajectory_from_config(load_config(EMULATOR_CONFIG))
    period = cycle.duration
    t = np.arange(0.0, seconds + 1.0, 1.0 / CSV_HZ)
    phase = np.mod(t, 2 * period)
    local = np.where(phase <= period, phase, 2 * period - phase)
    q = np.array([cycle.sample(float(s))[0] for s in local])
    np.savetxt(path, np.column_stack([t, q]), delimiter=",", fmt="%.9g",
               header="t," + ",".join(f"q{i}" for i in range(q.shape[1])))


def _replace_once(text: str, old: str, new: str) -> str:
    if old not in text:
        raise AssertionError(f"the emulator config no longer holds {old!r}")
    return text.replace(old, new, 1)


def soak_config(tmp_path: Path, seconds: float) -> Path:
    csv = tmp_path / "soak.csv"
    back_and_forth_csv(csv, seconds)
    text = EMULATOR_CONFIG.read_text()
    text = text.replace("kind: electrocoating", "kind: csv", 1)
    text = text.replace("csv_path: null", f"csv_path: {csv}", 1)
    # As on the prototype PC: SCHED_FIFO where permitted (the run lists it as refused if not).
    text = text.replace("sched_fifo: false", "sched_fifo: true", 1)
    if WATCHDOG_MS is not None:
        text = _replace_once(text, "watchdog_timeout_ms: 50 ",
                             f"watchdog_timeout_ms: {WATCHDOG_MS} ")
        text = _replace_once(text, "heartbeat_echo_max_lag: 100 ",
                             f"heartbeat_echo_max_lag: {WATCHDOG_MS} ")
    if WHEEL_LIMIT is not None:
        # A frozen emulator freezes its plant while the reference runs on: at the wheels'
        # 2.3 rad/s a 100-ms stall alone is 0.23 rad of following error.
        text = _replace_once(text, "following_error_limit: [0.02, 0.02, 0.2]",
                             f"following_error_limit: [0.02, 0.02, {WHEEL_LIMIT}]")
    path = tmp_path / "soak.yaml"
    path.write_text(text)
    return path


def steal_s() -> float:
    """CPU time the hypervisor has taken from this machine since boot, all CPUs (s)."""
    fields = Path("/proc/stat").read_text().split("\n", 1)[0].split()
    return int(fields[8]) / os.sysconf("SC_CLK_TCK")


def rss_mb(pid: int) -> float:
    status = Path(f"/proc/{pid}/status").read_text()
    return int(re.search(r"VmRSS:\s+(\d+) kB", status).group(1)) / 1024.0


@pytest.mark.slow
@pytest.mark.timeout(SECONDS + 300)  # the run itself, plus start-up, the log and the checks
def test_soak(tmp_path):
    config = soak_config(tmp_path, SECONDS)
    log = tmp_path / "soak.mcap"
    proc = subprocess.Popen([*CLI, "dry-run", "--config", str(config), "--json", "--transport",
                             "udp", "--duration", str(SECONDS), "--log", str(log)],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            stdin=subprocess.DEVNULL, cwd=tmp_path)
    samples, steals = [], [steal_s()]
    try:
        start = time.monotonic()
        while proc.poll() is None:
            elapsed = time.monotonic() - start
            steals.append(steal_s())
            if elapsed >= WARMUP_S:
                try:
                    samples.append((elapsed, rss_mb(proc.pid)))
                except (OSError, AttributeError):
                    break  # exiting
            time.sleep(1.0)
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    result = json.loads(out)
    loop = result["loop"]
    served = loop["cycles"] + loop["missed"]
    missed = loop["missed"] / served
    per_second = np.diff(steals)
    steal = (f"host steal {steals[-1] - steals[0]:.2f} s, worst second {per_second.max():.2f} s, "
             f"{int((per_second > 0.01).sum())} seconds over 10 ms")
    # A run that ended early (a host stall trips the product's limits by design) says why.
    assert proc.returncode == 0 and result["stop_reason"] == "completed", (
        f"the soak ended after {loop['cycles']} cycles: {result['stop_reason']}; {steal}\n{err}")
    half = next(rss for t, rss in samples if t >= SECONDS / 2)
    growth = samples[-1][1] - half
    limits = "product limits" if WATCHDOG_MS is WHEEL_LIMIT is None else (
        f"relaxed: watchdog {WATCHDOG_MS} ms, wheel limit {WHEEL_LIMIT} rad")
    print(f"\nsoak {SECONDS:g} s ({limits}): {result['stop_reason']}; "
          f"{loop['cycles']} cycles, missed {loop['missed']} ({100 * missed:.3f} %), lateness "
          f"p99 {loop['lateness_us']['p99']:.0f} us max {loop['lateness_us']['max']:.0f} us, "
          f"comm failures {loop['comm_failures']}; RSS {samples[0][1]:.1f} MB after warm-up, "
          f"{half:.1f} MB at half time -> {samples[-1][1]:.1f} MB at the end "
          f"(max {max(s for _, s in samples):.1f} MB); {steal}")
    assert served == round(SECONDS * loop["rate_hz"])
    assert missed <= MAX_MISSED
    assert growth <= MAX_RSS_GROWTH_MB
    run = read_log(log)
    assert run.complete and run.stop_reason == "completed"
    assert run.cycles == loop["cycles"]
    cycles = run.state["cycle"]
    assert (np.diff(cycles) > 0).all()  # in order, none twice
    assert run.summary["drops"] == 0
