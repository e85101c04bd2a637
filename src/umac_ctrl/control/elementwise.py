"""The few functions the laws' formulas need, for floats (one joint) and for numpy arrays.

Each law writes its per-joint formula once, against an :class:`Ops`. The single-run hot path
passes ``SCALAR`` and floats, because per-joint scalar math is far cheaper than numpy on six
values; the batched controller passes ``ARRAY`` and (runs, n) arrays, where numpy pays.
``abs``, ``**`` and arithmetic work on both kinds as they are.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def sign(x: float) -> float:
    """sign(x) with sign(0) = 0 (and NaN for NaN), as np.sign does for arrays."""
    if x != x:  # NaN must not pass as 0
        return x
    return float((x > 0.0) - (x < 0.0))


@dataclass(frozen=True, slots=True)
class Ops:
    """copysign(x, y), maximum(x, y), sqrt(x) and sign(x) with sign(0) = 0, sign(NaN) = NaN."""

    copysign: Callable
    maximum: Callable
    sqrt: Callable
    sign: Callable


SCALAR = Ops(math.copysign, max, math.sqrt, sign)
ARRAY = Ops(np.copysign, np.maximum, np.sqrt, np.sign)
