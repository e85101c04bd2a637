"""`umac-ctrl bench`: the table's shape, --json, --only, n/a rows for missing parts, and the
exit code (1 exactly when a measured figure misses its target)."""

from __future__ import annotations

import argparse
import json

import pytest
from reliability_helpers import run_cli

from umac_ctrl import bench
from umac_ctrl.bench import Figure, Measurement, Unavailable, measure

MACHINE_KEYS = ("cpu", "cores", "python", "numpy", "date")


def _declared(name: str) -> Figure:
    return next(f for f in bench.FIGURES if f.name == name)


def test_quick_codec_table_has_one_row_and_the_machine_line():
    proc = run_cli("bench", "--quick", "--only", "codec")
    lines = proc.stdout.strip().splitlines()
    header, rule, row, blank = lines[:4]
    cells = [c.strip() for c in header.strip("|").split("|")]
    assert cells == ["figure", "target", "measured", "result"]
    assert set(rule) <= {"|", "-"}
    figure, target, measured, verdict = (c.strip() for c in row.strip("|").split("|"))
    codec = _declared("codec")
    assert figure == codec.title and target == codec.target
    value, unit = measured.split()[:2]
    assert float(value) > 0 and unit == codec.unit
    # Whether a timing target is met depends on the machine; the exit code must agree with it.
    assert verdict in ("pass", "FAIL") and (verdict == "pass") == (proc.returncode == 0), proc
    assert blank == ""
    host = [ln for ln in lines[4:] if ln.startswith("machine: ")]
    assert len(host) == 1 and all(f"{key} " in host[0] for key in MACHINE_KEYS)
    assert "Traceback" not in proc.stderr


def test_json_output():
    proc = run_cli("bench", "--quick", "--only", "codec,log-handoff", "--json")
    out = json.loads(proc.stdout)
    assert out["quick"] is True and set(out["machine"]) == set(MACHINE_KEYS)
    assert [f["name"] for f in out["figures"]] == ["codec", "log-handoff"]
    for f in out["figures"]:
        assert f["value"] > 0 and isinstance(f["passed"], bool)
    assert proc.returncode == (0 if all(f["passed"] for f in out["figures"]) else 1), proc


def test_unknown_figure_is_a_usage_error():
    proc = run_cli("bench", "--only", "codec,warp-drive")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr.startswith("umac-ctrl bench: --only: unknown figure(s) warp-drive; known:")
    assert len(proc.stderr.splitlines()) == 1


def _figure(name: str, outcome: Measurement | Exception) -> Figure:
    def run(quick: bool, *_calibration: object) -> Measurement:
        if isinstance(outcome, Exception):
            raise outcome
        return outcome

    return Figure(name, name, "<= 1 us", "us", run)


def test_a_missing_prerequisite_is_an_na_row_not_a_crash():
    for outcome, reason in ((Unavailable("no UMAC on this network"), "no UMAC on this network"),
                            (ImportError("x", name="hil_sim.plant"),
                             "hil_sim.plant is not available")):
        r = measure(_figure("x", outcome), quick=True)
        assert r.value is None and r.passed is None
        assert r.measured() == f"n/a ({reason})" and r.verdict() == "-"


@pytest.mark.parametrize(
    ("outcomes", "code"),
    [
        ([Measurement(0.5, True)], 0),
        ([Measurement(0.5, True), Measurement(2.0, False)], 1),
        ([Measurement(0.5, True), Unavailable("no UMAC")], 0),  # n/a is not a failure
        ([RuntimeError("socket refused")], 0),  # a broken measurement is n/a, not a failure
        ([Unavailable("no UMAC"), Measurement(2.0, False)], 1),
    ],
)
def test_exit_code_is_1_exactly_when_a_measured_figure_fails(monkeypatch, capsys, outcomes,
                                                             code):
    figures = tuple(_figure(f"f{i}", o) for i, o in enumerate(outcomes))
    monkeypatch.setattr(bench, "FIGURES", figures)
    monkeypatch.setattr(bench, "NAMES", tuple(f.name for f in figures))
    assert bench.run(argparse.Namespace(only=None, quick=True, json=True)) == code
    rows = json.loads(capsys.readouterr().out)["figures"]
    assert [r["name"] for r in rows] == [f.name for f in figures]
    assert [r["passed"] for r in rows] == [o.passed if isinstance(o, Measurement) else None
                                           for o in outcomes]
