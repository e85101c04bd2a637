"""PD: computed-torque PD, the baseline an engineer would try first (memoryless, no terms)."""

from __future__ import annotations

from typing import ClassVar

from umac_ctrl.control import gains as g
from umac_ctrl.control.base import Controller


class Pd(Controller):
    """v = −q̈_d + K_d·ė + K_p·e."""

    name = "pd"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "kp": g.vector(100.0, "positive"),
        "kd": g.vector(20.0, "positive"),
    }

    def _law(self, q, dq, e, de, ddq):
        return [-ddi + kd * dei + kp * ei
                for ei, dei, ddi, kp, kd in zip(e, de, ddq, self._g["kp"], self._g["kd"],
                                                strict=True)]
