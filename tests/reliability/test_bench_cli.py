"""`umac-ctrl bench`: the table's shape, --json, --only, and n/a rows for missing parts."""

from __future__ import annotations

import json

from reliability_helpers import run_cli

from umac_ctrl.bench import Figure, Measurement, Unavailable, measure


def test_quick_codec_table_has_one_row_and_the_machine_line():
    proc = run_cli("bench", "--quick", "--only", "codec")
    assert proc.returncode in (0, 1), proc
    lines = proc.stdout.strip().splitlines()
    header, rule, row, blank, host = lines
    cells = [c.strip() for c in header.strip("|").split("|")]
    assert cells == ["figure", "target", "measured", "result"]
    assert set(rule) <= {"|", "-"}
    figure, target, measured, verdict = (c.strip() for c in row.strip("|").split("|"))
    assert figure == "cycle codec encode+decode" and target == "<= 20 us"
    assert measured.endswith(" us") and float(measured.split()[0]) > 0
    assert verdict in ("pass", "FAIL") and (verdict == "pass") == (proc.returncode == 0)
    assert blank == ""
    for key in ("cpu", "cores", "python", "numpy", "date"):
        assert f"{key} " in host
    assert "Traceback" not in proc.stderr


def test_json_output():
    proc = run_cli("bench", "--quick", "--only", "codec,log-handoff", "--json")
    assert proc.returncode in (0, 1), proc
    out = json.loads(proc.stdout)
    assert out["quick"] is True and set(out["machine"]) == {"cpu", "cores", "python", "numpy",
                                                            "date"}
    assert [f["name"] for f in out["figures"]] == ["codec", "log-handoff"]
    for f in out["figures"]:
        assert f["value"] > 0 and isinstance(f["passed"], bool)


def test_unknown_figure_is_a_usage_error():
    proc = run_cli("bench", "--only", "codec,warp-drive")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("umac-ctrl bench: --only: unknown figure(s) warp-drive; known:")
    assert len(proc.stderr.splitlines()) == 1


def test_a_missing_prerequisite_is_an_na_row_not_a_crash():
    def needs_hardware(quick: bool) -> Measurement:
        raise Unavailable("no UMAC on this network")

    def broken(quick: bool) -> Measurement:
        raise ImportError("x", name="hil_sim.plant")

    for run, reason in ((needs_hardware, "no UMAC on this network"),
                        (broken, "hil_sim.plant is not available")):
        r = measure(Figure("x", "x", "<= 1 us", "us", run), quick=True)
        assert r.value is None and r.passed is None
        assert r.measured() == f"n/a ({reason})" and r.verdict() == "-"
