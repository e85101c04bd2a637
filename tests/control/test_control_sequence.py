"""Controller.sequence: K steps at once, bit for bit what K calls of step return."""

from __future__ import annotations

import numpy as np
import pytest

from umac_ctrl.config import controller_kwargs, default_config_path, load_config
from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.base import TERM_NAMES
from umac_ctrl.mechanism import NominalModel, inverse_kinematics

CFG = load_config(default_config_path())
STEPS = 400


def recorded(seed: int, steps: int = STEPS):
    """Inputs like a log's: a moving reference and a state wandering about it."""
    rng = np.random.default_rng(seed)
    top = np.array(list(inverse_kinematics(0.0725, -0.70, 0.0, CFG.machine.geometry)) * 2)
    t = np.arange(steps)[:, None] * 1e-3
    q_ref = top + 0.02 * np.sin(t + np.arange(6))
    dq_ref = 0.02 * np.cos(t + np.arange(6))
    ddq_ref = -0.02 * np.sin(t + np.arange(6))
    q = q_ref + np.cumsum(rng.normal(0.0, 2e-4, (steps, 6)), axis=0)
    dq = dq_ref + rng.normal(0.0, 1e-2, (steps, 6))
    q[steps // 2, 0] = q_ref[steps // 2, 0]  # e = 0 exactly once: the |e|^(α−1) clamp
    return q, dq, q_ref, dq_ref, ddq_ref


def stepped(ctrl, inputs):
    q, dq, q_ref, dq_ref, ddq_ref = inputs
    out = {name: [] for name in ("u", *TERM_NAMES)}
    for k in range(len(q)):
        out["u"].append(ctrl.step(k * 1e-3, q[k], dq[k], q_ref[k], dq_ref[k], ddq_ref[k]))
        for name in TERM_NAMES:
            out[name].append(getattr(ctrl.terms, name).copy())
    return {name: np.array(rows) for name, rows in out.items()}


def models():
    return {"nominal": NominalModel(CFG.machine.geometry, CFG.machine.masses),
            "identity": IdentityModel(6)}


@pytest.mark.parametrize("model_kind", ["nominal", "identity"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_sequence_is_bit_identical_to_stepping(name, model_kind):
    model = models()[model_kind]
    gains = controller_kwargs(CFG, name)
    inputs = recorded(seed=len(name))
    reference = stepped(make_controller(name, 6, model, 1e-3, **gains), inputs)
    ctrl = make_controller(name, 6, model, 1e-3, **gains)
    before = ctrl.state()
    got = ctrl.sequence(*inputs)
    assert got is not None
    for key, want in reference.items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)
    for key, value in ctrl.state().items():  # the controller's own state is untouched
        np.testing.assert_array_equal(value, before[key])


@pytest.mark.parametrize("n", [1, 2])
def test_sequence_is_bit_identical_for_few_joints_and_many_centres(n):
    """One joint and nine centres: the layout where a reduction over centres would go
    pairwise for a step and in order for a sequence."""
    centres = np.column_stack([np.linspace(-1.0, 1.0, 9)] * 2)
    gains = {"centres": centres.tolist(), "gamma": [500.0] * n}
    q, dq, q_ref, dq_ref, ddq_ref = (a[:, :n] for a in recorded(seed=3))
    inputs = (q, dq, q_ref, dq_ref, ddq_ref)
    reference = stepped(make_controller("iftstsmc", n, IdentityModel(n), 1e-3, **gains), inputs)
    got = make_controller("iftstsmc", n, IdentityModel(n), 1e-3, **gains).sequence(*inputs)
    assert got is not None
    for key, want in reference.items():
        np.testing.assert_array_equal(got[key], want, err_msg=key)


def test_sequence_computes_nothing_from_uninitialised_memory():
    """Freed blocks full of signalling NaNs are what a fresh np.empty may hand out next: the
    sequence must not multiply by any of it (an FP exception under errstate "raise")."""
    inputs = recorded(seed=1, steps=50)
    ctrl = make_controller("iftstsmc", 6, IdentityModel(6), 1e-3)
    junk = [np.zeros((5, 50, 6)).view(np.uint64) for _ in range(12)]
    for block in junk:
        block[:] = 0x7FF0000000000001  # a signalling NaN
    del block, junk
    with np.errstate(all="raise"):
        assert ctrl.sequence(*inputs) is not None


def test_sequence_starts_from_the_current_state():
    model = models()["nominal"]
    gains = controller_kwargs(CFG, "iftstsmc")
    inputs = recorded(seed=3)
    head = tuple(a[:150] for a in inputs)
    tail = tuple(a[150:] for a in inputs)
    whole = stepped(make_controller("iftstsmc", 6, model, 1e-3, **gains), inputs)
    ctrl = make_controller("iftstsmc", 6, model, 1e-3, **gains)
    stepped(ctrl, head)
    got = ctrl.sequence(*tail)
    for key in ("u", "w", "fhat", "wnorm"):
        np.testing.assert_array_equal(got[key], whole[key][150:], err_msg=key)


def test_no_sequence_where_the_update_is_not_a_running_sum():
    model = models()["identity"]
    inputs = recorded(seed=1)
    leaky = make_controller("iftstsmc", 6, model, 1e-3, leakage=0.1)
    assert leaky.sequence(*inputs) is None
    tight = make_controller("iftstsmc", 6, model, 1e-3, w_max=1e-9)  # projection acts at once
    assert tight.sequence(*inputs) is None
    bad = [a.copy() for a in inputs]
    bad[0][10, 2] = np.nan
    assert make_controller("ftstsmc", 6, model, 1e-3).sequence(*bad) is None
    assert make_controller("ftstsmc", 6, model, 1e-3).sequence(*(a[:, :3] for a in inputs)) \
        is None
    assert make_controller("ftstsmc", 6, model, 1e-3).sequence(*(a[:0] for a in inputs)) is None


class MassOnly:
    """A model with only the contract's methods."""

    def mass(self, q):
        return np.eye(6) * 2.0

    def bias(self, q, dq):
        return np.ones(6)


def test_a_model_without_a_batch_form_steps_but_has_no_sequence():
    ctrl = make_controller("ftstsmc", 6, MassOnly(), 1e-3)
    inputs = recorded(seed=2, steps=5)
    u = ctrl.step(0.0, *(a[0] for a in inputs))
    assert np.isfinite(u).all()
    assert ctrl.sequence(*inputs) is None
