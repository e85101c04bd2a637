"""Building blocks of the super-twisting laws (docs/CONTROL.md): one joint's floats or arrays.

Each function takes an :class:`~umac_ctrl.control.elementwise.Ops`: ``SCALAR`` (the default)
for floats, ``ARRAY`` for numpy arrays of any matching shape.
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

import numpy as np

from umac_ctrl.control.base import Controller
from umac_ctrl.control.elementwise import SCALAR, Ops
from umac_ctrl.control.model import DynamicsModel


def fixed_time_surface(e: Any, de: Any, alpha: Any, beta: Any, eps: Any,
                       ops: Ops = SCALAR) -> tuple[Any, Any]:
    """(s, a_eq) of paper eq. (7)/(8).

    s = ė + sig^α(e) + sig^β(e);  a_eq = α·|e|_ε^(α−1)·ė + β·|e|^(β−1)·ė with |e|_ε = max(|e|, ε)
    (β > 1, so the second power needs no clamp).
    """
    copysign, pow_ = ops.copysign, ops.pow  # once: this runs six times a control step
    ae = abs(e)
    # Summed in the order written, like an independent evaluation of the formula would.
    # copysign at e = 0 is harmless: both powers are 0 there for α, β > 0.
    s = de + copysign(pow_(ae, alpha), e) + copysign(pow_(ae, beta), e)
    a_eq = alpha * pow_(ops.maximum(ae, eps), alpha - 1.0) * de + beta * pow_(ae, beta - 1.0) * de
    return s, a_eq


def super_twisting(s: Any, k2: Any, k4: Any, uniform: bool,
                   ops: Ops = SCALAR) -> tuple[Any, Any, Any]:
    """(sig^½(s), sig^{3/2}(s), ẇ) with the negative-feedback ẇ of docs/CONTROL.md.

    ẇ = −k2·sig^½(s) − k4·sig^{3/2}(s) (paper), or −k2·sign(s) − k4·sig²(s) (uniform).
    """
    copysign = ops.copysign
    a = abs(s)
    r = ops.sqrt(a)
    half = copysign(r, s)
    three_half = copysign(a * r, s)
    wdot = (-k2 * ops.sign(s) - k4 * (s * a) if uniform
            else -k2 * half - k4 * three_half)
    return half, three_half, wdot


class TwistingController(Controller):
    """A law with the super-twisting integral state w (one value per joint)."""

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        self._w = [0.0] * self.n

    def reset(self) -> None:
        """w = 0 and zero terms."""
        super().reset()
        self._w = [0.0] * self.n

    def state(self) -> dict[str, np.ndarray]:
        """{"w": (n,)}."""
        return {"w": np.array(self._w)}

    def load_state(self, snap: Mapping[str, np.ndarray]) -> None:
        """Restore {"w": (n,)}."""
        self._expect_keys(snap, ("w",))
        self._w = self._state_array(snap, "w", (self.n,)).tolist()

    def batch_state(self, runs: int) -> dict[str, Any]:
        """{"cols": the tiled constants, "w": zeros (runs, n)}."""
        return {**super().batch_state(runs), "w": np.zeros((runs, self.n))}

    def _w_sequence(self, wdot: np.ndarray) -> np.ndarray:
        """w before each of K steps with rates ẇ (K, n): the forward-Euler sums, in order."""
        terms = np.empty_like(wdot)
        terms[0] = self._w
        np.multiply(self.dt, wdot[:-1], out=terms[1:])
        return np.add.accumulate(terms, axis=0)

    def _advance(self, s: list[float], a_eq: list[float], w_next: list[float]) -> None:
        """Publish this step's terms (w as it was before the step), then take the Euler step."""
        t = self.terms
        t.s[:] = s
        t.a_eq[:] = a_eq
        t.w[:] = self._w
        self._w = w_next
