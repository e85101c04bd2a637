"""The few functions the laws' formulas need, for floats (one joint) and for numpy arrays.

Each law writes its per-joint formula once, against an :class:`Ops`. The single-run hot path
passes ``SCALAR`` and floats, because per-joint scalar math is far cheaper than numpy on six
values; the batched controller passes ``ARRAY`` and (runs, n) arrays, where numpy pays.
``EXACT`` is for arrays that must give bit for bit what ``SCALAR`` gives value by value (replay
of a whole log at once): numpy's arithmetic, sqrt, copysign and maximum are correctly rounded
like Python's, but its pow, exp, sin and cos may differ from libm's in the last bit, so
``EXACT`` calls libm's for each element (``umac_ctrl.libm``, which the formulas outside ``Ops``
use too). ``abs`` and arithmetic work on both kinds as they are.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from umac_ctrl.libm import libm_pow


def sign(x: float) -> float:
    """sign(x) with sign(0) = 0 (and NaN for NaN), as np.sign does for arrays."""
    if x != x:  # NaN must not pass as 0
        return x
    return float((x > 0.0) - (x < 0.0))


@dataclass(frozen=True, slots=True)
class Ops:
    """copysign(x, y), maximum(x, y), sqrt(x), sign(x) with sign(0) = 0, pow(x, y) = x ** y."""

    copysign: Callable
    maximum: Callable
    sqrt: Callable
    sign: Callable
    pow: Callable


SCALAR = Ops(math.copysign, max, math.sqrt, sign, operator.pow)
ARRAY = Ops(np.copysign, np.maximum, np.sqrt, np.sign, np.power)
EXACT = Ops(np.copysign, np.maximum, np.sqrt, np.sign, libm_pow)
