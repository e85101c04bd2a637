"""FTSMC: the classical finite-time sliding-mode baseline (memoryless)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.base import Controller
from umac_ctrl.control.model import DynamicsModel
from umac_ctrl.control.sig import sig, sign


class Ftsmc(Controller):
    """s = ė + λ·sig^γ(e); v = −q̈_d + λγ·|e|_ε^(γ−1)·ė + η·sign(s) + k_s·s."""

    name = "ftsmc"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "lam": g.vector(1.0, "positive"),
        "gamma": g.vector(0.66, "unit"),
        "eta": g.vector(2.0, "nonnegative"),
        "ks": g.vector(10.0, "positive"),
        "eps": g.vector(1e-4, "positive"),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        p = self._g
        self._rows = list(zip(p["lam"], p["gamma"], p["eta"], p["ks"], p["eps"], strict=True))

    def _law(self, q, dq, e, de, ddq):
        v, s_k, a_k = [], [], []
        for ei, dei, ddi, (lam, gam, eta, ks, ep) in zip(e, de, ddq, self._rows, strict=True):
            s = dei + lam * sig(ei, gam)
            a_eq = lam * gam * max(abs(ei), ep) ** (gam - 1.0) * dei
            v.append(-ddi + a_eq + eta * sign(s) + ks * s)
            s_k.append(s)
            a_k.append(a_eq)
        self.terms.s[:] = s_k
        self.terms.a_eq[:] = a_k
        return v
