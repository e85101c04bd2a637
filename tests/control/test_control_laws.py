"""Each law against an independent scalar re-statement of docs/CONTROL.md, to 1e-12 relative."""

from __future__ import annotations

import numpy as np
import pytest
from control_reference import (
    CoupledModel,
    ftsmc_joint,
    ftstsmc1_joint,
    ftstsmc_joint,
    iftstsmc_joint,
    pd_joint,
)

from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller

N = 6
DT = 1e-3
RTOL = 1e-12

# Joints: e > 0, e < 0, e = 0 with ė ≠ 0, e = ė = 0, and s = 0 exactly from both sides
# (|e| = 1 makes both powers 1, so ė = ∓2 cancels them).
Q_REF = np.array([0.3, 0.1, 0.2, -0.4, 0.5, -0.2])
E = np.array([0.004, -0.03, 0.0, 0.0, 1.0, -1.0])
DE = np.array([0.1, 0.05, -0.2, 0.0, -2.0, 2.0])
DQ_REF = np.array([0.01, -0.2, 0.3, 0.0, 0.1, -0.05])
DDQ_REF = np.array([0.5, -1.0, 0.0, 2.0, 0.3, -0.7])


def inputs(k: int):
    """Inputs of step k: the base point, drifting a little so later steps differ.

    The two s = 0 joints do not drift: their cancellation is exact only for these values.
    """
    drift = 1e-3 * k * np.array([1.0, 2.0, 3.0, 4.0, 0.0, 0.0])
    q_ref = Q_REF + drift
    dq_ref = DQ_REF - drift
    return k * DT, q_ref + E, dq_ref + DE, q_ref, dq_ref, DDQ_REF + drift


def gains_of(ctrl):
    """Per-joint gain dicts from ``ctrl.gains`` (scalars repeated)."""
    return [{k: (v[j] if isinstance(v, list) and k not in ("centres", "w0") else v)
             for k, v in ctrl.gains.items()} for j in range(ctrl.n)]


def assert_close(actual, expected):
    np.testing.assert_allclose(actual, expected, rtol=RTOL, atol=1e-13)


@pytest.mark.parametrize("gains", [{}, {"w_law": "uniform"},
                                   {"k1": np.linspace(1, 2, N), "rho": 0.0, "beta": 1.5}])
def test_ftstsmc_matches_reference(gains):
    model = CoupledModel(N)
    ctrl = make_controller("ftstsmc", N, model, DT, **gains)
    g = gains_of(ctrl)
    w = [0.0] * N
    for k in range(4):
        t, q, dq, q_ref, dq_ref, ddq_ref = inputs(k)
        rows = [ftstsmc_joint(q[j] - q_ref[j], dq[j] - dq_ref[j], ddq_ref[j], w[j], g[j], DT)
                for j in range(N)]
        v = np.array([r[0] for r in rows])
        u = ctrl.step(t, q, dq, q_ref, dq_ref, ddq_ref)
        assert_close(u, model.bias(q, dq) - model.mass(q) @ v)
        assert_close(ctrl.terms.s, [r[1] for r in rows])
        assert_close(ctrl.terms.a_eq, [r[2] for r in rows])
        assert_close(ctrl.terms.w, w)
        assert ctrl.terms.s[4] == 0.0 and ctrl.terms.s[5] == 0.0
        w = [r[3] for r in rows]


