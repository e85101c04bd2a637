"""Replay, report and the log commands on logs of real closed-loop runs."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from logs_synth import NAMES, synthetic_run

from umac_ctrl.cli import main as cli_main
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.report import FIGURES, METRICS

CYCLES = 1500


def _run(path, controller="iftstsmc"):
    """A logged run whose close summary carries its own metrics, as the service's does."""
    assert synthetic_run(path, CYCLES, controller, queue_size=CYCLES + 10).complete
    return read_log(path)


@pytest.fixture(scope="module")
def runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("runs")
    return [_run(base / f"run{i}.mcap", c) for i, c in enumerate(("iftstsmc", "ftstsmc", "pd"))]


def test_replay_is_bit_identical(runs, capsys):
    for log in runs:
        assert cli_main(["replay", str(log.path), "--json"]) == 0
        out = json.loads(capsys.readouterr().out)
        assert out["max_abs_deviation"] == 0.0 and out["identical"]
        assert out["first_difference"] is None and not out["counterfactual"]
        assert out["cycles"] == CYCLES and out["controller"] == log.run["controller"]
        assert [j["name"] for j in out["joints"]] == NAMES
        assert out["method"] == "sequence"  # all cycles at once reproduced the log


def test_a_difference_is_judged_by_stepping_cycle_by_cycle(tmp_path):
    from umac_ctrl.logs.replay import replay

    path = tmp_path / "run.mcap"
    log = _run(path)
    log.control["u_raw"][700, 2] += 1e-9  # as if the logged output had come out otherwise
    result = replay(log)
    assert result.method == "steps" and not result.identical
    assert result.first_difference.cycle == 700 and result.first_difference.field == "u_raw"
    assert result.max_abs_deviation == pytest.approx(1e-9, rel=1e-3)


def test_a_difference_in_a_log_of_another_version_says_so(tmp_path):
    from umac_ctrl import __version__
    from umac_ctrl.commands.replay import version_note
    from umac_ctrl.logs.replay import replay

    log = _run(tmp_path / "run.mcap")
    assert log.metadata["environment"]["umac_ctrl"] == __version__
    assert version_note(replay(log)) is None  # identical: nothing to explain
    log.control["u_raw"][10, 0] += 1e-12
    assert version_note(replay(log)) is None  # same version: the difference is real
    log.metadata["environment"]["umac_ctrl"] = "0.0.1"
    result = replay(log)
    assert result.written_by == "0.0.1"
    assert f"umac_ctrl 0.0.1, this is {__version__}" in version_note(result)


