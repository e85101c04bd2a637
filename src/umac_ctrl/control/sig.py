"""The signed power sig^a(x) = |x|^a·sign(x) with sign(0) = 0 (CONTROL.md notation)."""

from __future__ import annotations

import math


def sign(x: float) -> float:
    """sign(x) with sign(0) = 0 (and NaN for NaN)."""
    if x != x:  # NaN must not pass as 0
        return x
    return float((x > 0.0) - (x < 0.0))


def sig(x: float, a: float) -> float:
    """sig^a(x) = |x|^a·sign(x); sig^0 = sign, so sig(0, a) = 0 for every a ≥ 0."""
    if x == 0.0:  # also keeps 0**0 = 1 from leaking into sig^0(0)
        return 0.0
    return math.copysign(abs(x) ** a, x)
