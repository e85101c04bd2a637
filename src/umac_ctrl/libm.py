"""numpy arrays through libm, element by element: bit for bit what Python's floats give.

numpy's arithmetic, sqrt, copysign and maximum are correctly rounded like Python's, but its
pow, exp, sin and cos may differ from libm's in the last bit (they are vectorised, and differ
between CPUs). Where an array must equal what the float code gives value by value (a replay
of a whole log at once, the nominal model evaluated for a recorded sequence), these are used.
Shared by the control laws and the mechanism model, so it belongs to neither.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable

import numpy as np


def each(fn: Callable, *args: np.ndarray) -> np.ndarray:
    """fn (a float function) applied to every element of the broadcast arguments."""
    parts = np.broadcast_arrays(*args)
    flat = [np.ravel(p).tolist() for p in parts]
    return np.fromiter(map(fn, *flat), float, len(flat[0])).reshape(parts[0].shape)


def libm_pow(x: np.ndarray, y: np.ndarray) -> np.ndarray:
    """x ** y element by element with Python's float power (libm's pow)."""
    return each(operator.pow, x, y)


def libm_exp(x: np.ndarray) -> np.ndarray:
    """math.exp of every element."""
    return each(math.exp, x)


def libm_sin(x: np.ndarray) -> np.ndarray:
    """math.sin of every element."""
    return each(math.sin, x)


def libm_cos(x: np.ndarray) -> np.ndarray:
    """math.cos of every element."""
    return each(math.cos, x)
