"""The PC part for real, once: the loop's scheduler on the wall clock, with generous bounds
(it must pass on a slow machine with one core busy); and `run` warns from a stored verdict."""

from __future__ import annotations

import socket
import subprocess
import sys
from pathlib import Path

from umac_ctrl.config import load_config
from umac_ctrl.runtime.clock import MonotonicClock
from umac_ctrl.runtime.preflight import store
from umac_ctrl.runtime.preflight.verdict import Verdict
from umac_ctrl.runtime.preflight.wakeups import measure_wakeups

PROTOTYPE = Path(__file__).resolve().parents[2] / "config" / "prototype.yaml"


def test_real_wakeups_at_200_hz():
    run = measure_wakeups(200.0, MonotonicClock(spin_ns=200_000), 0.5, lambda k: 1000)
    s = run.summary()
    assert run.deadlines == 100 and run.cycles + run.missed == 100
    assert run.cycles >= 50  # most 5-ms deadlines are served even on a busy machine
    lat = s["lateness_us"]
    # Lateness below a period by construction (a later wake-up skips deadlines); the typical
    # wake-up is far earlier than that.
    assert 0.0 <= lat["p50"] <= lat["p99"] <= lat["max"] < 5000.0
    assert lat["p50"] < 2500.0
    assert s["compute_us"]["max"] == 1.0


def test_run_warns_from_the_stored_verdict_before_anything_else(tmp_path):
    with socket.socket() as s:  # a port nobody listens on: run fails right after the warning
        s.bind(("127.0.0.1", 0))
        url = f"tcp://127.0.0.1:{s.getsockname()[1]}"
    config = tmp_path / "umac.yaml"
    text = PROTOTYPE.read_text().replace("udp://192.168.0.200:1025", url)
    config.write_text(text.replace("  dir: runs ", f"  dir: {tmp_path / 'runs'} ", 1))
    store.save(load_config(config), url, Verdict(False, 500.0, 120.0, "slow link"))
    proc = subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "run", "--config", str(config),
                           "--yes", "--json"], cwd=tmp_path, capture_output=True, text=True,
                          timeout=60, stdin=subprocess.DEVNULL)
    assert proc.stderr.splitlines()[0].startswith(
        "umac-ctrl run: warning: loop.rate_hz 500 Hz is above the 120 Hz that the last "
        "preflight (")
    assert f"over {url};" in proc.stderr
    assert proc.returncode == 1  # nobody there
