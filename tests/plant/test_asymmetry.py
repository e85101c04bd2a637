"""Per-side plant parameters (plant.asymmetry): the symmetric plant unchanged, the model checks
with sides that differ, and a connecting rod that acts exactly when the sides differ."""

import dataclasses
import math

import numpy as np
import pytest

from hil_sim.plant import Plant
from hil_sim.plant_sim import PlantSim
from umac_ctrl.config import override
from umac_ctrl.mechanism import inverse_kinematics, side_terms


def with_asymmetry(cfg, **changes):
    return dataclasses.replace(
        cfg.plant, asymmetry=dataclasses.replace(cfg.plant.asymmetry, **changes))


def pose(cfg, x=0.0725, z=-0.70, theta=0.0):
    return list(inverse_kinematics(x, z, theta, cfg.machine.geometry))


# The state after 500 steps of 1 ms from a loaded spring (below), computed by the plant before
# plant.asymmetry existed (commit 453b0af). Plain floats and the C library's math functions
# only, so it is bit for bit the same wherever that library is; the defaults must keep it.
GOLDEN_HEX = [
    "0x1.bb4460bbf584cp-3", "0x1.b451f89e62940p-3", "0x1.1a047c0a35612p-3",
    "0x1.bb5df7ec63834p-3", "0x1.b46bd45f126adp-3", "0x1.19eefe2d2ea8ap-3",
    "0x1.2717a4939d654p-15", "0x1.b8fe038518ce6p-11", "-0x1.1bced4a2300c1p-8",
    "0x1.3ece811ad982ap-13", "0x1.145fc9e7ebc70p-10", "-0x1.3146eba3e3834p-8",
]


def test_the_reference_plant_is_bit_identical_to_the_plant_before_asymmetry(cfg):
    q0 = pose(cfg) + pose(cfg, x=0.08, z=-0.71, theta=0.05)
    sim = PlantSim(Plant(cfg.machine, cfg.plant), q0, [0.01, 0.02, 0.3, 0.0, -0.01, 0.2])
    for _ in range(500):
        sim.step(1e-3, [-380.0, -100.0, 0.1, -375.0, -98.0, 0.0])
    assert [v.hex() for v in sim.x] == GOLDEN_HEX


def test_defaults_are_the_symmetric_values_spelled_out(cfg):
    spelled = override(cfg, "plant.asymmetry", {
        "com_offset": 0.0, "rod_length": 3.0, "friction_scale": [1.0, 1.0],
        "drive_gain": [1.0, 1.0], "disturbance_phase": [0.0, 0.0], "noise_streams": "shared"})
    a, b = Plant(cfg.machine, cfg.plant), Plant(cfg.machine, spelled.plant)
    assert a.coeffs == b.coeffs and a.coeffs.left == a.coeffs.right
    assert a.coeffs.left_drive == a.coeffs.right_drive
    for t in (0.0, 0.37, 5.0):
        assert a.disturbance.values(t) == b.disturbance.values(t)


def test_a_scalar_applies_to_both_sides(cfg):
    both = with_asymmetry(cfg, friction_scale=(1.3, 1.3), drive_gain=(0.8, 0.8))
    c = Plant(cfg.machine, both).coeffs
    assert c.left_drive == c.right_drive and c.left_drive.gain == 0.8
    assert c.left_drive.fc_slider == pytest.approx(1.3 * cfg.plant.friction.slider_coulomb)


def test_the_centre_of_mass_offset_splits_the_car_body_by_the_lever_rule(cfg):
    c = Plant(cfg.machine, with_asymmetry(cfg, com_offset=0.05, rod_length=2.0)).coeffs
    ref = Plant(cfg.machine, cfg.plant).coeffs.left
    assert c.left.m_load == pytest.approx(1.05 * ref.m_load)
    assert c.right.m_load == pytest.approx(0.95 * ref.m_load)
    assert c.left.load_inertia + c.right.load_inertia == pytest.approx(2 * ref.load_inertia)
    assert c.left.m_slider == c.right.m_slider == ref.m_slider  # the drive trains are as they were


def side_blocks(c, q, dq):
    """M (6×6) and bias (6) of the true plant's two sides, each from its own parameters."""
    m, bias = np.zeros((6, 6)), np.zeros(6)
    for k, p in ((0, c.left), (3, c.right)):
        t = side_terms(p, *q[k : k + 3], *dq[k : k + 3])
        m[k : k + 3, k : k + 3] = [[t[0], t[1], t[2]], [t[1], t[3], t[4]], [t[2], t[4], t[5]]]
        bias[k : k + 3] = t[6:9]
    return m, bias


def asymmetric_states(cfg, n, seed=3):
    rng = np.random.default_rng(seed)
    for _ in range(n):
        q = [v for _ in range(2) for v in pose(
            cfg, rng.uniform(-0.05, 0.15), rng.uniform(-1.0, -0.7), rng.uniform(-4, 4))]
        yield np.array(q), rng.normal(0, [0.1, 0.1, 2.0] * 2)


