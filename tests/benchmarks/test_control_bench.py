"""Controller step cost, 6 joints, IdentityModel (issue targets: ftstsmc ≤ 15 µs,
iftstsmc with 5 nodes/joint ≤ 30 µs, medians). Run by hand:
``python -m pytest tests/benchmarks/test_control_bench.py -m benchmark --benchmark-enable -q``.
"""

from __future__ import annotations

import numpy as np
import pytest

from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller

pytestmark = pytest.mark.benchmark

N = 6


@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_step(benchmark, name):
    ctrl = make_controller(name, N, IdentityModel(N), 1e-3)
    q = np.linspace(0.2, 0.5, N)
    dq = np.full(N, 0.05)
    q_ref = q + np.linspace(-2e-3, 2e-3, N)
    dq_ref = np.zeros(N)
    ddq_ref = np.full(N, 0.1)
    u = benchmark(ctrl.step, 0.0, q, dq, q_ref, dq_ref, ddq_ref)
    assert np.isfinite(u).all()
