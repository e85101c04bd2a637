"""The electro-coating cycle: docs/PLANT.md's figures, continuity, exact derivatives."""

import math

import numpy as np
import pytest

from umac_ctrl.mechanism import forward_kinematics
from umac_ctrl.trajectory import electrocoating_cycle, smoothstep, trajectory_from_config

# docs/PLANT.md's in-tank term c(t) = ½(1 − cos(2π·0.25·(t − 7))) starts and ends with c̈ ≠ 0, so
# q̈_d steps there (by 0.0247 m/s² on the sliders, 0.185 rad/s² on the wheel); it is continuous
# everywhere else.
ACCEL_STEPS = (7.0, 19.0)


@pytest.fixture(scope="module")
def cycle(cfg):
    return electrocoating_cycle(cfg.machine.geometry)


@pytest.fixture(scope="module")
def samples(cycle):
    t = np.arange(-0.5, 26.5, 1e-3)
    q, dq, ddq = (np.array(a) for a in zip(*(cycle.sample(x) for x in t), strict=True))
    return t, q, dq, ddq


def test_shape_and_span(cycle, samples):
    t, q, dq, _ = samples
    assert cycle.duration == 26.0 and cycle.n_joints == 6 and q.shape == (len(t), 6)
    np.testing.assert_array_equal(q[:, :3], q[:, 3:])  # both sides follow the same path
    assert q[:, 0].min() == pytest.approx(0.2103, abs=1e-4)
    assert q[:, 0].max() == pytest.approx(0.5103, abs=1e-4)
    assert np.abs(dq[:, :2]).max() == pytest.approx(0.12, abs=0.005)
    assert q[:, 2].max() == pytest.approx(6 * math.pi)
    assert np.abs(dq[:, 2]).max() == pytest.approx(2.9, abs=0.05)


def test_top_pose_and_tank_pose(cfg, cycle):
    geo = cfg.machine.geometry
    for t, pose in (
        (0.0, (0.0725, -0.70, 0.0)),
        (7.0, (0.0725, -1.0, math.pi)),
        (26.0, (0.0725, -0.70, 2 * math.pi)),
    ):
        q, dq, _ = cycle.sample(t)
        np.testing.assert_allclose(forward_kinematics(*q[:3], geo), pose, atol=1e-12)
        assert not dq.any() or t == 7.0


def test_velocity_and_acceleration_match_differences(samples):
    """Derivatives are exact: central differences of the samples agree everywhere."""
    t, q, dq, ddq = samples
    h = t[1] - t[0]
    fd_v = (q[2:] - q[:-2]) / (2 * h)
    fd_a = (dq[2:] - dq[:-2]) / (2 * h)
    near_step = np.zeros(len(t) - 2, bool)
    for ts in ACCEL_STEPS:
        near_step |= np.abs(t[1:-1] - ts) < 1.5 * h
    scale = np.array([0.12, 0.12, 2.9] * 2)
    assert (np.abs(fd_v - dq[1:-1])[~near_step] / scale).max() < 1e-5
    # Central differences straddling a segment boundary see the jerk's kink (S‴(0) ≠ 0).
    kink = near_step | np.any([np.abs(t[1:-1] - b) < 1.5 * h for b in (1.0, 25.0)], axis=0)
    err = np.abs(fd_a - ddq[1:-1])[~kink] / np.array([0.08, 0.08, 1.5] * 2)
    assert err.max() < 1e-5


def test_continuity_and_the_documented_acceleration_steps(samples):
    t, q, dq, ddq = samples
    assert np.abs(np.diff(q, axis=0)).max() < 3.0e-3  # ≤ 2.9 rad/s · 1 ms
    assert np.abs(np.diff(dq, axis=0)).max() < 2.0e-3  # ≤ 1.5 rad/s² · 1 ms
    jumps = np.abs(np.diff(ddq[:, 0]))
    big = t[1:][jumps > 1e-2]
    assert len(big) == 2 and np.allclose(big, ACCEL_STEPS, atol=2e-3)
    assert jumps.max() == pytest.approx(0.02467, abs=1e-4)


def test_sample_into_fills_the_callers_arrays(cycle):
    q, dq, ddq = np.full(6, np.nan), np.full(6, np.nan), np.full(6, np.nan)
    ids = (id(q), id(dq), id(ddq))
    assert cycle.sample_into(3.3, q, dq, ddq) is None
    assert (id(q), id(dq), id(ddq)) == ids
    ref = cycle.sample(3.3)
    for a, b in zip((q, dq, ddq), ref, strict=True):
        np.testing.assert_array_equal(a, b)


def test_smoothstep_ends():
    assert smoothstep(0.0) == (0.0, 0.0, 0.0)
    assert smoothstep(1.0) == (1.0, 0.0, 0.0)
    assert smoothstep(0.5)[0] == pytest.approx(0.5)


def test_from_config(cfg):
    assert trajectory_from_config(cfg).duration == 26.0
