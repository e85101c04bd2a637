"""The compiled IFTSTSMC step (src/umac_ctrl/_iftstsmc.c) gives the Python floats' results bit
for bit — outputs, terms and state, step after step, in every variant of the law — and leaves
every failure to the Python code, which raises as it always did."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.compiled import law_kernels
from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.control import make_controller
from umac_ctrl.mechanism import NominalModel

N = 6


@pytest.fixture(scope="module")
def model():
    cfg = load_config(default_config_path())
    return NominalModel(cfg.machine.geometry, cfg.machine.masses)


def pair(model, **gains):
    """The same controller twice: ``compiled`` as it runs, ``python`` on the Python floats."""
    compiled = make_controller("iftstsmc", N, model, 1e-3, **gains)
    python = make_controller("iftstsmc", N, model, 1e-3, **gains)
    python._kernel = None
    return compiled, python


def bits(values) -> list[str]:
    return [float(v).hex() for v in np.ravel(values)]


def snapshot(c) -> list[list[str]]:
    t = c.terms
    return [bits(x) for x in (t.s, t.a_eq, t.w, t.fhat, t.wnorm, *c.state().values())]


def test_the_kernel_is_built():
    # setup.py builds it wherever a C compiler is (every machine this project installs on).
    assert law_kernels is not None, "umac_ctrl._iftstsmc was not built: is there a C compiler?"


@settings(max_examples=60, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), steps=st.integers(1, 40),
       w_law=st.sampled_from(["paper", "uniform"]), adapt=st.sampled_from(["gradient", "paper"]),
       leakage=st.sampled_from([0.0, 0.02]), w_max=st.sampled_from([1e4, 0.05]),
       use_bias=st.booleans(), scale=st.sampled_from([1e-4, 1e-2, 1.0]))
def test_steps_are_the_python_ones_bit_for_bit(model, seed, steps, w_law, adapt, leakage,
                                               w_max, use_bias, scale):
    # scale: errors within eps, around it and far beyond; w_max 0.05 projects within steps.
    compiled, python = pair(model, w_law=w_law, adapt=adapt, leakage=leakage, w_max=w_max,
                            use_bias=use_bias)
    rng = np.random.default_rng(seed)
    q0 = np.array([0.05, 0.0, 0.3, 0.05, 0.0, 0.3])
    for k in range(steps):
        q = (q0 + rng.normal(0.0, 0.01, N)).tolist()
        dq = rng.normal(0.0, 0.2, N).tolist()
        q_ref = (np.array(q) + rng.normal(0.0, scale, N)).tolist()
        dq_ref = (np.array(dq) + rng.normal(0.0, scale, N)).tolist()
        ddq = rng.normal(0.0, 1.0, N).tolist()
        got = compiled.step_floats(k * 1e-3, q, dq, q_ref, dq_ref, ddq)
        want = python.step_floats(k * 1e-3, q, dq, q_ref, dq_ref, ddq)
        assert bits(got) == bits(want)
        assert snapshot(compiled) == snapshot(python)


def test_where_python_raises_the_python_code_runs_and_raises(model):
    compiled, python = pair(model, beta=3.0)
    q = [0.05, 0.0, 0.3, 0.05, 0.0, 0.3]
    far = [x + 1e120 for x in q]  # |e|**3 overflows: float ** raises OverflowError
    for c in (compiled, python):
        with pytest.raises(OverflowError):
            c.step_floats(0.0, q, [0.0] * N, far, [0.0] * N, [0.0] * N)
    assert law_kernels.step(q, [0.0] * N, [-1e120] * N, [0.0] * N, [0.0] * N, [0.0] * N,
                            compiled._rbf.weight_lists, compiled._packed_rows,
                            compiled._rbf.packed_centres, compiled._rbf.packed_joints, 1e-3,
                            False, False, None, [1e4] * N) is None


@pytest.mark.parametrize("bad, match", [
    (lambda a: a.__setitem__(1, [0.0] * 5), "dq: expected 6 values"),
    (lambda a: a.__setitem__(7, b"\x00" * 8), "rows: expected 48 packed doubles"),
    (lambda a: a.__setitem__(6, [[0.0] * 4] * 6), "weights row: expected 5 values"),
    (lambda a: a.__setitem__(13, "no"), "leak: expected 6 values"),
    (lambda a: a.__setitem__(2, [None] * 6), "must be real number"),
])
def test_wrong_arguments_are_refused_with_a_reason(model, bad, match):
    c, _ = pair(model)
    rbf = c._rbf
    args = [[0.0] * N] * 6 + [rbf.weight_lists, c._packed_rows, rbf.packed_centres,
                              rbf.packed_joints, 1e-3, False, False, None, [1e4] * N]
    bad(args)
    with pytest.raises((TypeError, ValueError), match=match):
        law_kernels.step(*args)
