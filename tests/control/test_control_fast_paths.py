"""The control loop's flat float paths equal the formulas they stand for, bit for bit: the RBF
networks of the step (RbfJoints) against the array ones (RbfNetworks), and the IFTSTSMC joint
kernel against the shared formula evaluated through SCALAR."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.control.elementwise import SCALAR
from umac_ctrl.control.iftstsmc import iftstsmc_floats, iftstsmc_joint
from umac_ctrl.control.rbf import RbfJoints, RbfNetworks, default_centres

N = 6
# Errors from exact zero through |e| < eps to large, and the non-finite values the formula
# must propagate alike on both paths.
# Mostly finite, so that most joints give finite values whose rounding must match.
values = st.one_of(*[st.floats(-1e3, 1e3)] * 6,
                   st.sampled_from([0.0, -0.0, 5e-5, -5e-5, 1e-300]),
                   st.sampled_from([math.nan, math.inf, -math.inf]))
joint_rows = st.tuples(*[st.floats(0.1, 300.0)] * 4, st.floats(0.05, 0.95), st.floats(1.0, 3.0),
                       st.floats(1e-6, 1e-2), st.floats(1e-4, 10.0))


@settings(max_examples=300, deadline=None)
@given(inputs=st.lists(st.tuples(values, values, values, values, values, joint_rows),
                       min_size=1, max_size=6),
       uniform=st.booleans(), paper=st.booleans())
def test_iftstsmc_kernel_equals_the_shared_formula(inputs, uniform, paper):
    e, de, ddq, w, fhat, rows = (list(c) for c in zip(*inputs, strict=True))
    dt = 1e-3
    got = iftstsmc_floats(e, de, ddq, w, fhat, rows, dt, uniform, paper)
    want = [[], [], [], [], []]
    for ei, dei, ddi, wi, fi, row in inputs:
        x, s, a_eq, wdot, coef = iftstsmc_joint(ei, dei, ddi, *row, uniform, paper, SCALAR)
        for out, value in zip(want, (x - wi + fi, s, a_eq, wi + dt * wdot, coef), strict=True):
            out.append(value)
    for g, w_ in zip(got, want, strict=True):
        g, w_ = np.array(g), np.array(w_)
        # NaN where the formula gives NaN, the same value elsewhere, zeros of the same sign
        # (the sign of a NaN is not a value: IEEE 754 leaves it to the hardware).
        np.testing.assert_array_equal(g, w_)
        assert np.array_equal(np.signbit(g[~np.isnan(g)]), np.signbit(w_[~np.isnan(w_)]))


@settings(max_examples=40, deadline=None)
@given(seed=st.integers(0, 2**32 - 1), m=st.integers(1, 9), leaky=st.booleans(),
       w_max=st.sampled_from([1e4, 0.05]), steps=st.integers(1, 30))
def test_float_steps_equal_exact_array_steps(seed, m, leaky, w_max, steps):
    rng = np.random.default_rng(seed)
    centres = default_centres(m) if m > 1 else np.zeros((1, 2))
    spec = (centres, rng.uniform(0.3, 2.0, N), rng.normal(0.0, 1.0, N),
            rng.uniform(0.1, 10.0, N), rng.uniform(0.1, 10.0, N))
    w0 = rng.normal(0.0, 0.01, (N, m))
    floats, arrays = RbfJoints(*spec, w0), RbfNetworks(*spec, w0, exact=True)
    leak = rng.uniform(0.0, 1e-3, N) if leaky else None
    limit = np.full(N, w_max)  # 0.05: the projection acts within a few steps
    for _ in range(steps):
        q, dq = rng.normal(0.0, 2.0, N), rng.normal(0.0, 5.0, N)
        coef = rng.normal(0.0, 0.05, N)
        got = floats.activate(q.tolist(), dq.tolist())
        want = arrays.activate(q, dq)
        assert got == want.tolist()
        norms = floats.adapt(coef.tolist(), None if leak is None else leak.tolist(),
                             limit.tolist())
        assert norms == arrays.adapt(coef, leak, limit).tolist()
        np.testing.assert_array_equal(floats.weights,
                                      np.moveaxis(arrays._w, 0, -1))
    assert floats.norms() == arrays.norms().tolist()


def test_weights_round_trip_and_reset():
    rng = np.random.default_rng(1)
    spec = (default_centres(), np.ones(N), np.zeros(N), np.ones(N), np.ones(N))
    w0 = rng.normal(0.0, 0.1, (N, 5))
    net = RbfJoints(*spec, w0)
    other = rng.normal(0.0, 0.1, (N, 5))
    net.set_weights(other)
    np.testing.assert_array_equal(net.weights, other)
    net.reset()
    np.testing.assert_array_equal(net.weights, w0)