@pytest.mark.parametrize("gains", [
    {},
    {"adapt": "paper", "w_law": "uniform"},
    {"use_bias": True, "leakage": 0.2, "gamma": np.linspace(100, 600, N)},
    {"w_max": 0.05, "gamma": 5e4},   # projection active from the first update
    {"centres": [[-1, 0.5], [0.3, -0.2], [0.9, 0.9]], "width": np.linspace(0.5, 2, N)},
])
def test_iftstsmc_matches_reference(gains):
    model = CoupledModel(N)
    base = {"q_center": np.linspace(-0.2, 0.2, N), "q_span": np.linspace(0.5, 1.5, N),
            "v_span": 0.8}
    probe = make_controller("iftstsmc", N, IdentityModel(N), DT, **{**base, **gains})
    m = len(probe.gains["centres"])
    w0 = 0.01 * np.arange(N * m).reshape(N, m) - 0.1
    w0 *= min(1.0, 0.5 * gains.get("w_max", 1e4) / np.linalg.norm(w0, axis=1).max())
    ctrl = make_controller("iftstsmc", N, model, DT, **{**base, **gains}, w0=w0)
    g = gains_of(ctrl)
    for gj in g:
        gj["centres"] = np.array(gj["centres"])
    W = [w0[j].copy() for j in range(N)]
    w = [0.0] * N
    for k in range(4):
        t, q, dq, q_ref, dq_ref, ddq_ref = inputs(k)
        rows = [iftstsmc_joint(q[j], dq[j], q[j] - q_ref[j], dq[j] - dq_ref[j], ddq_ref[j],
                               w[j], W[j], g[j], DT) for j in range(N)]
        v = np.array([r[0] for r in rows])
        u = ctrl.step(t, q, dq, q_ref, dq_ref, ddq_ref)
        expected = -(model.mass(q) @ v)
        if ctrl.gains["use_bias"]:
            expected = expected + model.bias(q, dq)
        assert_close(u, expected)
        assert_close(ctrl.terms.s, [r[1] for r in rows])
        assert_close(ctrl.terms.fhat, [r[2] for r in rows])
        assert_close(ctrl.terms.wnorm, [np.linalg.norm(x) for x in W])
        W = [r[3] for r in rows]
        w = [r[4] for r in rows]
        assert_close(ctrl.state()["weights"], np.array(W))
        assert_close(ctrl.state()["w"], w)
    if "w_max" in gains:  # joints 0-2 have s ≠ 0 and hit the bound; 3-5 have s = 0
        norms = np.linalg.norm(ctrl.state()["weights"], axis=1)
        assert np.allclose(norms[:3], gains["w_max"], rtol=1e-14)
        assert np.all(norms[3:] < gains["w_max"])


def test_ftstsmc1_matches_reference():
    model = CoupledModel(N)
    ctrl = make_controller("ftstsmc1", N, model, DT, c=np.linspace(2, 7, N))
    g = gains_of(ctrl)
    w = [0.0] * N
    for k in range(3):
        t, q, dq, q_ref, dq_ref, ddq_ref = inputs(k)
        rows = [ftstsmc1_joint(q[j] - q_ref[j], dq[j] - dq_ref[j], ddq_ref[j], w[j], g[j], DT)
                for j in range(N)]
        u = ctrl.step(t, q, dq, q_ref, dq_ref, ddq_ref)
        assert_close(u, model.bias(q, dq) - model.mass(q) @ np.array([r[0] for r in rows]))
        assert_close(ctrl.terms.s, [r[1] for r in rows])
        w = [r[2] for r in rows]
        assert_close(ctrl.state()["w"], w)


def test_ftstsmc1_surface_zero_exactly():
    ctrl = make_controller("ftstsmc1", 1, IdentityModel(1), DT, c=4.0)
    u = ctrl.step(0.0, np.array([0.25]), np.array([-1.0]), np.zeros(1), np.zeros(1), np.zeros(1))
    assert ctrl.terms.s[0] == 0.0
    assert u[0] == -(4.0 * -1.0)  # only the c·ė term remains
    assert ctrl.state()["w"][0] == 0.0  # sign(0) = 0 and sig²(0) = 0


@pytest.mark.parametrize(("name", "ref"), [("ftsmc", ftsmc_joint), ("pd", pd_joint)])
def test_memoryless_laws_match_reference(name, ref):
    model = CoupledModel(N)
    ctrl = make_controller(name, N, model, DT)
    g = gains_of(ctrl)
    for k in range(2):
        t, q, dq, q_ref, dq_ref, ddq_ref = inputs(k)
        out = [ref(q[j] - q_ref[j], dq[j] - dq_ref[j], ddq_ref[j], g[j]) for j in range(N)]
        v = np.array([o[0] if isinstance(o, tuple) else o for o in out])
        assert_close(ctrl.step(t, q, dq, q_ref, dq_ref, ddq_ref),
                     model.bias(q, dq) - model.mass(q) @ v)
    assert ctrl.state() == {}


