"""Gain specifications and their validation: every law declares its parameters once here.

A parameter is a per-joint number (scalar or (n,) array, checked against a rule), a choice
among strings, a flag, or a matrix. Every problem raises ValueError naming the controller,
the parameter and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np

# rule name -> (predicate, what the value must be)
RULES: dict[str, tuple[Callable[[float], bool], str]] = {
    "finite": (lambda x: True, "finite"),
    "positive": (lambda x: x > 0.0, "> 0"),
    "nonnegative": (lambda x: x >= 0.0, ">= 0"),
    "unit": (lambda x: 0.0 < x < 1.0, "in (0, 1)"),
    "above_one": (lambda x: x > 1.0, "> 1"),
}


@dataclass(frozen=True)
class Param:
    """One parameter: ``kind`` is vector | choice | flag | matrix.

    ``rule`` is a RULES key for vectors and the tuple of allowed strings for choices.
    Matrix shapes depend on other parameters, so their controller checks them
    (with :func:`as_matrix`).
    """

    kind: str
    default: Any
    rule: Any = "finite"


def vector(default: float | None, rule: str = "finite") -> Param:
    """A per-joint number: a scalar or an array of shape (n,)."""
    return Param("vector", default, rule)


def choice(default: str, options: tuple[str, ...]) -> Param:
    """One string among ``options``."""
    return Param("choice", default, options)


def flag(default: bool) -> Param:
    """A boolean."""
    return Param("flag", default, None)


def matrix(default: Any = None) -> Param:
    """A 2-D array (or None for the law's default)."""
    return Param("matrix", default, None)


def _fail(controller: str, name: str, why: str, value: Any) -> ValueError:
    return ValueError(f"{controller}: parameter {name!r} {why}, got {value!r}")


def _number(controller: str, name: str, x: Any) -> float:
    if isinstance(x, bool | str) or not isinstance(x, int | float | np.integer | np.floating):
        raise _fail(controller, name, "must be a number", x)
    return float(x)


def as_vector(controller: str, name: str, value: Any, n: int, rule: str) -> tuple[float, ...]:
    """Expand a scalar or an (n,) array to n floats, each finite and satisfying ``rule``."""
    check, what = RULES[rule]
    arr = np.asarray(value, dtype=object) if not isinstance(value, np.ndarray) else value
    if arr.ndim == 0:
        values = (_number(controller, name, arr.item()),) * n
    elif arr.shape == (n,):
        values = tuple(_number(controller, f"{name}[{i}]", x) for i, x in enumerate(arr.tolist()))
    else:
        raise _fail(controller, name, f"must be a scalar or an array of shape ({n},)",
                    f"shape {arr.shape}")
    for i, x in enumerate(values):
        label = name if arr.ndim == 0 else f"{name}[{i}]"
        if not math.isfinite(x):
            raise _fail(controller, label, "must be finite", x)
        if not check(x):
            raise _fail(controller, label, f"must be {what}", x)
    return values


def as_matrix(controller: str, name: str, value: Any, shape: tuple[int | None, int]) -> np.ndarray:
    """A finite float matrix of ``shape`` (None = any number of rows, at least one)."""
    try:
        arr = np.array(value, dtype=float)
    except (TypeError, ValueError):
        raise _fail(controller, name, "must be a numeric matrix", value) from None
    rows, cols = shape
    ok = arr.ndim == 2 and arr.shape[1] == cols and arr.shape[0] >= 1
    if not ok or (rows is not None and arr.shape[0] != rows):
        want = f"({'m' if rows is None else rows}, {cols})"
        raise _fail(controller, name, f"must have shape {want}", f"shape {arr.shape}")
    if not np.isfinite(arr).all():
        raise _fail(controller, name, "must be finite", value)
    return arr


def resolve(controller: str, specs: Mapping[str, Param], given: Mapping[str, Any],
            n: int) -> tuple[dict[str, Any], dict[str, Any]]:
    """Validate ``given`` against ``specs``, fill defaults.

    Returns (values, public): values for the law (vectors as n-tuples, matrices as arrays
    or None), and the JSON-able form (scalars stay floats, arrays become lists).
    """
    unknown = sorted(set(given) - set(specs))
    if unknown:
        raise ValueError(f"{controller}: unknown parameter(s) {', '.join(map(repr, unknown))}; "
                         f"valid: {', '.join(specs)}")
    values: dict[str, Any] = {}
    public: dict[str, Any] = {}
    for name, spec in specs.items():
        raw = given.get(name, spec.default)
        if spec.kind == "vector":
            values[name] = as_vector(controller, name, raw, n, spec.rule)
            public[name] = (values[name][0] if np.ndim(raw) == 0 else list(values[name]))
        elif spec.kind == "choice":
            if raw not in spec.rule:
                raise _fail(controller, name, f"must be one of {', '.join(spec.rule)}", raw)
            values[name] = public[name] = raw
        elif spec.kind == "flag":
            if not isinstance(raw, bool | np.bool_):
                raise _fail(controller, name, "must be true or false", raw)
            values[name] = public[name] = bool(raw)
        else:
            values[name] = raw  # checked by the controller, which knows the shape
    return values, public
