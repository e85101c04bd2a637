"""Amplifier saturation and DAC quantisation; encoder counts and velocity."""

import math

import numpy as np
import pytest

from hil_sim.drives import Amplifiers, Encoders


def test_full_scale_and_saturation(cfg):
    amps = Amplifiers(cfg.machine, cfg.plant)
    tau = amps.tau_from_percent([100.0, -100.0, 100.0, 250.0, -1e6, -150.0])
    np.testing.assert_allclose(tau, [3000.0, -3000.0, 150.0, 3000.0, -3000.0, -150.0])


def test_dac_quantisation(cfg):
    amps = Amplifiers(cfg.machine, cfg.plant)
    code_pct = 100.0 / 32767.0  # one code of a 16-bit signed DAC, in percent
    pct = np.array([0.4, 0.6, 40.0, 1.4, -0.6, 2.6]) * code_pct
    tau = amps.tau_from_percent(pct)
    codes = tau / (amps.output_scale / 32767.0)
    np.testing.assert_allclose(codes, [0.0, 1.0, 40.0, 1.0, -1.0, 3.0], atol=1e-9)
    assert tau[1] == pytest.approx(3000.0 / 32767.0) and tau[5] == pytest.approx(
        3 * 150.0 / 32767.0
    )


def test_non_finite_command_is_refused(cfg):
    with pytest.raises(ValueError, match="non-finite"):
        Amplifiers(cfg.machine, cfg.plant).tau_from_percent([0.0, math.nan, 0, 0, 0, 0])


def test_encoder_resolution_matches_the_joint_config(cfg):
    enc = Encoders(cfg.machine, cfg.plant)
    host = [j.counts_per_unit for j in cfg.machine.joints]
    np.testing.assert_array_equal(enc.counts_per_unit, host)
    assert enc.counts_per_unit[0] == 2**22 / cfg.machine.geometry.lead


def test_counts_are_whole_and_truncate(cfg):
    enc = Encoders(cfg.machine, cfg.plant)
    c = enc.counts([0.25, 1e-9, 1.0, -1e-9, 0.5 + 0.9 / 419430400.0, -0.5])
    assert c.dtype == np.int64
    assert c.tolist()[:2] == [104857600, 0]
    assert c[3] == -1 and c[4] == 209715200
    assert c[5] == math.floor(-0.5 * enc.counts_per_unit[5])


def test_velocity_is_counts_per_servo_cycle(cfg):
    enc = Encoders(cfg.machine, cfg.plant, velocity_window=4)
    period = 1.0 / cfg.plant.servo_hz
    v = np.array([0.1, -0.05, 2.0, 0.0, 0.12, -3.0])
    for k in range(10):
        enc.sample(0.3 + v * k * period)
    np.testing.assert_allclose(enc.velocity, v * period * enc.counts_per_unit, rtol=1e-4, atol=0.3)
    assert enc.position.tolist() == enc.counts(0.3 + v * 9 * period).tolist()


def test_first_sample_reads_at_rest(cfg):
    enc = Encoders(cfg.machine, cfg.plant)
    enc.sample([0.3] * 6)
    assert not enc.velocity.any()
    with pytest.raises(ValueError):
        Encoders(cfg.machine, cfg.plant, velocity_window=0)
