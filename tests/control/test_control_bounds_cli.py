"""`umac-ctrl bounds` through the CLI entry point, and once as a real subprocess."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from umac_ctrl.cli import main


def test_human_table_for_ftstsmc(capsys):
    assert main(["bounds", "--controller", "ftstsmc"]) == 0
    out = capsys.readouterr().out
    assert "3.8235  8.3523  183.35" in out
    assert "bound 1/(1−α) + 1/(β−1) = 3.94 s, worst case (|e0| → ∞) = 3.28 s" in out
    assert "left_slider_1" in out


def test_json_for_iftstsmc_with_eq16(capsys):
    assert main(["bounds", "--controller", "iftstsmc", "--json", "--lambda-t1", "2",
                 "--lambda-t2", "3"]) == 0
    rep = json.loads(capsys.readouterr().out)
    entry = rep["gain_sets"][0]
    assert round(entry["sliding"]["bound"]) == 102
    assert entry["lyapunov"][0]["eq16"]["bound"] > 0
    assert len(entry["joints"]) == 6 and rep["controller"] == "iftstsmc"


@pytest.mark.parametrize("name", ["pd", "ftsmc"])
def test_no_bounds_for_pd_and_ftsmc_is_exit_2(name, capsys):
    assert main(["bounds", "--controller", name]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no fixed-time figures" in err


def test_bad_gain_in_config_is_exit_2(tmp_path, capsys):
    from umac_ctrl.config import default_config_path
    text = default_config_path().read_text().replace("beta: 1.01", "beta: 1.0")
    cfg = tmp_path / "bad.yaml"
    cfg.write_text(text)
    assert main(["bounds", "--controller", "iftstsmc", "--config", str(cfg)]) == 2
    err = capsys.readouterr().err
    assert "beta" in err and err.count("\n") == 1


def test_lambda_flags_go_together(capsys):
    assert main(["bounds", "--controller", "ftstsmc", "--lambda-t1", "1"]) == 2
    assert "go together" in capsys.readouterr().err


def test_subprocess_json():
    res = subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "bounds", "--controller",
                          "ftstsmc1", "--json"], capture_output=True, text=True, timeout=60)
    assert res.returncode == 0, res.stderr
    rep = json.loads(res.stdout)
    assert rep["gain_sets"][0]["sliding"] is None
