"""The compiled mechanism kernels (src/umac_ctrl/_dynamics.c) give the Python kernels' results
bit for bit, and leave every failure to the Python code, which raises as it always did."""

from __future__ import annotations

import dataclasses
import math
import struct
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_sim.plant import Plant, _rhs, kernel_params
from umac_ctrl.compiled import kernels
from umac_ctrl.config import load_config
from umac_ctrl.mechanism import (
    KinematicsError,
    NominalModel,
    compiled_side_terms,
    inverse_kinematics,
    side_terms,
)

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"

speed = st.floats(-3.0, 3.0, allow_nan=False)
force = st.floats(-5e3, 5e3, allow_nan=False)
# P within the links' reach around the working area, any body angle.
point = st.tuples(st.floats(0.02, 0.12), st.floats(-0.85, -0.55), st.floats(-1.0, 1.0))


def bits(values) -> list[str]:
    return [float(v).hex() for v in values]


def test_the_kernels_are_built():
    # setup.py builds them wherever a C compiler is (every machine this project installs on);
    # without one the install succeeds and runs the Python kernels, and this test says so.
    assert kernels is not None, "umac_ctrl._dynamics was not built: is there a C compiler?"


@pytest.fixture(scope="module", params=["emulator.yaml", "asymmetric.yaml"])
def plant(request):
    # The asymmetric plant's sides differ in every coefficient the kernel takes per side.
    cfg = load_config(CONFIG_DIR / request.param)
    return Plant(cfg.machine, cfg.plant)


def state(plant, left, right, dq) -> list[float]:
    geometry = plant.machine.geometry
    return [*inverse_kinematics(*left, geometry), *inverse_kinematics(*right, geometry), *dq]


@settings(max_examples=300, deadline=None)
@given(left=point, right=point, dq=st.lists(speed, min_size=6, max_size=6),
       tau=st.lists(force, min_size=6, max_size=6), dist=st.lists(force, min_size=6, max_size=6),
       t=st.floats(0.0, 30.0), entered=st.lists(st.floats(0.0, 30.0) | st.just(math.inf),
                                                 min_size=2, max_size=2))
def test_plant_rhs_is_the_python_one_bit_for_bit(plant, left, right, dq, tau, dist, t, entered):
    x = state(plant, left, right, dq)
    want = _rhs(plant.coeffs, t, x, tau, entered, dist)
    got = kernels.rhs(kernel_params(plant.coeffs), t, x, tau, entered, dist)
    assert bits(got) == bits(want)


@settings(max_examples=300, deadline=None)
@given(p=point, dq=st.lists(speed, min_size=3, max_size=3))
def test_side_terms_are_the_python_ones_bit_for_bit(plant, p, dq):
    q = inverse_kinematics(*p, plant.machine.geometry)
    for params in (plant.coeffs.left, plant.coeffs.right):
        assert bits(compiled_side_terms(params)(*q, *dq)) == bits(side_terms(params, *q, *dq))


def test_without_the_kernels_the_python_ones_serve(cfg, monkeypatch):
    import umac_ctrl.mechanism as mechanism

    monkeypatch.setattr(mechanism, "kernels", None)
    p = Plant(cfg.machine, cfg.plant).coeffs.left
    q = inverse_kinematics(0.07, -0.7, 0.1, cfg.machine.geometry)
    assert compiled_side_terms(p)(*q, 0.1, 0.2, 0.3) == side_terms(p, *q, 0.1, 0.2, 0.3)


def test_the_nominal_model_steps_on_the_same_bits(cfg):
    model = NominalModel(cfg.machine.geometry, cfg.machine.masses)
    q = [*inverse_kinematics(0.07, -0.7, 0.1, cfg.machine.geometry),
         *inverse_kinematics(0.08, -0.65, -0.2, cfg.machine.geometry)]
    dq, v = [0.1, -0.2, 0.5, 0.3, 0.0, -1.0], [1.0, 2.0, -3.0, 0.5, -0.5, 4.0]
    python = NominalModel(cfg.machine.geometry, cfg.machine.masses)
    python._side = lambda *s: side_terms(python.params, *s)
    got, want = model.mass_times(q, dq, v), python.mass_times(q, dq, v)
    assert [bits(part) for part in got] == [bits(part) for part in want]


def test_a_pose_out_of_reach_is_reported_by_the_python_kernel(plant):
    x = [0.0, 3.0, 0.0, 0.0, 3.0, 0.0] + [0.0] * 6  # sliders 3 m apart in height: no pose
    assert kernels.rhs(plant._params, 0.0, x, [0.0] * 6, plant.t_in, [0.0] * 6) is None
    with pytest.raises(KinematicsError, match="admit no pose"):
        plant.derivative_list(0.0, x, [0.0] * 6)
    with pytest.raises(KinematicsError, match="admit no pose"):
        compiled_side_terms(plant.coeffs.left)(0.0, 3.0, 0.0, 0.0, 0.0, 0.0)


def test_a_division_by_zero_is_reported_by_the_python_kernel(plant):
    flat = dataclasses.replace(plant.coeffs, width=0.0)  # a bath surface of no width
    x = state(plant, (0.07, -0.7, 0.0), (0.07, -0.7, 0.0), [0.0] * 6)
    assert kernels.rhs(kernel_params(flat), 0.0, x, [0.0] * 6, [math.inf] * 2, [0.0] * 6) is None
    with pytest.raises(ZeroDivisionError):
        _rhs(flat, 0.0, x, [0.0] * 6, [math.inf] * 2, [0.0] * 6)


def test_wrong_arguments_raise_instead_of_reading_garbage(plant):
    x = state(plant, (0.07, -0.7, 0.0), (0.07, -0.7, 0.0), [0.0] * 6)
    with pytest.raises(TypeError, match="kernel_params"):
        kernels.rhs(plant._params[:-8], 0.0, x, [0.0] * 6, [math.inf] * 2, [0.0] * 6)
    with pytest.raises(ValueError, match="x: expected 12"):
        kernels.rhs(plant._params, 0.0, x[:11], [0.0] * 6, [math.inf] * 2, [0.0] * 6)
    with pytest.raises(TypeError):
        kernels.rhs(plant._params, 0.0, x, ["1"] * 6, [math.inf] * 2, [0.0] * 6)
    assert len(plant._params) == struct.calcsize("d") * kernels.N_PARAMS
    with pytest.raises(TypeError, match="side_kernel_values"):
        kernels.side(plant._params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)  # a whole plant's, not a side's
    with pytest.raises(TypeError):
        kernels.side(b"", 0.0, 0.0)
