"""FTSTSMC-1: linear surface, fixed-time super-twisting reaching law (the paper's ref. [33])."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.elementwise import ARRAY, EXACT, SCALAR, Ops
from umac_ctrl.control.model import DynamicsModel
from umac_ctrl.control.supertwist import TwistingController, super_twisting


def ftstsmc1_joint(e, de, ddq, c, k1, k2, k3, k4, ops: Ops) -> tuple:
    """(v + w, s, a_eq, ẇ) of one joint (floats) or of many (arrays); w enters v last."""
    s = de + c * e
    a_eq = c * de
    half, three_half, wdot = super_twisting(s, k2, k4, True, ops)
    return -ddq + a_eq + k1 * half + k3 * three_half, s, a_eq, wdot


class Ftstsmc1(TwistingController):
    """s = ė + c·e; v = −q̈_d + c·ė + k1·sig^½(s) + k3·sig^{3/2}(s) − w;
    ẇ = −k2·sign(s) − k4·sig²(s).

    The ``a_eq`` term holds c·ė.
    """

    name = "ftstsmc1"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "c": g.vector(5.0, "positive", "linear surface slope c (1/s)"),
        "k1": g.vector(1.80, "positive", "super-twisting gain k1"),
        "k2": g.vector(1.90, "positive", "super-twisting gain k2"),
        "k3": g.vector(18.70, "positive", "super-twisting gain k3"),
        "k4": g.vector(6.40, "positive", "super-twisting gain k4"),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        p = self._g
        self._set_rows(list(zip(p["c"], p["k1"], p["k2"], p["k3"], p["k4"], strict=True)))

    def _law(self, q, dq, e, de, ddq):
        dt = self.dt
        v, s_k, a_k, w_next = [], [], [], []
        for ei, dei, ddi, wi, row in zip(e, de, ddq, self._w, self._rows, strict=True):
            x, s, a_eq, wdot = ftstsmc1_joint(ei, dei, ddi, *row, SCALAR)
            v.append(x - wi)
            s_k.append(s)
            a_k.append(a_eq)
            w_next.append(wi + dt * wdot)
        self._advance(s_k, a_k, w_next)
        return v

    def batch_law(self, state, q, dq, e, de, ddq):
        x, _, _, wdot = ftstsmc1_joint(e, de, ddq, *state["cols"], ARRAY)
        v = x - state["w"]
        state["w"] = state["w"] + self.dt * wdot
        return v

    def _sequence_law(self, q, dq, e, de, ddq):
        x, s, a_eq, wdot = ftstsmc1_joint(e, de, ddq, *self._cols, EXACT)
        w = self._w_sequence(wdot)
        return x - w, {"s": s, "a_eq": a_eq, "w": w}
