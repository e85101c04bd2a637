"""Fixed-time figures of a gain set (paper Lemma 1, eqs. (13)–(16); docs/CONTROL.md).

Computable from the gains alone: the Lyapunov matrix B in its two printed variants, the
sliding-phase settling time T_s(e₀) = ∫₀^|e₀| dr / (r^α + r^β) with its bound and worst case,
eq. (16) as a function of the unknown λ_min(T1), λ_min(T2), and the measured reaching time of
the disturbance-free super-twisting dynamics of s. numpy only (no scipy).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from umac_ctrl.control.gains import RULES
from umac_ctrl.control.registry import CONTROLLERS
from umac_ctrl.control.supertwist import super_twisting

#: The two printings of B₃₃: eq. (13) (Theorem 1) and eq. (19) (Theorem 2).
B33_VARIANTS = ("k1k3/k2", "2")

# Composite Gauss–Legendre rule: 8 nodes on each of PANELS equal panels.
_GL_X, _GL_W = np.polynomial.legendre.leggauss(8)
PANELS = 400

#: Reaching-time simulation: RK4 step (s) and the ball |s|, |w| ≤ threshold that counts as
#: reached (1e-3 reproduces docs/CONTROL.md's 2.7 s / 9.3 s from s₀ = 100, IFTSTSMC gains).
REACH_STEP = 1e-4
REACH_THRESHOLD = 1e-3


def lyapunov_matrix(k1: float, k2: float, k3: float, k4: float, b33: str = "k1k3/k2") -> np.ndarray:
    """B of eq. (13): ½·[[4k2 + k1², k1k3, −k1], [k1k3, 2k4 + k3², −k3], [−k1, −k3, B₃₃]]."""
    if b33 not in B33_VARIANTS:
        raise ValueError(f"b33 must be one of {', '.join(B33_VARIANTS)}, got {b33!r}")
    corner = k1 * k3 / k2 if b33 == "k1k3/k2" else 2.0
    return 0.5 * np.array([[4.0 * k2 + k1 * k1, k1 * k3, -k1],
                           [k1 * k3, 2.0 * k4 + k3 * k3, -k3],
                           [-k1, -k3, corner]])


@dataclass(frozen=True)
class MatrixFigures:
    """Eigenvalues (ascending) of a symmetric matrix and whether it is positive definite."""

    eigenvalues: tuple[float, ...]
    positive_definite: bool

    @classmethod
    def of(cls, b: np.ndarray) -> MatrixFigures:
        """Figures of the symmetric matrix ``b``."""
        lam = np.linalg.eigvalsh(b)
        return cls(tuple(float(x) for x in lam), bool(lam[0] > 0.0))


def _gauss_legendre(f, a: float, b: float) -> float:
    """∫_a^b f over PANELS panels (f takes and returns arrays)."""
    if b <= a:
        return 0.0
    edges = np.linspace(a, b, PANELS + 1)
    half = 0.5 * np.diff(edges)
    mid = 0.5 * (edges[:-1] + edges[1:])
    x = mid[:, None] + half[:, None] * _GL_X
    return float(np.sum(half[:, None] * _GL_W * f(x)))


def _check_exponents(alpha: float, beta: float) -> None:
    """α and β under the rules the fixed-time surface's PARAMS give them (FTSTSMC's, which
    IFTSTSMC shares)."""
    for name, x in (("alpha", alpha), ("beta", beta)):
        rule = RULES[CONTROLLERS["ftstsmc"].PARAMS[name].rule]
        if not rule.holds(x):
            raise ValueError(f"{name} must be {rule.text}, got {x!r}")


def sliding_time(e0: float, alpha: float, beta: float) -> float:
    """T_s(e₀) = ∫₀^|e₀| dr / (r^α + r^β): time for the sliding dynamics ė = −sig^α − sig^β.

    e₀ may be ±inf (the worst case). The integral is split at r = 1 and each part is mapped
    onto [0, 1] so that its integrand is bounded and smooth: r = x^p with p = 1/(1−α) below 1,
    r = y^(−q) with q = 1/(β−1) above, giving ∫ p / (1 + x^{p(β−α)}) and ∫ q / (1 + y^{q(β−α)}).
    """
    _check_exponents(alpha, beta)
    r0 = abs(float(e0))
    if math.isnan(r0):
        raise ValueError("e0 must not be NaN")
    p, q = 1.0 / (1.0 - alpha), 1.0 / (beta - 1.0)
    gap = beta - alpha
    head = _gauss_legendre(lambda x: p / (1.0 + x ** (p * gap)), 0.0, min(r0, 1.0) ** (1.0 - alpha))
    if r0 <= 1.0:
        return head
    y0 = 0.0 if math.isinf(r0) else r0 ** (1.0 - beta)
    return head + _gauss_legendre(lambda y: q / (1.0 + y ** (q * gap)), y0, 1.0)


def sliding_bound(alpha: float, beta: float) -> float:
    """The initial-condition-free bound 1/(1−α) + 1/(β−1) ≥ T_s(e₀) for every e₀."""
    _check_exponents(alpha, beta)
    return 1.0 / (1.0 - alpha) + 1.0 / (beta - 1.0)


def eq16_coefficients(b: np.ndarray) -> tuple[float, float]:
    """(a, c) with eq. (16) read as T ≤ a / λ_min(T1)² + c / λ_min(T2).

    a = 6·λ_max(B)² / λ_min(B)^{5/6}, c = 2·λ_max(B) / λ_min(B)^{1/2}; B must be positive definite.
    """
    lam = np.linalg.eigvalsh(b)
    lo, hi = float(lam[0]), float(lam[-1])
    if lo <= 0.0:
        raise ValueError("eq. (16) needs a positive definite B")
    return 6.0 * hi * hi / lo ** (5.0 / 6.0), 2.0 * hi / math.sqrt(lo)


def eq16_bound(b: np.ndarray, lam_t1: float, lam_t2: float) -> float:
    """Eq. (16) for assumed λ_min(T1), λ_min(T2) > 0."""
    if not (lam_t1 > 0.0 and lam_t2 > 0.0 and math.isfinite(lam_t1) and math.isfinite(lam_t2)):
        raise ValueError(f"lambda_min(T1), lambda_min(T2) must be finite and > 0, "
                         f"got {lam_t1!r}, {lam_t2!r}")
    a, c = eq16_coefficients(b)
    return a / (lam_t1 * lam_t1) + c / lam_t2


def reaching_time(s0: float, k1: float, k2: float, k3: float, k4: float, *,
                  uniform: bool = False, h: float = REACH_STEP,
                  threshold: float = REACH_THRESHOLD,
                  t_max: float = 120.0) -> float | None:
    """Measured reaching time of ṡ = −k1·sig^½(s) − k3·sig^{3/2}(s) + w, w(0) = 0, ẇ per w_law.

    Classical RK4 with the fixed step ``h``; the result is the first time at which both |s| and
    |w| are ≤ ``threshold`` (the state is then at the origin of the (s, w) plane to within the
    threshold), or None if that does not happen by ``t_max``. The threshold must stay above
    the chattering the fixed step leaves with the uniform law's sign(s) (about k2·h in w).
    """
    if not (h > 0.0 and threshold > 0.0 and t_max > 0.0):
        raise ValueError("h, threshold and t_max must be > 0")

    def rate(s: float, w: float) -> tuple[float, float]:
        half, three_half, wdot = super_twisting(s, k2, k4, uniform)
        return -k1 * half - k3 * three_half + w, wdot

    s, w = float(s0), 0.0
    steps = math.ceil(t_max / h)
    for k in range(steps + 1):
        if abs(s) <= threshold and abs(w) <= threshold:
            return k * h
        a1, b1 = rate(s, w)
        a2, b2 = rate(s + 0.5 * h * a1, w + 0.5 * h * b1)
        a3, b3 = rate(s + 0.5 * h * a2, w + 0.5 * h * b2)
        a4, b4 = rate(s + h * a3, w + h * b3)
        s += h / 6.0 * (a1 + 2.0 * a2 + 2.0 * a3 + a4)
        w += h / 6.0 * (b1 + 2.0 * b2 + 2.0 * b3 + b4)
    return None


#: Grids of the report: initial errors e₀ (joint units) and initial sliding variables s₀.
E0_GRID = (1e-3, 1e-2, 0.1, 1.0, 10.0, 100.0)
S0_GRID = (0.01, 0.1, 1.0, 10.0, 100.0, 1000.0)

#: The gains the figures read, by their PARAMS names: the super-twisting gains and the
#: surface's, c (linear) or α, β (fixed-time); each law's are those of these it declares.
ANALYSIS_GAINS = ("c", "k1", "k2", "k3", "k4", "alpha", "beta")

#: The laws the fixed-time analysis applies to, and why the others are left out.
APPLIES = ("ftstsmc", "iftstsmc", "ftstsmc1")
NOT_APPLICABLE = {
    "ftsmc": "ftsmc is a finite-time law (its convergence time grows with the initial error); "
             "no fixed-time bound exists",
    "pd": "pd is linear and converges exponentially; no fixed-time bound exists",
}

_NOTES = {
    "ftstsmc": [],
    "iftstsmc": ["reaching figures assume a perfect RBF estimate (W̃ᵀh = 0) and no "
                 "disturbance; eq. (22) further divides by the unknown φ̄ ∈ (0, 1)"],
    "ftstsmc1": ["sliding phase: the linear surface s = ė + c·e gives e(t) = e₀·exp(−c·t), "
                 "asymptotic, not fixed-time (Remark 3); only the reaching phase is fixed-time",
                 "reaching uses the uniform law ẇ = −k2·sign(s) − k4·sig²(s) of FTSTSMC-1"],
}


def _per_joint(gains: dict, key: str, n: int) -> list:
    value = gains[key]
    return list(value) if isinstance(value, list | tuple) else [value] * n


def fixed_time_report(name: str, gains: dict, n: int, *, e0_grid=E0_GRID, s0_grid=S0_GRID,
                      lam_t1: float | None = None, lam_t2: float | None = None) -> dict:
    """Every fixed-time figure of controller ``name`` for its resolved ``gains`` (``ctrl.gains``).

    Joints with identical relevant gains share one entry of ``"gain_sets"``. Raises ValueError
    for a law the analysis does not apply to (pd, ftsmc), saying why.
    """
    if name in NOT_APPLICABLE:
        raise ValueError(f"fixed-time bounds apply to {', '.join(APPLIES)} only: "
                         f"{NOT_APPLICABLE[name]}")
    if name not in APPLIES:
        raise ValueError(f"unknown controller {name!r}; bounds apply to {', '.join(APPLIES)}")
    keys = tuple(k for k in ANALYSIS_GAINS if k in CONTROLLERS[name].PARAMS)
    columns = [_per_joint(gains, k, n) for k in keys]
    groups: dict[tuple, list[int]] = {}
    for j, row in enumerate(zip(*columns, strict=True)):
        groups.setdefault(row, []).append(j)
    uniform = name == "ftstsmc1" or gains.get("w_law") == "uniform"
    sets = []
    for row, joints in groups.items():
        g = dict(zip(keys, row, strict=True))
        entry: dict = {"joints": joints, "gains": g, "lyapunov": []}
        for variant in B33_VARIANTS:
            b = lyapunov_matrix(g["k1"], g["k2"], g["k3"], g["k4"], variant)
            figs = MatrixFigures.of(b)
            lyap: dict = {"b33": variant, "matrix": b.tolist(),
                          "eigenvalues": list(figs.eigenvalues),
                          "positive_definite": figs.positive_definite}
            if figs.positive_definite:
                a, c = eq16_coefficients(b)
                lyap["eq16"] = {"a": a, "c": c}
                if lam_t1 is not None and lam_t2 is not None:
                    lyap["eq16"]["bound"] = eq16_bound(b, lam_t1, lam_t2)
            entry["lyapunov"].append(lyap)
        if "alpha" not in g:  # a linear surface: asymptotic sliding, no fixed-time figures
            entry["sliding"] = None
        else:
            al, be = g["alpha"], g["beta"]
            entry["sliding"] = {
                "bound": sliding_bound(al, be),
                "worst_case": sliding_time(math.inf, al, be),
                "settling": [{"e0": e0, "time": sliding_time(e0, al, be)} for e0 in e0_grid],
            }
        entry["reaching"] = {
            "w_law": "uniform" if uniform else "paper",
            "threshold": REACH_THRESHOLD, "step": REACH_STEP,
            "times": [{"s0": s0, "time": reaching_time(s0, g["k1"], g["k2"], g["k3"], g["k4"],
                                                       uniform=uniform)} for s0 in s0_grid],
        }
        sets.append(entry)
    return {"controller": name, "gain_sets": sets, "notes": _NOTES[name]}
