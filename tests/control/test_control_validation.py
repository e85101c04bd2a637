"""Bad gains, names, shapes and inputs raise typed errors that say what is wrong."""

from __future__ import annotations

import math

import numpy as np
import pytest

from umac_ctrl.control import IdentityModel, NonFiniteInput, make_controller

N = 3


def build(name, **gains):
    return make_controller(name, N, IdentityModel(N), 1e-3, **gains)


@pytest.mark.parametrize(("name", "gains", "message"), [
    ("ftstsmc", {"alpha": 1.0}, r"'alpha' must be in \(0, 1\)"),
    ("ftstsmc", {"alpha": 0.0}, r"'alpha' must be in \(0, 1\)"),
    ("iftstsmc", {"beta": 1.0}, r"'beta' must be > 1"),
    ("ftstsmc", {"beta": 0.5}, r"'beta' must be > 1"),
    ("ftstsmc", {"k1": 0.0}, r"'k1' must be > 0"),
    ("iftstsmc", {"k4": -2.0}, r"'k4' must be > 0"),
    ("ftstsmc", {"k2": [1.0, -1.0, 1.0]}, r"'k2\[1\]' must be > 0"),
    ("ftstsmc", {"k3": np.ones(4)}, r"'k3' must be a scalar or an array of shape \(3,\)"),
    ("ftstsmc", {"k3": np.ones((3, 1))}, r"'k3' must be a scalar or .*, got 'shape \(3, 1\)'"),
    ("ftstsmc", {"rho": math.nan}, r"'rho' must be finite"),
    ("ftstsmc", {"eps": math.inf}, r"'eps' must be finite"),
    ("ftstsmc", {"rho": -0.1}, r"'rho' must be >= 0"),
    ("ftstsmc", {"k1": "big"}, r"'k1' must be a number"),
    ("ftstsmc", {"w_law": "fast"}, r"'w_law' must be one of paper, uniform"),
    ("iftstsmc", {"adapt": "hebbian"}, r"'adapt' must be one of gradient, paper"),
    ("iftstsmc", {"use_bias": 1}, r"'use_bias' must be true or false"),
    ("iftstsmc", {"centres": [[0, 0, 0]]}, r"'centres' must have shape \(m, 2\)"),
    ("iftstsmc", {"w0": np.zeros((N, 4))}, r"'w0' must have shape \(3, 5\)"),
    ("iftstsmc", {"w0": np.full((N, 5), np.nan)}, r"'w0' must be finite"),
    ("iftstsmc", {"w0": np.ones((N, 5)), "w_max": 1.0}, r"'w0' row 0 has norm above w_max"),
    ("iftstsmc", {"q_span": 0.0}, r"'q_span' must be > 0"),
    ("iftstsmc", {"gamma": 0.0}, r"'gamma' must be > 0"),
    ("iftstsmc", {"leakage": -1.0}, r"'leakage' must be >= 0"),
    ("iftstsmc", {"width": -1.0}, r"'width' must be > 0"),
    ("ftstsmc1", {"c": 0.0}, r"'c' must be > 0"),
    ("ftsmc", {"gamma": 1.5}, r"'gamma' must be in \(0, 1\)"),
    ("ftsmc", {"eta": -1.0}, r"'eta' must be >= 0"),
    ("ftsmc", {"ks": 0.0}, r"'ks' must be > 0"),
    ("pd", {"kp": -1.0}, r"'kp' must be > 0"),
    ("pd", {"kd": 0.0}, r"'kd' must be > 0"),
])
def test_invalid_gain_raises_naming_it(name, gains, message):
    with pytest.raises(ValueError, match=rf"^{name}: parameter {message}"):
        build(name, **gains)


def test_unknown_gain_is_named_with_the_valid_ones():
    with pytest.raises(ValueError, match=r"pd: unknown parameter\(s\) 'kf'; valid: kp, kd"):
        build("pd", kf=1.0)
    with pytest.raises(ValueError, match="'rho'"):
        build("iftstsmc", rho=2.0)   # iftstsmc has no switching gain


def test_unknown_controller_lists_the_known():
    with pytest.raises(ValueError, match="unknown controller 'lqr'; valid: ftsmc, ftstsmc1, "
                                         "ftstsmc, iftstsmc, pd"):
        make_controller("lqr", N, IdentityModel(N), 1e-3)


@pytest.mark.parametrize(("n", "dt", "message"), [
    (0, 1e-3, "n_joints must be a positive int"),
    (2.5, 1e-3, "n_joints must be a positive int"),
    (N, 0.0, "dt must be a finite number > 0"),
    (N, math.nan, "dt must be a finite number > 0"),
])
def test_bad_size_or_period(n, dt, message):
    with pytest.raises(ValueError, match=message):
        make_controller("ftstsmc", n, IdentityModel(N), dt)


def test_model_without_mass_and_bias_is_refused():
    with pytest.raises(ValueError, match=r"model must have mass\(q\) and bias\(q, dq\)"):
        make_controller("pd", N, object(), 1e-3)


@pytest.mark.parametrize("which", range(5))
@pytest.mark.parametrize("bad", [math.nan, math.inf, -math.inf])
def test_non_finite_input_raises(which, bad):
    ctrl = build("iftstsmc")
    args = [np.zeros(N) for _ in range(5)]
    args[which][1] = bad
    names = ["q", "dq", "q_ref", "dq_ref", "ddq_ref"]
    with pytest.raises(NonFiniteInput, match=rf"{names[which]}\[1\]"):
        ctrl.step(0.0, *args)
    assert issubclass(NonFiniteInput, ValueError)


def test_wrong_input_shape_raises():
    ctrl = build("ftstsmc")
    z = np.zeros(N)
    with pytest.raises(ValueError, match=r"dq must have shape \(3,\), got \(4,\)"):
        ctrl.step(0.0, z, np.zeros(4), z, z, z)


def test_load_state_checks_keys_and_shapes():
    ctrl = build("iftstsmc")
    with pytest.raises(ValueError, match="state needs keys"):
        ctrl.load_state({"w": np.zeros(N)})
    with pytest.raises(ValueError, match="state 'weights' must be finite with shape"):
        ctrl.load_state({"w": np.zeros(N), "weights": np.zeros((N, 4))})