def test_mass_is_spd_and_power_balanced_with_unequal_sides(asym_cfg):
    c = Plant(asym_cfg.machine, asym_cfg.plant).coeffs
    assert c.left.m_load != c.right.m_load
    h, power = 1e-6, []
    for q, dq in asymmetric_states(asym_cfg, 30):
        m, bias = side_blocks(c, q, dq)
        np.testing.assert_array_equal(m, m.T)
        assert np.linalg.eigvalsh(m).min() > 0.4
        mdot = (side_blocks(c, q + h * dq, dq)[0] - side_blocks(c, q - h * dq, dq)[0]) / (2 * h)
        cq = bias - side_blocks(c, q, np.zeros(6))[1]
        assert dq @ mdot @ dq == pytest.approx(2 * dq @ cq, rel=1e-6, abs=1e-8)
        power.append(abs(dq @ cq))
    assert max(power) > 0.1  # not vacuous


def rod_run(cfg, plant_cfg, steps=300):
    """An open-loop run from the same state on both sides; per step the rod load and states."""
    plant = Plant(cfg.machine, plant_cfg)
    sim = PlantSim(plant, pose(cfg) * 2, [0.02, 0.01, 0.5] * 2)
    loads = []
    for _ in range(steps):
        sim.step(1e-3, [-380.0, -100.0, 0.1] * 2)
        loads.append(plant.rod_load(sim.x))
    return np.array(loads), np.array(sim.x)


def test_identical_sides_leave_the_rod_exactly_unloaded(cfg):
    loads, x = rod_run(cfg, cfg.plant)
    assert not loads.any()  # exactly 0.0 N and 0.0 N·m at every step
    np.testing.assert_array_equal(x[0:3], x[3:6])
    np.testing.assert_array_equal(x[6:9], x[9:12])


@pytest.mark.parametrize("change", [
    {"com_offset": 0.05},
    {"friction_scale": (1.0, 1.1)},
    {"drive_gain": (1.0, 0.9)},
    {"disturbance_phase": (0.0, math.pi / 2)},
], ids=lambda c: next(iter(c)))
def test_each_difference_between_the_sides_loads_the_rod(cfg, change):
    loads, x = rod_run(cfg, with_asymmetry(cfg, **change))
    assert loads[-1, 0] > 1e-3 and loads[:, 0].max() > 1e-2  # N: it acts and keeps acting
    assert loads[:, 1].max() > 0.0
    assert all(x[k] != x[k + 3] for k in (0, 1, 2, 6, 7, 8))  # every joint pair differs


def test_the_drive_gain_scales_the_delivered_force_only(cfg):
    plant = Plant(cfg.machine, with_asymmetry(cfg, drive_gain=(1.0, 0.9)))
    ref = Plant(cfg.machine, cfg.plant)
    x = pose(cfg) * 2 + [0.0] * 6
    tau = [-380.0, -100.0, 0.1, -380.0, -100.0, 0.1]
    np.testing.assert_array_equal(plant.derivative(0.0, x, tau),
                                  ref.derivative(0.0, x, [*tau[:3], *(0.9 * v for v in tau[3:])]))


def noise_plant(cfg, streams, seed=7, **changes):
    dist = dataclasses.replace(cfg.plant.disturbance, noise_std=5.0)
    plant_cfg = dataclasses.replace(with_asymmetry(cfg, noise_streams=streams, **changes),
                                    disturbance=dist)
    return Plant(cfg.machine, plant_cfg, seed=seed)


def test_per_side_noise_streams_are_seeded_independent_and_new(cfg):
    times = np.linspace(0.0, 20.0, 400)

    def noise(plant):
        ref = Plant(cfg.machine, cfg.plant)
        return np.array([np.subtract(plant.disturbance.values(t), ref.disturbance.values(t))
                         for t in times])

    a, b = noise(noise_plant(cfg, "per_side")), noise(noise_plant(cfg, "per_side"))
    np.testing.assert_array_equal(a, b)
    assert not np.array_equal(a, noise(noise_plant(cfg, "per_side", seed=8)))
    assert not np.allclose(a, noise(noise_plant(cfg, "shared")))
    assert np.std(a, axis=0) == pytest.approx([5.0] * 6, rel=0.5)
    assert abs(np.corrcoef(a[:, 0], a[:, 3])[0, 1]) < 0.5  # left and right are not one signal


def test_energy_is_conserved_with_unequal_sides(cfg):
    from test_plant import energy

    conservative = dataclasses.replace(
        with_asymmetry(cfg, com_offset=0.1, friction_scale=(1.0, 2.0), drive_gain=(1.0, 0.5)),
        uncertainty_scale=0.0,  # no friction, disturbance or bath
        coupling=dataclasses.replace(cfg.plant.coupling, c_lin=0.0, c_rot=0.0),
    )
    plant = Plant(cfg.machine, conservative)
    assert plant.coeffs.left.m_load > plant.coeffs.right.m_load
    sim = PlantSim(plant, pose(cfg) * 2, [-0.3, -0.25, 2.0] * 2)  # identical start
    e0 = energy(plant, sim.x)
    for _ in range(200):
        sim.step(1e-3, [0.0] * 6)
    assert abs(sim.x[6] - sim.x[9]) > 1e-4  # the unequal loads drove the sides apart
    assert plant.rod_load(sim.x)[0] > 1.0
    assert energy(plant, sim.x) == pytest.approx(e0, abs=1e-5)
