"""Preflight against the emulator process it starts itself (no --url), as dry-run does: a
verdict at the default rate; a 3-ms controller fails below 300 Hz and says why; the stored
verdict makes dry-run warn."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from umac_ctrl.config import default_config_path, load_config

CLI = [sys.executable, "-m", "umac_ctrl.cli"]
SLOW = "--emulator-arg=--latency-us=3000"


def _cli(*args, cwd):
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=90,
                          stdin=subprocess.DEVNULL)


def test_a_verdict_at_the_default_rate(tmp_path):
    proc = _cli("preflight", "--duration", "0.4", "--json", cwd=tmp_path)
    report = json.loads(proc.stdout)
    verdict, link, pc = report["verdict"], report["link"], report["pc"]
    assert proc.returncode == (0 if verdict["ok"] else 1), proc.stderr
    assert verdict["rate_hz"] == 1000.0
    if link["gave_up"]:  # the emulator stalled altogether on this busy VM: the loop would abort
        assert not verdict["ok"] and verdict["max_rate_hz"] == 0.0
        assert "exchanges in a row" in verdict["reason"]
    else:
        assert verdict["max_rate_hz"] > 0 and verdict["reason"].startswith("round trip p99 ")
        assert link["exchanges"] + link["missed"] == 400
    assert link["started"] and link["url"].startswith("udp://127.0.0.1:")
    assert "EMULATED" in link["identity"]["type"] and link["identity"]["cid"] > 0
    assert set(link["rtt_us"]) == {"p50", "p99", "max"} and isinstance(link["timeouts"], int)
    assert 0 < link["rtt_us"]["p50"] <= link["rtt_us"]["p99"] <= link["rtt_us"]["max"]
    assert pc["controller"] == "iftstsmc" and pc["compute_us"]["p99"] > 0
    assert pc["without_measures"]["cycles"] + pc["without_measures"]["missed"] == 400
    assert "gc.freeze() + gc.disable()" in pc["with_measures"]["applied"]
    assert {f["name"] for f in pc["findings"]} >= {"CPU frequency", "cores", "swap"}
    stored = json.loads((tmp_path / "runs" / "preflight.json").read_text())
    assert [v["max_rate_hz"] for v in stored.values()] == [verdict["max_rate_hz"]]


def test_a_slow_controller_fails_below_300_hz_and_dry_run_warns(tmp_path):
    proc = _cli("preflight", SLOW, "--duration", "0.4", cwd=tmp_path)
    assert proc.returncode == 1, proc.stdout + proc.stderr
    lines = proc.stdout.splitlines()
    assert lines[0].startswith("this PC: ") and any(ln.startswith("link: ") for ln in lines)
    verdict = lines[-1]
    (stored,) = json.loads((tmp_path / "runs" / "preflight.json").read_text()).values()
    fits = stored["max_rate_hz"]
    assert verdict.startswith("not ok at 1000 Hz: "), verdict
    if "in a row" not in verdict:  # unless the emulator stalled altogether on this busy VM
        assert "> 80 % of the 1000-us period (800 us)" in verdict
        assert f"fits up to {fits:g} Hz" in verdict
        assert 0 < fits < 300, proc.stdout  # a 3-ms reply: at most 0.8 / 3 ms = 266 Hz
    # The stored verdict is for this config over this (slow) emulator: dry-run warns ...
    run = _cli("dry-run", SLOW, "--duration", "0.05", cwd=tmp_path)
    warning = f"umac-ctrl dry-run: warning: loop.rate_hz 1000 Hz is above the {fits:g} Hz"
    assert warning in run.stderr, run.stderr
    # ... and not at a rate within it (this busy machine's figure, whatever it is).
    if fits >= 2:
        run = _cli("dry-run", SLOW, "--duration", "0.1", "--rate", f"{fits // 2:g}",
                   cwd=tmp_path)
        assert "above the" not in run.stderr, run.stderr


def test_over_the_emulators_serial_line_the_writes_count_too(tmp_path):
    config = tmp_path / "serial.yaml"
    packaged = load_config(default_config_path()).source.read_text()
    config.write_text(packaged.replace("  url: udp://127.0.0.1:0",
                                       "  url: serial:///dev/ttyS0?baud=115200", 1))
    proc = _cli("preflight", "--config", str(config), "--rate", "100", "--duration", "0.2",
                "--json", cwd=tmp_path)
    link = json.loads(proc.stdout)["link"]
    assert link["url"].startswith("serial:///dev/pts/") and link["url"].endswith("?baud=115200")
    assert link["exchanges"] >= 1 and "EMULATED" in link["identity"]["type"]
    assert link["writes_wire_us"] == pytest.approx(91 * 10 / 115200 * 1e6)
