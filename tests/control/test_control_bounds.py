"""Fixed-time figures: docs/CONTROL.md's numbers, the quadrature, eq. (16), reaching times."""

from __future__ import annotations

import math

import numpy as np
import pytest

from umac_ctrl.control import IdentityModel, make_controller
from umac_ctrl.control.bounds import (
    MatrixFigures,
    eq16_bound,
    eq16_coefficients,
    fixed_time_report,
    lyapunov_matrix,
    reaching_time,
    sliding_bound,
    sliding_time,
)

FT = (1.80, 1.90, 18.70, 6.40)
IFT = (3.00, 2.30, 56.69, 229.54)


def test_ftstsmc_lyapunov_eigenvalues():
    figs = MatrixFigures.of(lyapunov_matrix(*FT, b33="k1k3/k2"))
    assert [round(x, 3) for x in figs.eigenvalues[:2]] == [3.823, 8.352]
    assert round(figs.eigenvalues[2], 2) == 183.35
    assert figs.positive_definite


def test_lyapunov_matrix_entries_and_variants():
    k1, k2, k3, k4 = 1.0, 2.0, 3.0, 4.0
    b = lyapunov_matrix(k1, k2, k3, k4)
    np.testing.assert_array_equal(b, 0.5 * np.array([[9.0, 3.0, -1.0], [3.0, 17.0, -3.0],
                                                     [-1.0, -3.0, 1.5]]))
    assert lyapunov_matrix(k1, k2, k3, k4, b33="2")[2, 2] == 1.0
    with pytest.raises(ValueError, match="b33 must be one of"):
        lyapunov_matrix(*FT, b33="3")
    # A B that is not positive definite is reported as such (k1·k3 large against the diagonal).
    assert not MatrixFigures.of(np.array([[1.0, 2.0], [2.0, 1.0]])).positive_definite


def test_sliding_bound_and_worst_case():
    assert round(sliding_bound(0.66, 2.0), 2) == 3.94
    assert round(sliding_time(math.inf, 0.66, 2.0), 2) == 3.28
    assert round(sliding_bound(0.52, 1.01)) == 102


@pytest.mark.parametrize(("alpha", "beta"), [(0.66, 2.0), (0.52, 1.01), (0.5, 1.5), (0.9, 3.0)])
def test_worst_case_matches_closed_form(alpha, beta):
    # ∫₀^∞ dr/(r^α + r^β) = p·(π/κ)/sin(π/κ), p = 1/(1−α), κ = (β−α)/(1−α).
    p, kappa = 1 / (1 - alpha), (beta - alpha) / (1 - alpha)
    exact = p * (math.pi / kappa) / math.sin(math.pi / kappa)
    assert sliding_time(math.inf, alpha, beta) == pytest.approx(exact, rel=1e-9)
    assert sliding_time(-math.inf, alpha, beta) < sliding_bound(alpha, beta)


def test_sliding_time_matches_direct_quadrature_and_is_monotone():
    # Direct midpoint rule in the original variable, with the r^-α head integrated exactly.
    alpha, beta, e0 = 0.66, 2.0, 0.5
    cut = 1e-6
    r = np.linspace(cut, e0, 2_000_001)
    mid = 0.5 * (r[1:] + r[:-1])
    direct = np.sum(np.diff(r) / (mid**alpha + mid**beta)) + cut ** (1 - alpha) / (1 - alpha)
    assert sliding_time(e0, alpha, beta) == pytest.approx(direct, rel=1e-5)
    times = [sliding_time(x, alpha, beta) for x in (0.0, 1e-3, 0.1, 1.0, 10.0, 1e6)]
    assert times[0] == 0.0 and times == sorted(times)
    assert sliding_time(-0.5, alpha, beta) == sliding_time(0.5, alpha, beta)


def test_sliding_time_rejects_bad_exponents():
    with pytest.raises(ValueError, match=r"alpha must be in \(0, 1\)"):
        sliding_time(1.0, 1.2, 2.0)
    with pytest.raises(ValueError, match="beta must be > 1"):
        sliding_bound(0.5, 1.0)


def test_eq16_is_the_printed_formula():
    b = lyapunov_matrix(*FT)
    lo, hi = np.linalg.eigvalsh(b)[[0, -1]]
    t1, t2 = 0.7, 3.0
    expected = 6 * hi**2 / (lo ** (5 / 6) * t1**2) + 2 * hi / (lo**0.5 * t2)
    assert eq16_bound(b, t1, t2) == pytest.approx(expected, rel=1e-14)
    a, c = eq16_coefficients(b)
    assert eq16_bound(b, 1.0, 1.0) == pytest.approx(a + c, rel=1e-14)
    with pytest.raises(ValueError, match="must be finite and > 0"):
        eq16_bound(b, 0.0, 1.0)


def test_reaching_times_reproduce_control_md_and_stay_bounded_for_uniform():
    # docs/CONTROL.md: about 2.7 s (uniform) vs 9.3 s (paper) from s0 = 100, IFTSTSMC gains.
    assert reaching_time(100.0, *IFT, uniform=True) == pytest.approx(2.7, abs=0.1)
    assert reaching_time(100.0, *IFT) == pytest.approx(9.3, abs=0.1)
    # Fixed time: growing s0 by 100x adds little with the uniform law.
    assert reaching_time(1e4, *IFT, uniform=True) < 1.1 * reaching_time(100.0, *IFT, uniform=True)
    assert reaching_time(0.0, *FT) == 0.0
    assert reaching_time(1.0, *FT, t_max=0.01) is None


def test_report_groups_joints_and_says_what_applies():
    ctrl = make_controller("ftstsmc", 3, IdentityModel(3), 1e-3, k1=[1.8, 1.8, 2.0])
    rep = fixed_time_report("ftstsmc", ctrl.gains, 3, e0_grid=(0.1,), s0_grid=(1.0,),
                            lam_t1=1.0, lam_t2=1.0)
    assert [s["joints"] for s in rep["gain_sets"]] == [[0, 1], [2]]
    first = rep["gain_sets"][0]
    assert first["sliding"]["bound"] == pytest.approx(sliding_bound(0.66, 2.0))
    assert first["lyapunov"][0]["eq16"]["bound"] > 0
    one = make_controller("ftstsmc1", 3, IdentityModel(3), 1e-3)
    rep1 = fixed_time_report("ftstsmc1", one.gains, 3, s0_grid=(1.0,))
    assert rep1["gain_sets"][0]["sliding"] is None
    assert rep1["gain_sets"][0]["reaching"]["w_law"] == "uniform"
    assert any("asymptotic" in note for note in rep1["notes"])
    for name in ("pd", "ftsmc"):
        with pytest.raises(ValueError, match="no fixed-time bound exists"):
            fixed_time_report(name, {}, 3)
