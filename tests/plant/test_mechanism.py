"""Kinematics and the rigid-body model against docs/PLANT.md's checks and their own derivatives."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.mechanism import (
    KinematicsError,
    NominalModel,
    forward_kinematics,
    inverse_kinematics,
    side_terms,
)

TOP = (0.0725, -0.70, 0.0)


@pytest.fixture(scope="module")
def model(cfg):
    return NominalModel(cfg.machine.geometry, cfg.machine.masses)


def both_sides(q3):
    return np.array([*q3, *q3])


def test_top_pose_matches_plant_md(cfg, model):
    q = inverse_kinematics(*TOP, cfg.machine.geometry)
    assert q == pytest.approx((0.2103, 0.2100, 0.0), abs=1e-4)
    m = model.mass(both_sides(q))
    expected = [[85.96, -19.06, 0.681], [-19.06, 59.16, -0.681], [0.681, -0.681, 0.621]]
    np.testing.assert_allclose(m[:3, :3], expected, atol=6e-3)
    np.testing.assert_allclose(m[3:, 3:], expected, atol=6e-3)
    assert not m[:3, 3:].any() and not m[3:, :3].any()  # the nominal sides are uncoupled
    g = model.bias(both_sides(q), np.zeros(6))
    np.testing.assert_allclose(g, [-361.96, -99.11, 0.0] * 2, atol=6e-3)


def test_turned_body_gravity_torque(cfg, model):
    q = inverse_kinematics(0.0725, -0.85, math.pi / 2, cfg.machine.geometry)
    assert model.bias(both_sides(q), np.zeros(6))[2] == pytest.approx(8.175, abs=1e-3)


reachable = st.tuples(st.floats(-0.1, 0.2), st.floats(-1.05, -0.65), st.floats(-7.0, 7.0))


@settings(max_examples=60, deadline=None)
@given(reachable)
def test_inverse_then_forward_round_trip(cfg, pose):
    q = inverse_kinematics(*pose, cfg.machine.geometry)
    np.testing.assert_allclose(forward_kinematics(*q, cfg.machine.geometry), pose, atol=1e-12)


def test_unreachable_poses_raise(cfg):
    geo = cfg.machine.geometry
    with pytest.raises(KinematicsError):
        inverse_kinematics(0.6, -0.7, 0.0, geo)
    with pytest.raises(KinematicsError):
        forward_kinematics(0.0, 2.0, 0.0, geo)  # sliders 2 m apart vertically


def random_states(cfg, n, seed=1):
    rng = np.random.default_rng(seed)
    geo = cfg.machine.geometry
    for _ in range(n):
        pose = (rng.uniform(-0.05, 0.15), rng.uniform(-1.0, -0.7), rng.uniform(-4, 4))
        yield np.array(inverse_kinematics(*pose, geo)), rng.normal(0, [0.1, 0.1, 2.0])


def test_mass_is_symmetric_positive_definite(cfg, model):
    for q, _ in random_states(cfg, 50):
        m = model.mass(both_sides(q))
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0.4


def test_point_velocity_is_exact(cfg, model):
    """Ṗ = J_P q̇ against central differences of the forward kinematics along q̇.

    (J̇_P q̇ is covered by the Ṁ − 2C check and by energy conservation in test_plant.)
    """
    geo, p, h = cfg.machine.geometry, model.params, 1e-6
    for q, dq in random_states(cfg, 20):
        t = side_terms(p, *q, *dq)
        ahead, back, here = (
            np.array(forward_kinematics(*(q + s * dq), geo)[:2]) for s in (h, -h, 0.0)
        )
        np.testing.assert_allclose(t[11:13], (ahead - back) / (2 * h), rtol=1e-6, atol=1e-9)
        np.testing.assert_allclose(t[9:11], here, atol=1e-15)


def test_coriolis_is_consistent_with_mass_derivative(cfg, model):
    """q̇ᵀ(Ṁ − 2C)q̇ = 0, with Ṁ from differences of M along q̇ and Cq̇ = bias(q, q̇) − bias(q, 0)."""
    h, power = 1e-6, []
    for q, dq in random_states(cfg, 30):
        qq, vv = both_sides(q), both_sides(dq)
        mdot = (model.mass(qq + h * vv) - model.mass(qq - h * vv)) / (2 * h)
        cq = model.bias(qq, vv) - model.bias(qq, np.zeros(6))
        lhs = vv @ mdot @ vv
        assert lhs == pytest.approx(2 * vv @ cq, rel=1e-6, abs=1e-8)
        power.append(abs(vv @ cq))
    assert max(power) > 0.1  # the check is not vacuous


def test_bias_is_gravity_at_rest_and_quadratic_in_velocity(cfg, model):
    q, dq = next(random_states(cfg, 1))
    qq, vv = both_sides(q), both_sides(dq)
    g = model.bias(qq, np.zeros(6))
    c1 = model.bias(qq, vv) - g
    c2 = model.bias(qq, 2 * vv) - g
    np.testing.assert_allclose(c2, 4 * c1, rtol=1e-10, atol=1e-12)
