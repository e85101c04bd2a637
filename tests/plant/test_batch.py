"""The batched plant runs the single-run equations on arrays of runs."""

import dataclasses
import math

import numpy as np
import pytest

from hil_sim.batch import BatchPlant
from hil_sim.plant import Plant
from hil_sim.plant_sim import PlantSim
from umac_ctrl.mechanism import inverse_kinematics


def top(cfg):
    return list(inverse_kinematics(0.0725, -0.70, 0.0, cfg.machine.geometry)) * 2


@pytest.mark.parametrize("config", ["cfg", "asym_cfg"])
def test_batch_equals_single_runs_with_the_same_coefficients(request, config):
    cfg = request.getfixturevalue(config)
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


def run_of(c, i):
    """Run i of coefficients whose fields are floats or arrays of runs, as floats."""
    def pick(obj):
        values = {f.name: getattr(obj, f.name) for f in dataclasses.fields(obj) if f.init}
        return type(obj)(**{k: float(v[i]) if isinstance(v, np.ndarray) else v
                            for k, v in values.items()})
    sides = {k: pick(getattr(c, k)) for k in ("left", "right", "left_drive", "right_drive")}
    return dataclasses.replace(pick(dataclasses.replace(c, **sides)), **sides)


class RunDisturbance:
    """Run i of a batch's disturbance, as floats (the single plant's interface)."""

    def __init__(self, batch, i):
        self.batch, self.i = batch, i

    def values(self, t):
        return [float(np.broadcast_to(v, (self.batch.runs,))[self.i])
                for v in self.batch.disturbance.values(t)]


def test_a_run_with_drawn_sides_is_the_single_plant_with_those_sides(asym_cfg):
    cfg = asym_cfg
    batch = BatchPlant(cfg.machine, cfg.plant, runs=5, seed=4, asymmetry_spread=0.2)
    q0 = np.array(top(cfg))
    dq0 = np.array([0.01, -0.02, 0.3, 0.0, 0.02, -0.1])
    tau = np.array([-380.0, -90.0, 0.5, -350.0, -110.0, -0.5])
    b = PlantSim(batch, q0, dq0)
    singles = []
    for i in (0, 3):
        single = Plant(cfg.machine, cfg.plant)
        single.coeffs, single.disturbance = run_of(batch.coeffs, i), RunDisturbance(batch, i)
        singles.append((i, PlantSim(single, q0, dq0)))
    for _ in range(100):
        b.step(1e-3, np.tile(tau, (5, 1)))
        for _, s in singles:
            s.step(1e-3, tau)
    for i, s in singles:
        np.testing.assert_allclose(b.q[i], s.q, rtol=0, atol=1e-13)
        np.testing.assert_allclose(b.dq[i], s.dq, rtol=0, atol=1e-11)
    assert not np.allclose(b.q[0], b.q[3], rtol=0, atol=1e-9)  # the runs' sides differ


def test_asymmetry_spread_draws_sides_per_run_and_leaves_the_other_draws(asym_cfg):
    cfg, runs = asym_cfg, 400
    plain = BatchPlant(cfg.machine, cfg.plant, runs=runs, seed=3)
    drawn = BatchPlant(cfg.machine, cfg.plant, runs=runs, seed=3, asymmetry_spread=0.1)
    again = BatchPlant(cfg.machine, cfg.plant, runs=runs, seed=3, asymmetry_spread=0.1)
    np.testing.assert_array_equal(plain.load_factor, drawn.load_factor)
    np.testing.assert_array_equal(plain.friction_factor, drawn.friction_factor)
    for got, want in zip(drawn.sides.friction + drawn.sides.gain,
                         again.sides.friction + again.sides.gain, strict=True):
        np.testing.assert_array_equal(got, want)
    asym = cfg.plant.asymmetry
    share, other = drawn.sides.load_share
    (fl, fr), (gl, gr) = drawn.sides.friction, drawn.sides.gain
    np.testing.assert_allclose(share + other, 2.0, rtol=0, atol=1e-15)
    base = 1.0 + 2.0 * asym.com_offset / asym.rod_length
    assert base - 0.1 <= share.min() < base - 0.09 and base + 0.09 < share.max() <= base + 0.1
    for got, centre in ((fl, asym.friction_scale[0]), (fr, asym.friction_scale[1]),
                        (gl, asym.drive_gain[0]), (gr, asym.drive_gain[1])):
        assert 0.9 * centre <= got.min() < 0.91 * centre
        assert 1.09 * centre < got.max() <= 1.1 * centre
    assert len({float(v) for v in fl}) == runs  # drawn per run and side
    assert not np.array_equal(fl / asym.friction_scale[0], fr / asym.friction_scale[1])
    left, right = (np.array(v) for v in (drawn.disturbance.values(1.0)[0],
                                          drawn.disturbance.values(1.0)[3]))
    assert not np.allclose(left, right)
    part = BatchPlant(cfg.machine, cfg.plant, runs=runs, seed=3, asymmetry_spread=0.1,
                      rows=slice(10, 20))
    np.testing.assert_array_equal(part.sides.gain[1], drawn.sides.gain[1][10:20])
    np.testing.assert_array_equal(np.array(part.disturbance.values(0.7)[3]),
                                  np.array(drawn.disturbance.values(0.7)[3])[10:20])


@pytest.mark.parametrize("spread", [-0.1, 1.0, math.nan])
def test_asymmetry_spread_is_checked(cfg, spread):
    with pytest.raises(ValueError, match="asymmetry_spread"):
        BatchPlant(cfg.machine, cfg.plant, runs=2, asymmetry_spread=spread)


def test_a_spread_that_moves_the_car_body_onto_one_side_is_refused(asym_cfg):
    heavy = dataclasses.replace(asym_cfg.plant, asymmetry=dataclasses.replace(
        asym_cfg.plant.asymmetry, com_offset=0.95))
    with pytest.raises(ValueError, match="one side"):
        BatchPlant(asym_cfg.machine, heavy, runs=64, asymmetry_spread=0.1)
