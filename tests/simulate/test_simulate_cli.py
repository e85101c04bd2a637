"""``umac-ctrl simulate``: errors, JSON shape, determinism, divergence."""

import json
import subprocess
import sys
from pathlib import Path

import pytest

from umac_ctrl.cli import main
from umac_ctrl.config import override

ASYMMETRIC = Path(__file__).resolve().parents[2] / "config" / "asymmetric.yaml"


def run_cli(capsys, *argv):
    code = main(["simulate", *argv])
    out, err = capsys.readouterr()
    return code, out, err


def config_file(tmp_path, cfg, **overrides):
    for key, value in overrides.items():
        cfg = override(cfg, key, value)
    path = tmp_path / "sim.yaml"
    path.write_text(cfg.text)
    return str(path)


@pytest.mark.parametrize(
    "argv, words",
    [
        (["--controller", "lqr"], "unknown 'lqr'"),
        (["--uncertainty-scale", "-1"], "--uncertainty-scale"),
        (["--uncertainty-scale", "inf"], "finite"),
        (["--seed", "x"], "--seed: expected an integer"),
        (["--duration", "0"], "--duration"),
        (["--runs", "0"], "--runs"),
        (["--runs", "2", "--hardware-model"], "--hardware-model"),
        (["--compare", "--controller", "pd"], "exclude"),
        (["--config", "/nonexistent/x.yaml"], "x.yaml"),
        (["--asymmetry-spread", "0.1"], "--asymmetry-spread needs --runs"),
        (["--runs", "2", "--asymmetry-spread", "1"], "--asymmetry-spread: expected a value < 1"),
        (["--runs", "2", "--asymmetry-spread", "-0.1"], "--asymmetry-spread: expected a finite"),
        (["--runs", "2", "--asymmetry-spread", "0.95", "--config", str(ASYMMETRIC)],
         "whole car body on one side"),
    ],
)
def test_bad_usage_is_one_line_exit_2(capsys, argv, words):
    code, out, err = run_cli(capsys, *argv)
    assert code == 2 and out == ""
    assert len(err.strip().splitlines()) == 1 and words in err


def test_json_shape(capsys):
    code, out, _ = run_cli(capsys, "--controller", "ftstsmc", "--duration", "0.2", "--json")
    assert code == 0
    doc = json.loads(out)
    assert doc["controller"] == "ftstsmc" and doc["diverged"] is False
    assert doc["uncertainty_scale"] == 1.0 and doc["seed"] == 0 and doc["duration"] == 0.2
    assert [j["name"] for j in doc["joints"]][:3] == [
        "left_slider_1",
        "left_slider_2",
        "left_wheel",
    ]
    first = doc["joints"][0]
    assert set(first) == {"name", "rmse", "masse", "masse_ex_tank", "convergence_time"}
    assert first["rmse"] > 0 and first["masse"] is None  # 0.2 s never reaches t_ss = 3 s
    assert set(doc["saturation"]) == {j["name"] for j in doc["joints"]}


def test_same_seed_same_bytes_and_seeds_differ(capsys, tmp_path, cfg):
    path = config_file(tmp_path, cfg, **{"plant.disturbance.noise_std": 20.0})
    argv = ["--config", path, "--duration", "0.3", "--json", "--controller", "pd"]
    a = run_cli(capsys, *argv, "--seed", "5")[1]
    b = run_cli(capsys, *argv, "--seed", "5")[1]
    c = run_cli(capsys, *argv, "--seed", "6")[1]
    assert a == b and a != c
    assert json.loads(c)["seed"] == 6


def test_divergence_exits_1_without_nan(capsys, tmp_path, cfg):
    path = config_file(
        tmp_path,
        cfg,
        **{
            "safety.max_initial_error": [5.0, 5.0, 5.0],
            "trajectory.initial_error": [3.0, 0.0, 0.0],
        },
    )
    code, out, _ = run_cli(capsys, "--config", path, "--duration", "0.1", "--json")
    doc = json.loads(out)
    assert code == 1 and doc["diverged"] is True and "following-error" in doc["reason"]
    assert "NaN" not in out and doc["joints"] == []
    code, out, _ = run_cli(capsys, "--config", path, "--duration", "0.1")
    assert code == 1 and "DIVERGED" in out and "nan" not in out.lower()


