"""PD: computed-torque PD, the baseline an engineer would try first (memoryless, no terms)."""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any, ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.base import Controller
from umac_ctrl.control.model import DynamicsModel


def pd_joint(e, de, ddq, kp, kd):
    """v of one joint (floats) or of many (arrays)."""
    return -ddq + kd * de + kp * e


class Pd(Controller):
    """v = −q̈_d + K_d·ė + K_p·e."""

    name = "pd"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "kp": g.vector(100.0, "positive", "proportional gain K_p (1/s²)"),
        "kd": g.vector(20.0, "positive", "derivative gain K_d (1/s)"),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        self._set_rows(list(zip(self._g["kp"], self._g["kd"], strict=True)))

    def _law(self, q, dq, e, de, ddq):
        return [pd_joint(ei, dei, ddi, kp, kd)
                for ei, dei, ddi, (kp, kd) in zip(e, de, ddq, self._rows, strict=True)]

    def batch_law(self, state, q, dq, e, de, ddq):
        return pd_joint(e, de, ddq, *state["cols"])

    def _sequence_law(self, q, dq, e, de, ddq):
        return pd_joint(e, de, ddq, *self._cols), {}
