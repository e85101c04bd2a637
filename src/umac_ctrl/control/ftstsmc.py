"""FTSTSMC: fixed-time super-twisting SMC, paper eqs. (7), (11), (12), signs: docs/CONTROL.md."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.elementwise import ARRAY, EXACT, SCALAR, Ops
from umac_ctrl.control.model import DynamicsModel
from umac_ctrl.control.supertwist import TwistingController, fixed_time_surface, super_twisting

W_LAWS = ("paper", "uniform")
W_LAW_DOC = "form of ẇ: sig^½, sig^{3/2} (paper) or sign, sig² (uniform)"


def ftstsmc_joint(e, de, ddq, k1, k2, k3, k4, rho, alpha, beta, eps, uniform: bool,
                  ops: Ops) -> tuple:
    """(v + w, s, a_eq, ẇ) of one joint (floats) or of many (arrays).

    The state w enters v last (v = returned − w), so that a whole sequence of steps can be
    taken at once once w is known.
    """
    s, a_eq = fixed_time_surface(e, de, alpha, beta, eps, ops)
    half, three_half, wdot = super_twisting(s, k2, k4, uniform, ops)
    return -ddq + a_eq + rho * ops.sign(s) + k1 * half + k3 * three_half, s, a_eq, wdot


class Ftstsmc(TwistingController):
    """s = ė + sig^α(e) + sig^β(e); τ = bias − M̂·v with
    v = −q̈_d + a_eq + ρ·sign(s) + k1·sig^½(s) + k3·sig^{3/2}(s) − w.
    """

    name = "ftstsmc"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "k1": g.vector(1.80, "positive", "super-twisting gain k1"),
        "k2": g.vector(1.90, "positive", "super-twisting gain k2"),
        "k3": g.vector(18.70, "positive", "super-twisting gain k3"),
        "k4": g.vector(6.40, "positive", "super-twisting gain k4"),
        "rho": g.vector(2.00, "nonnegative", "switching gain ρ"),
        "alpha": g.vector(0.66, "unit", "surface exponent α"),
        "beta": g.vector(2.00, "above_one", "surface exponent β"),
        "eps": g.vector(1e-4, "positive", "floor ε of |e| (joint units)"),
        "w_law": g.choice("paper", W_LAWS, W_LAW_DOC),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        p = self._g
        self._uniform = p["w_law"] == "uniform"
        # One tuple of gains per joint, so the hot loop unpacks instead of indexing.
        self._set_rows(list(zip(p["k1"], p["k2"], p["k3"], p["k4"], p["rho"], p["alpha"],
                                p["beta"], p["eps"], strict=True)))

    def _law(self, q, dq, e, de, ddq):
        dt, uniform = self.dt, self._uniform
        v, s_k, a_k, w_next = [], [], [], []
        for ei, dei, ddi, wi, row in zip(e, de, ddq, self._w, self._rows, strict=True):
            x, s, a_eq, wdot = ftstsmc_joint(ei, dei, ddi, *row, uniform, SCALAR)
            v.append(x - wi)
            s_k.append(s)
            a_k.append(a_eq)
            w_next.append(wi + dt * wdot)
        self._advance(s_k, a_k, w_next)
        return v

    def batch_law(self, state, q, dq, e, de, ddq):
        x, _, _, wdot = ftstsmc_joint(e, de, ddq, *state["cols"], self._uniform, ARRAY)
        v = x - state["w"]
        state["w"] = state["w"] + self.dt * wdot
        return v

    def _sequence_law(self, q, dq, e, de, ddq):
        x, s, a_eq, wdot = ftstsmc_joint(e, de, ddq, *self._cols, self._uniform, EXACT)
        w = self._w_sequence(wdot)
        return x - w, {"s": s, "a_eq": a_eq, "w": w}
