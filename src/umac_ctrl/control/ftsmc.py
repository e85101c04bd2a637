"""FTSMC: the classical finite-time sliding-mode baseline (memoryless)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.base import Controller
from umac_ctrl.control.elementwise import ARRAY, EXACT, SCALAR, Ops
from umac_ctrl.control.model import DynamicsModel


def ftsmc_joint(e, de, ddq, lam, gamma, eta, ks, eps, ops: Ops) -> tuple:
    """(v, s, a_eq) of one joint (floats) or of many (arrays); sig^γ(0) = 0 as γ > 0."""
    ae = abs(e)
    s = de + lam * ops.copysign(ops.pow(ae, gamma), e)
    a_eq = lam * gamma * ops.pow(ops.maximum(ae, eps), gamma - 1.0) * de
    return -ddq + a_eq + eta * ops.sign(s) + ks * s, s, a_eq


class Ftsmc(Controller):
    """s = ė + λ·sig^γ(e); v = −q̈_d + λγ·|e|_ε^(γ−1)·ė + η·sign(s) + k_s·s."""

    name = "ftsmc"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "lam": g.vector(1.0, "positive", "surface gain λ"),
        "gamma": g.vector(0.66, "unit", "surface exponent γ"),
        "eta": g.vector(2.0, "nonnegative", "switching gain η"),
        "ks": g.vector(10.0, "positive", "proportional reaching gain k_s"),
        "eps": g.vector(1e-4, "positive", "floor ε of |e| (joint units)"),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        p = self._g
        self._set_rows(list(zip(p["lam"], p["gamma"], p["eta"], p["ks"], p["eps"], strict=True)))

    def _law(self, q, dq, e, de, ddq):
        v, s_k, a_k = [], [], []
        for ei, dei, ddi, row in zip(e, de, ddq, self._rows, strict=True):
            vi, s, a_eq = ftsmc_joint(ei, dei, ddi, *row, SCALAR)
            v.append(vi)
            s_k.append(s)
            a_k.append(a_eq)
        self.terms.s[:] = s_k
        self.terms.a_eq[:] = a_k
        return v

    def batch_law(self, state, q, dq, e, de, ddq):
        return ftsmc_joint(e, de, ddq, *state["cols"], ARRAY)[0]

    def _sequence_law(self, q, dq, e, de, ddq):
        v, s, a_eq = ftsmc_joint(e, de, ddq, *self._cols, EXACT)
        return v, {"s": s, "a_eq": a_eq}