def test_replay_goes_on_past_cycles_the_scheduler_skipped(tmp_path, capsys):
    # A late deadline is skipped, not caught up: the cycle index jumps, but no row was dropped
    # and the controller was stepped once per logged row, so replay must cover every row.
    path = tmp_path / "skips.mcap"
    assert synthetic_run(path, CYCLES, skip_every=50, queue_size=CYCLES + 10).complete
    assert cli_main(["replay", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["identical"] and out["cycles"] == CYCLES - CYCLES // 50


def test_replay_finds_the_first_cycle_of_an_altered_gain(runs, tmp_path, capsys):
    gains = tmp_path / "gains.yaml"
    gains.write_text("iftstsmc: {k3: 56.7}\n")  # logged 56.69
    assert cli_main(["replay", str(runs[0].path), "--gains", str(gains), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["counterfactual"] and out["max_abs_deviation"] > 0.0
    first = out["first_difference"]
    assert first["cycle"] == 0 and first["field"] == "u_raw" and first["t"] == 0.0
    assert first["logged"] == runs[0].control["u_raw"][0, NAMES.index(first["joint"])]
    assert first["logged"] != first["replayed"]

    # a gain that only matters once the adaptive weights move: the difference appears later
    gains.write_text("gamma: 501.0\n")
    assert cli_main(["replay", str(runs[0].path), "--gains", str(gains)]) == 0
    text = capsys.readouterr().out
    assert "open-loop counterfactual" in text and "first difference at cycle 1 " in text


def test_replay_of_another_controller_is_a_counterfactual(runs, capsys):
    assert cli_main(["replay", str(runs[2].path), "--controller", "ftsmc"]) == 0
    out = capsys.readouterr().out
    assert "open-loop counterfactual" in out and "pd run" in out


def test_report_on_one_and_three_logs(runs, tmp_path):
    pytest.importorskip("matplotlib", reason="the figures need the plot extra (the test extra "
                        "brings it: pip install -e '.[test]')")
    for chosen in (runs[:1], runs):
        out = tmp_path / f"report{len(chosen)}"
        # a child process: matplotlib keeps its font files open for the life of a process
        done = subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "report",
                               *[str(r.path) for r in chosen], "--out", str(out)],
                              capture_output=True, text=True, timeout=120)
        assert done.returncode == 0, done.stderr
        for name in ("metrics.md", "metrics.json", *FIGURES):
            assert (out / name).stat().st_size > 0, name
            assert str(out / name) in done.stdout
        table = json.loads((out / "metrics.json").read_text())["runs"]
        assert [t["controller"] for t in table] == [r.run["controller"] for r in chosen]
        for entry, log in zip(table, chosen, strict=True):
            assert entry["joints"] == log.summary["metrics"]  # the run's own figures
            assert entry["stop_reason"] == "completed" and entry["cycles"] == CYCLES
        for name in FIGURES:
            assert (out / name).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
        md = (out / "metrics.md").read_text()
        for entry in table:
            assert md.count(f"| {entry['label']} |") == len(METRICS)
            assert f"| {entry['label']} | {entry['joints'][0]['rmse']:.4g} |" in md


def test_report_without_matplotlib_writes_tables_and_says_how(runs, tmp_path, capsys,
                                                              monkeypatch):
    monkeypatch.setitem(__import__("sys").modules, "matplotlib", None)  # import now fails
    assert cli_main(["report", str(runs[0].path), "--out", str(tmp_path / "r")]) == 0
    assert "pip install 'umac-ctrl[plot]'" in capsys.readouterr().out
    assert sorted(p.name for p in (tmp_path / "r").iterdir()) == ["metrics.json", "metrics.md"]


def test_log_info_lists_channels_and_stop_reason(runs, capsys):
    assert cli_main(["log", "info", str(runs[0].path)]) == 0
    out = capsys.readouterr().out
    assert "complete" in out and "stop reason: completed" in out
    assert f"/state {CYCLES:>15} messages".replace(" ", "") in out.replace(" ", "")


def test_repair_of_a_complete_log_copies_it_and_never_overwrites(runs, tmp_path, capsys):
    out = tmp_path / "copy.mcap"
    assert cli_main(["log", "repair", str(runs[0].path), "-o", str(out)]) == 0
    assert "complete already" in capsys.readouterr().out
    copy = read_log(out)
    assert copy.complete and copy.stop_reason == "completed"
    assert copy.state["q"].tobytes() == runs[0].state["q"].tobytes()
    assert cli_main(["log", "repair", str(runs[0].path), "-o", str(out)]) == 2
    assert "refusing to overwrite" in capsys.readouterr().err


@pytest.mark.parametrize("content", [b"", b"not an mcap file at all", b"\x89MCAP0\r\n\x01\x02"])
@pytest.mark.parametrize("command", [["log", "info"], ["log", "repair"], ["replay"], ["report"]])
def test_bad_input_is_one_line_and_exit_2(tmp_path, capsys, content, command):
    bad = tmp_path / "bad.mcap"
    bad.write_bytes(content)
    extra = ["--out", str(tmp_path / "r")] if command == ["report"] else []
    assert cli_main([*command, str(bad), *extra]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and str(bad) in err and "Traceback" not in err


def test_missing_file_is_one_line_and_exit_2(tmp_path, capsys):
    assert cli_main(["log", "info", str(tmp_path / "nope.mcap")]) == 2
    assert "cannot read" in capsys.readouterr().err
