"""Closed loop on an exact double integrator: every law drives |e| below 1e-6.

Plant q̈ = u per joint (IdentityModel), u held over each 1 ms period and integrated exactly
(zero-order hold). The reference is a quadratic in t: its q̈_d is constant, so the
feed-forward −q̈_d is exact under the hold and any error left is the law's own, not a
discretisation lag. Initial errors of 10 and 20 mm; 5 s is a few times the slowest law's
settling from them (FTSTSMC-1 reaches 1e-6 at about 3 s), and the last second is checked.
"""

from __future__ import annotations

import numpy as np
import pytest

from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller

DT = 1e-3
A = np.array([0.1, -0.3])
B = np.array([0.05, 0.2])
C = np.array([0.02, -0.1])


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_error_converges_below_1e_6(name):
    ctrl = make_controller(name, 2, IdentityModel(2), DT)
    q = A + np.array([0.01, -0.02])
    dq = B.copy()
    worst_late = 0.0
    steps = 5000
    for k in range(steps):
        t = k * DT
        q_ref = A + B * t + C * t * t
        u = ctrl.step(t, q, dq, q_ref, B + 2 * C * t, 2 * C)
        if k >= steps - 1000:
            worst_late = max(worst_late, float(np.abs(q - q_ref).max()))
        q = q + DT * dq + 0.5 * DT * DT * u
        dq = dq + DT * u
    assert worst_late < 1e-6
