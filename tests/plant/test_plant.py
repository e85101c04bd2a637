"""The true plant: conservation, the uncertainty terms, seeding and stiff stepping."""

import dataclasses
import math

import numpy as np
import pytest

from hil_sim.plant import Plant, point_z
from hil_sim.plant_sim import PlantSim
from umac_ctrl.mechanism import inverse_kinematics, lower_intersection, side_terms

TOP = (0.0725, -0.70, 0.0)


def plant_cfg(cfg, **changes):
    return dataclasses.replace(cfg.plant, **changes)


def pose(cfg, x=0.0725, z=-0.70, theta=0.0):
    return list(inverse_kinematics(x, z, theta, cfg.machine.geometry))


def energy(plant, x):
    """Kinetic + gravity + coupling-spring energy of the true plant in state x."""
    c, total = plant.coeffs, 0.0
    points = []
    for k, p in ((0, c.left), (3, c.right)):
        q, dq = np.array(x[k : k + 3]), np.array(x[6 + k : 9 + k])
        t = side_terms(p, *q, 0.0, 0.0, 0.0)
        m = np.array([[t[0], t[1], t[2]], [t[1], t[3], t[4]], [t[2], t[4], t[5]]])
        px, pz = lower_intersection(q[0], q[1], p.link1, p.link2, p.spacing, math.sqrt)
        th = q[2] / p.ratio
        height = (
            p.m_point * pz
            - p.m_load * p.load_com * math.cos(th)
            + 0.5 * p.m_link1 * (pz - q[0])
            + 0.5 * p.m_link2 * (pz - q[1])
            - p.m_slider * (q[0] + q[1])
        )
        total += 0.5 * dq @ m @ dq + p.gravity * height
        points.append((px, pz, th))
    (xl, zl, tl), (xr, zr, tr) = points
    return (
        total + 0.5 * c.k_lin * ((xl - xr) ** 2 + (zl - zr) ** 2) + 0.5 * c.k_rot * (tl - tr) ** 2
    )


def test_energy_is_conserved_without_dissipation(cfg):
    conservative = plant_cfg(
        cfg,
        uncertainty_scale=0.0,  # no friction, disturbance or bath
        coupling=dataclasses.replace(cfg.plant.coupling, c_lin=0.0, c_rot=0.0),
    )
    plant = Plant(cfg.machine, conservative)
    q0 = pose(cfg) + pose(cfg, x=0.08, z=-0.71, theta=0.05)  # the spring is loaded
    sim = PlantSim(plant, q0, [-0.3, -0.25, 2.0, -0.28, -0.3, 1.5])
    e0 = energy(plant, sim.x)
    swing = 0.0
    for _ in range(200):
        sim.step(1e-3, [0.0] * 6)
        swing = max(swing, abs(sim.x[6] + 0.3))
    assert swing > 0.1  # it really moved (gravity, spring)
    assert energy(plant, sim.x) == pytest.approx(e0, abs=1e-5)  # of ~600 J


def test_derivative_shape_and_velocity_rows(cfg):
    plant = Plant(cfg.machine, cfg.plant)
    x = pose(cfg) * 2 + [0.01, 0.02, 0.3, 0.01, 0.02, 0.3]
    dx = plant.derivative(0.0, np.array(x), np.zeros(6))
    assert dx.shape == (12,)
    np.testing.assert_array_equal(dx[:6], x[6:])


def test_kappa_scales_friction_and_disturbance(cfg):
    """At rest above the bath, κ changes only d(t); in motion friction scales with κ too."""
    x_rest = pose(cfg) * 2 + [0.0] * 6
    x_move = pose(cfg) * 2 + [0.05, 0.05, 1.0] * 2
    base = Plant(cfg.machine, plant_cfg(cfg, uncertainty_scale=0.0))
    for kappa in (1.0, 10.0):
        plant = Plant(cfg.machine, plant_cfg(cfg, uncertainty_scale=kappa))
        for x in (x_rest, x_move):
            t = 0.7
            acc = plant.derivative(t, x, np.zeros(6))[6:] - base.derivative(t, x, np.zeros(6))[6:]
            one = Plant(cfg.machine, plant_cfg(cfg, uncertainty_scale=1.0))
            ref = one.derivative(t, x, np.zeros(6))[6:] - base.derivative(t, x, np.zeros(6))[6:]
            np.testing.assert_allclose(acc, kappa * ref, rtol=1e-9, atol=1e-12)
    d = Plant(cfg.machine, cfg.plant).disturbance.values(0.4)
    dc = cfg.plant.disturbance
    s1 = sum(a * math.sin(w * 0.4) for a, w in zip(dc.slider_amp, dc.slider_freq, strict=True))
    assert d[0] == pytest.approx(s1) and d[3] == pytest.approx(s1)
    assert d[2] == pytest.approx(dc.wheel_amp * math.sin(dc.wheel_freq * 0.4))


