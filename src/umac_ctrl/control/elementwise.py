"""The few functions the laws' formulas need, for floats (one joint) and for numpy arrays.

Each law writes its per-joint formula once, against an :class:`Ops`. The single-run hot path
passes ``SCALAR`` and floats, because per-joint scalar math is far cheaper than numpy on six
values; the batched controller passes ``ARRAY`` and (runs, n) arrays, where numpy pays.
``EXACT`` is for arrays that must give bit for bit what ``SCALAR`` gives value by value (replay
of a whole log at once): numpy's arithmetic, sqrt, copysign and maximum are correctly rounded
like Python's, but its pow, exp, sin and cos may differ from libm's in the last bit, so
``EXACT`` calls libm's for each element (and ``libm_exp``, ``libm_sin``, ``libm_cos`` do so for
the formulas outside ``Ops``). ``abs`` and arithmetic work on both kinds as they are.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np


def sign(x: float) -> float:
    """sign(x) with sign(0) = 0 (and NaN for NaN), as np.sign does for arrays."""
    if x != x:  # NaN must not pass as 0
        return x
    return float((x > 0.0) - (x < 0.0))


def _each(fn: Callable, *args: np.ndarray) -> np.ndarray:
    """fn (a float function) applied to every element of the broadcast arguments."""
    parts = np.broadcast_arrays(*args)
    flat = [np.ravel(p).tolist() for p in parts]
    return np.fromiter(map(fn, *flat), float, len(flat[0])).reshape(parts[0].shape)


def libm_pow(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x ** y element by element with Python's float power (libm's pow)."""
    return _each(operator.pow, x, y)


def libm_exp(x: np.ndarray) -> np.ndarray:
    """math.exp of every element."""
    return _each(math.exp, x)


def libm_sin(x: np.ndarray) -> np.ndarray:
    """math.sin of every element."""
    return _each(math.sin, x)


def libm_cos(x: np.ndarray) -> np.ndarray:
    """math.cos of every element."""
    return _each(math.cos, x)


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