@pytest.mark.parametrize("name", list(CONTROLLERS))
@pytest.mark.parametrize("err", [0.01, -0.01])
def test_positive_error_gives_restoring_output(name, err):
    ctrl = make_controller(name, 1, IdentityModel(1), DT)
    z = np.zeros(1)
    u = ctrl.step(0.0, np.array([err]), z, z, z, z)
    assert np.sign(u[0]) == -np.sign(err)


def test_euler_order_first_step_uses_zero_w_second_uses_dt_wdot():
    ctrl = make_controller("ftstsmc", 1, IdentityModel(1), DT)
    z = np.zeros(1)
    q = np.array([0.02])
    g = gains_of(ctrl)[0]
    v0, s0, _, w1 = ftstsmc_joint(0.02, 0.0, 0.0, 0.0, g, DT)
    u0 = ctrl.step(0.0, q, z, z, z, z)
    assert ctrl.terms.w[0] == 0.0
    assert_close(u0, [-v0])
    wdot0 = -g["k2"] * s0 ** 0.5 - g["k4"] * s0 ** 1.5
    assert w1 == pytest.approx(DT * wdot0, rel=1e-14)
    u1 = ctrl.step(DT, q, z, z, z, z)
    assert ctrl.terms.w[0] == pytest.approx(DT * wdot0, rel=1e-14)
    assert_close(u1, u0 + w1)   # same inputs: only −w changed, and τ = −v


@pytest.mark.parametrize("name", ["ftstsmc", "iftstsmc", "ftstsmc1"])
def test_reset_restores_initial_behaviour(name):
    ctrl = make_controller(name, N, CoupledModel(N), DT)
    first = ctrl.step(*inputs(0))
    for k in range(1, 5):
        ctrl.step(*inputs(k))
    assert not np.array_equal(ctrl.state()["w"], np.zeros(N))
    ctrl.reset()
    assert np.array_equal(ctrl.state()["w"], np.zeros(N))
    if name == "iftstsmc":
        assert np.array_equal(ctrl.state()["weights"], np.zeros((N, 5)))
    assert np.array_equal(ctrl.terms.s, np.zeros(N))
    assert np.array_equal(ctrl.step(*inputs(0)), first)


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_state_round_trip_repeats_outputs_exactly(name):
    a = make_controller(name, N, CoupledModel(N), DT)
    for k in range(3):
        a.step(*inputs(k))
    snap = a.state()
    later = [a.step(*inputs(k)) for k in range(3, 7)]
    b = make_controller(name, N, CoupledModel(N), DT)
    b.load_state(snap)
    for k, u in zip(range(3, 7), later, strict=True):
        assert np.array_equal(b.step(*inputs(k)), u)


def test_state_is_a_copy():
    ctrl = make_controller("iftstsmc", N, IdentityModel(N), DT)
    ctrl.step(*inputs(0))
    snap = ctrl.state()
    keep = {k: v.copy() for k, v in snap.items()}
    for v in snap.values():
        v += 1.0
    assert all(np.array_equal(ctrl.state()[k], keep[k]) for k in keep)


def test_gains_are_json_and_resolved():
    import json
    ctrl = make_controller("iftstsmc", N, IdentityModel(N), DT, k1=np.full(N, 2.0))
    back = json.loads(json.dumps(ctrl.gains))
    assert back["k1"] == [2.0] * N and back["k2"] == 2.3 and back["adapt"] == "gradient"
    assert back["centres"] == [[-1.0, -1.0], [-0.5, -0.5], [0.0, 0.0], [0.5, 0.5], [1.0, 1.0]]
    assert back["w0"] == [[0.0] * 5] * N
    assert ctrl.name == "iftstsmc" and ctrl.n == N and ctrl.dt == DT


def test_step_returns_a_new_array_each_time():
    ctrl = make_controller("ftstsmc", N, IdentityModel(N), DT)
    u0 = ctrl.step(*inputs(0))
    u1 = ctrl.step(*inputs(0))
    assert u0 is not u1 and not np.array_equal(u0, u1)