def test_buoyancy_acts_below_the_surface_only(cfg):
    plant = Plant(cfg.machine, cfg.plant)
    dry = dataclasses.replace(plant.coeffs, buoyancy=0.0)
    lift = {}
    for z in (-0.70, -1.0):
        x = pose(cfg, z=z) * 2 + [0.0] * 6
        a = plant.derivative(0.0, x, np.zeros(6))
        plant.coeffs, wet = dry, plant.coeffs
        b = plant.derivative(0.0, x, np.zeros(6))
        plant.coeffs = wet
        lift[z] = a[6] - b[6]
    # Upward force on P lifts the sliders: q (down) accelerates negatively.
    assert lift[-1.0] < -0.1
    assert abs(lift[-0.70]) < 1e-3 * abs(lift[-1.0])  # only the logistic tail above the bath


def test_entry_time_is_interpolated_at_the_surface(cfg):
    plant = Plant(cfg.machine, cfg.plant)
    p = plant.coeffs.left
    above, below = pose(cfg, z=-0.87) * 2 + [0.0] * 6, pose(cfg, z=-0.89) * 2 + [0.0] * 6
    plant.observe(4.0, above, 4.01, above)
    assert plant.t_in == [math.inf, math.inf]
    plant.observe(4.0, above, 4.01, below)
    assert point_z(p, *below[:2]) < -0.88 < point_z(p, *above[:2])
    assert plant.t_in[0] == pytest.approx(4.005, abs=1e-4) and plant.t_in[1] == plant.t_in[0]
    plant.observe(5.0, below, 5.01, above)  # the first entry counts
    assert plant.t_in[0] == pytest.approx(4.005, abs=1e-4)
    slam_on = plant.derivative(4.02, below, np.zeros(6))
    plant.reset()
    assert plant.t_in == [math.inf, math.inf]
    assert slam_on[6] < plant.derivative(4.02, below, np.zeros(6))[6] - 0.5  # slam lifts


def noisy(cfg, seed):
    dist = dataclasses.replace(cfg.plant.disturbance, noise_std=5.0)
    return Plant(cfg.machine, plant_cfg(cfg, disturbance=dist), seed=seed)


def run(plant, cfg, steps=300):
    sim = PlantSim(plant, pose(cfg) * 2, [0.0] * 6)
    tau = [-380.0, -100.0, 0.1] * 2
    for _ in range(steps):
        sim.step(1e-3, tau)
    return sim.q, sim.dq


def test_same_seed_is_bit_identical_and_seeds_differ(cfg):
    a, b, c = run(noisy(cfg, 7), cfg), run(noisy(cfg, 7), cfg), run(noisy(cfg, 8), cfg)
    assert all(np.array_equal(x, y) for x, y in zip(a, b, strict=True))
    assert not np.array_equal(a[1], c[1])
    n7 = [noisy(cfg, 7).disturbance.values(t)[0] for t in np.linspace(0, 5, 200)]
    assert np.std(
        np.array(n7)
        - [Plant(cfg.machine, cfg.plant).disturbance.values(t)[0] for t in np.linspace(0, 5, 200)]
    ) == pytest.approx(5.0, rel=0.5)


def test_stiff_friction_is_substepped_at_large_kappa(cfg):
    """κ = 100 makes the Coulomb slope stiff; PlantSim splits the step and stays bounded."""
    plant = Plant(cfg.machine, plant_cfg(cfg, uncertainty_scale=100.0))
    sim = PlantSim(plant, pose(cfg) * 2, [0.01, 0.0, 0.0, 0.0, 0.01, 0.0])
    assert sim.max_step < 1e-3 / 5
    for _ in range(300):
        sim.step(1e-3, [-380.0, -100.0, 0.0] * 2)
    assert np.all(np.isfinite(sim.x)) and np.abs(sim.dq).max() < 0.1


def test_nominal_model_ignores_the_model_error(cfg):
    plant = Plant(cfg.machine, cfg.plant)
    q = np.array(pose(cfg) * 2)
    nominal = plant.nominal_model().bias(q, np.zeros(6))
    assert nominal[0] == pytest.approx(-361.96, abs=0.01)
    assert plant.coeffs.left.m_load == pytest.approx(25.0 * 1.05)
