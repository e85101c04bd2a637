"""sign, the scalar and array forms of the laws' formulas, and the finiteness of every output."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.elementwise import ARRAY, SCALAR, sign
from umac_ctrl.control.supertwist import fixed_time_surface, super_twisting

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)


def test_sign_at_points():
    assert sign(0.0) == 0.0 and sign(-0.0) == 0.0 and sign(2.0) == 1.0 and sign(-3.0) == -1.0
    assert math.isnan(sign(math.nan))
    np.testing.assert_array_equal(ARRAY.sign(np.array([0.0, 2.0, -3.0])), [0.0, 1.0, -1.0])


@given(e=finite, de=finite, alpha=st.floats(0.05, 0.95), beta=st.floats(1.01, 3.0))
def test_surface_is_odd_and_zero_at_rest(e, de, alpha, beta):
    s, a_eq = fixed_time_surface(e, de, alpha, beta, 1e-4)
    s_neg, a_neg = fixed_time_surface(-e, -de, alpha, beta, 1e-4)
    assert s_neg == -s and a_neg == -a_eq
    assert fixed_time_surface(0.0, 0.0, alpha, beta, 1e-4) == (0.0, 0.0)


@given(s=finite, uniform=st.booleans())
def test_twisting_terms_are_odd_and_continuous_at_zero(s, uniform):
    half, three_half, wdot = super_twisting(s, 2.0, 3.0, uniform)
    assert super_twisting(-s, 2.0, 3.0, uniform) == (-half, -three_half, -wdot)
    assert half == math.copysign(math.sqrt(abs(s)), s)
    small = super_twisting(1e-12, 2.0, 3.0, False)
    assert abs(small[0]) <= 1e-6 and abs(small[2]) <= 1e-5  # no jump at s = 0 (paper law)


@settings(max_examples=50, deadline=None)
@given(e=st.lists(finite, min_size=8, max_size=8), de=st.lists(finite, min_size=8, max_size=8),
       uniform=st.booleans())
def test_array_form_equals_the_scalar_form(e, de, uniform):
    # numpy's pow and libm's may differ in the last bit, so equal to rounding, not bitwise.
    e_arr, de_arr = np.array(e), np.array(de)
    s_arr, a_arr = fixed_time_surface(e_arr, de_arr, 0.52, 1.01, 1e-4, ARRAY)
    tw_arr = super_twisting(s_arr, 2.3, 229.5, uniform, ARRAY)
    for i in range(8):
        s, a_eq = fixed_time_surface(e[i], de[i], 0.52, 1.01, 1e-4, SCALAR)
        assert math.isclose(s_arr[i], s, rel_tol=1e-13, abs_tol=1e-300)
        assert math.isclose(a_arr[i], a_eq, rel_tol=1e-13, abs_tol=1e-300)
        for got, want in zip(tw_arr, super_twisting(s, 2.3, 229.5, uniform), strict=True):
            assert math.isclose(got[i], want, rel_tol=1e-12, abs_tol=1e-9)


vec = st.lists(finite, min_size=3, max_size=3).map(np.array)


@settings(max_examples=60, deadline=None)
@given(name=st.sampled_from(list(CONTROLLERS)), q=vec, dq=vec, q_ref=vec, dq_ref=vec,
       ddq_ref=vec, zero_e=st.booleans())
def test_outputs_finite_for_finite_inputs(name, q, dq, q_ref, dq_ref, ddq_ref, zero_e):
    if zero_e:  # e = 0 exactly with ė ≠ 0: the |e|^(α−1) singularity
        q_ref = q.copy()
        dq = dq_ref + 0.5
    ctrl = make_controller(name, 3, IdentityModel(3), 1e-3)
    for _ in range(3):
        u = ctrl.step(0.0, q, dq, q_ref, dq_ref, ddq_ref)
        assert np.isfinite(u).all()
    assert all(np.isfinite(v).all() for v in ctrl.state().values())