def test_compare_prints_table_one_layout(capsys):
    code, out, _ = run_cli(capsys, "--compare", "--duration", "0.2")
    assert code == 0
    for title in (
        "RMSE (m | rad)",
        "MASSE (m | rad)",
        "RMSE: change vs ftsmc (%)",
        "RMSE: change vs ftstsmc (%)",
        "convergence time (s)",
        "peak load in the connecting rod",
    ):
        assert title in out
    rows = [line.split()[0] for line in out.split("RMSE (m | rad)")[1].splitlines()[2:7]]
    assert rows == ["ftsmc", "ftstsmc1", "ftstsmc", "iftstsmc", "pd"]


def test_compare_json_and_hardware_model(capsys):
    code, out, _ = run_cli(capsys, "--compare", "--duration", "0.1", "--json", "--hardware-model")
    doc = json.loads(out)
    assert code == 0 and doc["compare"] is True and doc["hardware_model"] is True
    assert [r["controller"] for r in doc["results"]] == [
        "ftsmc",
        "ftstsmc1",
        "ftstsmc",
        "iftstsmc",
        "pd",
    ]
    assert set(doc["change_percent"]) == {"vs_ftsmc", "vs_ftstsmc"}
    assert "ftsmc" not in doc["change_percent"]["vs_ftsmc"]


def test_monte_carlo_json(capsys):
    code, out, _ = run_cli(capsys, "--runs", "3", "--duration", "0.1", "--json")
    doc = json.loads(out)
    assert code == 0 and doc["runs"] == 3 and doc["diverged_runs"] == 0
    j = doc["joints"][0]
    assert 0 < j["rmse_median"] <= j["rmse_p95"]


def test_console_script_piped_has_no_progress_bar():
    proc = subprocess.run(
        [sys.executable, "-m", "umac_ctrl.cli", "simulate", "--duration", "0.05", "--json"],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert proc.returncode == 0 and proc.stderr == ""
    assert json.loads(proc.stdout)["controller"] == "iftstsmc"


def rmse_pairs(result):
    rmse = [j["rmse"] for j in result["joints"]]
    return list(zip(rmse[:3], rmse[3:], strict=True))


def test_the_asymmetric_plant_sets_the_sides_apart_and_loads_the_rod(capsys):
    code, out, _ = run_cli(capsys, "--compare", "--duration", "0.5", "--json")
    reference = json.loads(out)
    code2, out, _ = run_cli(capsys, "--compare", "--duration", "0.5", "--json",
                            "--config", str(ASYMMETRIC))
    asymmetric = json.loads(out)
    assert code == code2 == 0
    for ref, asym in zip(reference["results"], asymmetric["results"], strict=True):
        assert all(left == right for left, right in rmse_pairs(ref)), ref["controller"]
        assert ref["rod_peak"] == {"force": 0.0, "torque": 0.0}
        assert all(left != right for left, right in rmse_pairs(asym)), asym["controller"]
        assert asym["rod_peak"]["force"] > 0.1 and asym["rod_peak"]["torque"] > 0.0


def test_monte_carlo_asymmetry_spread_is_seeded_and_recorded(capsys):
    argv = ["--runs", "3", "--duration", "0.2", "--json", "--config", str(ASYMMETRIC)]
    spread = [run_cli(capsys, *argv, "--asymmetry-spread", "0.2") for _ in range(2)]
    fixed = run_cli(capsys, *argv)
    assert spread[0] == spread[1] and spread[0][0] == 0 == fixed[0]
    doc, plain = json.loads(spread[0][1]), json.loads(fixed[1])
    assert doc["asymmetry_spread"] == 0.2 and plain["asymmetry_spread"] == 0.0
    assert doc["joints"] != plain["joints"]
