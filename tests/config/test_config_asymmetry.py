"""plant.asymmetry: its defaults, the shipped asymmetric study config and one-line problems."""

from __future__ import annotations

import importlib.resources
import math
import subprocess
import sys

import pytest
from config_helpers import ROOT, edit, emulator_data, problems_of, write

from umac_ctrl.config import load_config

ASYMMETRIC = ROOT / "config" / "asymmetric.yaml"


def test_every_key_is_optional_and_defaults_to_identical_sides(tmp_path):
    data = emulator_data()
    del data["plant"]["asymmetry"]
    asym = load_config(write(tmp_path, data)).plant.asymmetry
    assert (asym.com_offset, asym.friction_scale, asym.drive_gain, asym.disturbance_phase,
            asym.noise_streams) == (0.0, (1.0, 1.0), (1.0, 1.0), (0.0, 0.0), "shared")
    assert asym == load_config(ROOT / "config" / "emulator.yaml").plant.asymmetry


def test_the_study_config_is_the_emulator_config_with_an_asymmetric_plant():
    study, base = load_config(ASYMMETRIC), load_config(ROOT / "config" / "emulator.yaml")
    asym = study.plant.asymmetry
    assert asym.com_offset == 0.05 and asym.rod_length == 2.0
    assert asym.friction_scale == (1.0, 1.1) and asym.drive_gain == (1.0, 0.9)
    assert asym.disturbance_phase == (0.0, math.pi / 2) and asym.noise_streams == "per_side"
    # Nothing else differs: not the machine, the gains, the trajectory or the reference plant.
    for section in ("machine", "controller", "trajectory", "loop", "transport", "safety"):
        assert getattr(study, section) == getattr(base, section), section
    assert study.plant.coupling == base.plant.coupling
    assert study.plant.friction == base.plant.friction
    assert study.plant.disturbance == base.plant.disturbance


def test_the_study_config_is_installed_with_the_package():
    data = importlib.resources.files("umac_ctrl") / "data" / "asymmetric.yaml"
    assert data.is_file() and data.read_text(encoding="utf-8") == ASYMMETRIC.read_text("utf-8")


CASES = {
    "a side's scale": (
        {"plant.asymmetry.friction_scale": [1.0, -1.0]},
        "plant.asymmetry.friction_scale[1]: expected a positive number, got -1.0"),
    "three sides": (
        {"plant.asymmetry.drive_gain": [1.0, 0.9, 0.8]},
        "plant.asymmetry.drive_gain: expected a positive number, or a list [left, right] of "
        "them, got a list of 3 items"),
    "a phase that is not a number": (
        {"plant.asymmetry.disturbance_phase": "quarter"},
        "plant.asymmetry.disturbance_phase: expected a number, or a list [left, right] of "
        "them, got 'quarter'"),
    "the whole car body on one side": (
        {"plant.asymmetry.com_offset": -1.5},
        "plant.asymmetry.com_offset: expected |com_offset| < rod_length / 2 (1, so that each "
        "side carries part of the car body), got -1.5"),
    "no rod": (
        {"plant.asymmetry.rod_length": 0},
        "plant.asymmetry.rod_length: expected a positive number, got 0"),
    "a near-miss stream mode": (
        {"plant.asymmetry.noise_streams": "per-side"},
        "plant.asymmetry.noise_streams: expected one of shared, per_side, got 'per-side' "
        "(did you mean 'per_side'?)"),
    "a near-miss key": (
        {"plant.asymmetry.drive_gains": 1.0},
        "plant.asymmetry.drive_gains: unknown key (did you mean 'drive_gain'?)"),
}


@pytest.mark.parametrize("case", CASES, ids=str)
def test_each_asymmetry_rule_gives_exactly_its_line(tmp_path, case):
    edits, expected = CASES[case]
    data = emulator_data()
    for dotted, value in edits.items():
        edit(data, dotted, value)
    path = write(tmp_path, data)
    assert problems_of(path) == [f"{path}: {expected}"]


def test_check_config_reports_an_asymmetry_problem_in_one_line_exit_2(tmp_path):
    data = emulator_data()
    edit(data, "plant.asymmetry.friction_scale", [0.0, 1.0])
    path = write(tmp_path, data)
    result = subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "check-config", str(path)],
                            capture_output=True, text=True, timeout=60)
    assert result.returncode == 2 and result.stdout == "" and "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [
        f"{path}: plant.asymmetry.friction_scale[0]: expected a positive number, got 0.0"]
    ok = subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "check-config", str(ASYMMETRIC)],
                        capture_output=True, text=True, timeout=60)
    assert ok.returncode == 0 and ok.stdout.splitlines()[0] == f"ok: {ASYMMETRIC}"
