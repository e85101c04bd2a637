"""sig^a and the finiteness of every law's output (property-based)."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.sig import sig, sign

finite = st.floats(min_value=-1e3, max_value=1e3, allow_nan=False)
exponent = st.floats(min_value=0.0, max_value=3.0)


def test_sign_and_sig_at_points():
    assert sign(0.0) == 0.0 and sign(-0.0) == 0.0 and sign(2.0) == 1.0 and sign(-3.0) == -1.0
    assert math.isnan(sign(math.nan))
    assert sig(0.0, 0.0) == 0.0  # sig⁰ = sign, not 0**0 = 1
    assert sig(-4.0, 0.5) == -2.0 and sig(8.0, 1 / 3) == pytest.approx(2.0)
    assert sig(-3.0, 0.0) == -1.0


@given(finite, exponent)
def test_sig_is_odd(x, a):
    assert sig(-x, a) == -sig(x, a)
    assert sig(x, a) == pytest.approx(math.copysign(abs(x) ** a, x) if x else 0.0, rel=1e-15)


@given(finite, st.floats(min_value=0.1, max_value=3.0))
def test_sig_is_continuous(x, a):
    # |sig^a(x + δ) − sig^a(x)| → 0 as δ → 0, also across x = 0, for a > 0.
    d = 1e-9
    assert abs(sig(x + d, a) - sig(x, a)) <= 2 * max(d ** min(a, 1.0), abs(x) ** a * 1e-6)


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
