"""The batched plant runs the single-run equations on arrays of runs."""

import numpy as np
import pytest

from hil_sim.batch import BatchPlant
from hil_sim.plant import Plant
from hil_sim.simulation import PlantSim
from umac_ctrl.mechanism import inverse_kinematics


def top(cfg):
    return list(inverse_kinematics(0.0725, -0.70, 0.0, cfg.machine.geometry)) * 2


def test_batch_equals_single_runs_with_the_same_coefficients(cfg):
    single = Plant(cfg.machine, cfg.plant)
    batch = BatchPlant(cfg.machine, cfg.plant, runs=3)
    batch.coeffs, batch.disturbance = single.coeffs, single.disturbance  # no variation
    q0 = np.array(top(cfg))
    dq0 = np.array([0.01, -0.02, 0.3, 0.0, 0.02, -0.1])
    tau = np.array([-380.0, -90.0, 0.5, -350.0, -110.0, -0.5])
    a, b = PlantSim(single, q0, dq0), PlantSim(batch, q0, dq0)
    for _ in range(100):
        a.step(1e-3, tau)
        b.step(1e-3, np.tile(tau, (3, 1)))
    assert b.q.shape == (3, 6)
    for row in b.q:
        np.testing.assert_allclose(row, a.q, rtol=0, atol=1e-13)
    np.testing.assert_allclose(b.dq[1], a.dq, rtol=0, atol=1e-11)


def test_runs_vary_and_repeat_with_the_seed(cfg):
    a = BatchPlant(cfg.machine, cfg.plant, runs=200, seed=3)
    b = BatchPlant(cfg.machine, cfg.plant, runs=200, seed=3)
    c = BatchPlant(cfg.machine, cfg.plant, runs=200, seed=4)
    np.testing.assert_array_equal(a.load_factor, b.load_factor)
    assert not np.array_equal(a.load_factor, c.load_factor)
    assert 0.6 <= a.load_factor.min() < 0.7 and 1.3 < a.load_factor.max() <= 1.4
    assert 0.5 <= a.friction_factor.min() < 0.6 and 1.8 < a.friction_factor.max() <= 2.0
    d = np.array(a.disturbance.values(1.0)[0])
    assert d.shape == (200,) and d.std() > 1.0  # random phases


def test_a_diverged_run_does_not_spoil_the_others(cfg):
    batch = BatchPlant(cfg.machine, cfg.plant, runs=2)
    q0 = np.array([top(cfg), top(cfg)])
    q0[1, 1] = 2.0  # the links cannot reach: no pose
    sim = PlantSim(batch, q0, np.zeros(6))
    sim.step(1e-3, np.tile([-370.0, -100.0, 0.0] * 2, (2, 1)))
    assert np.isnan(sim.q[1]).any() and np.isfinite(sim.q[0]).all()


def test_run_count_is_checked(cfg):
    with pytest.raises(ValueError):
        BatchPlant(cfg.machine, cfg.plant, runs=0)


def test_rows_must_select_some_runs(cfg):
    with pytest.raises(ValueError, match="select none"):
        BatchPlant(cfg.machine, cfg.plant, runs=4, rows=slice(4, 8))
