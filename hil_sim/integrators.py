"""Fixed-step explicit integrators, separate from the models they integrate.

States are lists whose items are floats (one run) or numpy arrays (a batch of runs), so the
same step serves both; list arithmetic on 12 floats is cheaper than numpy on tiny arrays.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass

Rhs = Callable[[float, Sequence], list]

#: Fraction of a method's real-axis stability limit that a step may use.
STABILITY_MARGIN = 0.7


def rk4_step(f: Rhs, t: float, x: Sequence, h: float) -> list:
    """One classical Runge–Kutta step of ẋ = f(t, x) from (t, x) over h."""
    h2 = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1, strict=True)])
    k3 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k2, strict=True)])
    k4 = f(t + h, [xi + h * ki for xi, ki in zip(x, k3, strict=True)])
    h6 = h / 6.0
    return [
        xi + h6 * (a + 2.0 * (b + c) + d) for xi, a, b, c, d in zip(x, k1, k2, k3, k4, strict=True)
    ]


def midpoint_step(f: Rhs, t: float, x: Sequence, h: float) -> list:
    """One explicit midpoint (second-order Runge–Kutta) step: half the cost of RK4."""
    h2 = 0.5 * h
    k1 = f(t, x)
    k2 = f(t + h2, [xi + h2 * ki for xi, ki in zip(x, k1, strict=True)])
    return [xi + h * ki for xi, ki in zip(x, k2, strict=True)]


@dataclass(frozen=True)
class Method:
    """An integration scheme and where its stability region ends on the negative real axis."""

    step: Callable[[Rhs, float, Sequence, float], list]
    real_limit: float

    def max_step(self, rate: float) -> float:
        """The largest step for a mode decaying at ``rate`` (1/s); inf for rate 0."""
        return STABILITY_MARGIN * self.real_limit / rate if rate > 0.0 else float("inf")


METHODS = {"rk4": Method(rk4_step, 2.785), "midpoint": Method(midpoint_step, 2.0)}

#: The scheme the emulated plant is stepped with, by ``simulate`` at the controller period and
#: by the emulator at its servo tick: halving a 1-ms step changes the tracking metrics by far
#: less than 1 % (tests/simulate/test_step_halving.py), at half the cost of RK4.
PLANT_METHOD = "midpoint"


def substeps(h: float, max_step: float) -> int:
    """How many equal substeps split h so that none exceeds max_step."""
    n = int(h / max_step)
    return n + 1 if n * max_step < h else max(n, 1)
