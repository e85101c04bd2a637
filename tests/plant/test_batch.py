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


def _moving_batch(cfg, runs=4):
    batch = BatchPlant(cfg.machine, cfg.plant, runs=runs, seed=1)
    rng = np.random.default_rng(2)
    q0 = np.array(top(cfg)) + rng.normal(0.0, 2e-3, (runs, 6))
    return batch, PlantSim(batch, q0, rng.normal(0.0, 0.05, (runs, 6)), method="midpoint")


def test_model_terms_are_the_models_kernel_at_the_state(cfg):
    from umac_ctrl.mechanism import by_side, side_terms_array

    batch, sim = _moving_batch(cfg)
    model = batch.nominal_model()
    got = batch.model_terms(sim.x, model.params)
    want = side_terms_array(model.params, *by_side(sim.q), *by_side(sim.dq))
    assert len(got) == len(want) == 17
    for g, w in zip(got, want, strict=True):  # M33 is one float for the model: broadcast it
        np.testing.assert_array_equal(g, np.broadcast_to(w, np.shape(g)))


def test_the_shared_kernel_leaves_the_plant_unchanged(cfg):
    """Stepping with model_terms before each step gives the very trajectory as without."""
    _, sim_a = _moving_batch(cfg)
    b, sim_b = _moving_batch(cfg)
    params = b.nominal_model().params
    tau = np.tile([-380.0, -90.0, 0.5, -350.0, -110.0, -0.5], (4, 1))
    for _ in range(50):
        b.model_terms(sim_b.x, params)
        sim_a.step(1e-3, tau)
        sim_b.step(1e-3, tau)
    np.testing.assert_array_equal(sim_b.q, sim_a.q)
    np.testing.assert_array_equal(sim_b.dq, sim_a.dq)


def test_terms_for_one_state_are_not_used_for_another(cfg):
    batch, sim = _moving_batch(cfg)
    tau = batch.inputs(np.zeros((4, 6)))
    moved = [v + 1e-3 for v in sim.x]
    fresh = batch.derivative_list(0.0, moved, tau)
    batch.model_terms(sim.x, batch.nominal_model().params)
    for got, want in zip(batch.derivative_list(0.0, moved, tau), fresh, strict=True):
        np.testing.assert_array_equal(got, want)


def test_new_coefficients_void_the_shared_kernel(cfg):
    batch, sim = _moving_batch(cfg)
    tau = batch.inputs(np.zeros((4, 6)))
    params = batch.nominal_model().params
    batch.model_terms(sim.x, params)
    batch.coeffs = Plant(cfg.machine, cfg.plant).coeffs  # no variation any more
    fresh = BatchPlant(cfg.machine, cfg.plant, runs=4, seed=1)
    fresh.coeffs = batch.coeffs
    want = fresh.derivative_list(0.0, sim.x, tau)
    for got, w in zip(batch.derivative_list(0.0, sim.x, tau), want, strict=True):
        np.testing.assert_array_equal(got, w)  # not the terms kept from the old coefficients
    batch.model_terms(sim.x, params)  # restacked with the new ones, same params object
    for got, w in zip(batch.derivative_list(0.0, sim.x, tau), want, strict=True):
        np.testing.assert_array_equal(got, w)
