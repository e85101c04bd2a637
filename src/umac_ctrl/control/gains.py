"""Gain specifications and their validation: each law declares its parameters once, here.

A law's ``PARAMS`` maps each parameter name to a :class:`Param`: its shape (a per-joint number,
a choice among strings, a flag or a matrix), its rule, its default and a one-line meaning. It
is the only declaration of a law's gains: :func:`resolve` checks ``make_controller``'s keyword
arguments against it, ``umac_ctrl.config`` generates the ``controller.<law>`` config sections
from it, ``bounds`` takes its exponents' rules from it, and tests hold the YAML comments and
docs/CONTROL.md's table to it. Every problem here raises ValueError naming the controller, the
parameter and what was expected.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from typing import Any

import numpy as np


@dataclass(frozen=True)
class Rule:
    """A bound on a number, open or closed at each end (None: unbounded there).

    ``why`` is the reason a config problem gives, with ``{name}`` for the parameter.
    """

    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    hi_open: bool = False
    why: str = ""

    def holds(self, x: float) -> bool:
        """Whether the finite number ``x`` satisfies the rule."""
        above = self.lo is None or x > self.lo or (x == self.lo and not self.lo_open)
        below = self.hi is None or x < self.hi or (x == self.hi and not self.hi_open)
        return above and below

    @property
    def text(self) -> str:
        """What the value must be: "> 0", "in (0, 1)", "finite", …"""
        if self.lo is not None and self.hi is not None:
            return (f"in {'(' if self.lo_open else '['}{self.lo:g}, "
                    f"{self.hi:g}{')' if self.hi_open else ']'}")
        if self.lo is not None:
            return f"{'>' if self.lo_open else '>='} {self.lo:g}"
        if self.hi is not None:
            return f"{'<' if self.hi_open else '<='} {self.hi:g}"
        return "finite"


#: The rules a per-joint parameter may name (docs/CONTROL.md, "Parameters").
RULES: dict[str, Rule] = {
    "finite": Rule(),
    "positive": Rule(0.0, lo_open=True),
    "nonnegative": Rule(0.0),
    "unit": Rule(0.0, 1.0, lo_open=True, hi_open=True, why="docs/CONTROL.md: 0 < {name} < 1"),
    "above_one": Rule(1.0, lo_open=True, why="docs/CONTROL.md: {name} > 1 for fixed-time sliding"),
}


@dataclass(frozen=True)
class Problem:
    """One thing wrong with a matrix's shape: where below the key ("" or "[i]"), what was
    expected there ("2 weights (one per RBF centre)") and what was found (raw, for the reader
    to show)."""

    where: str
    expected: str
    got: Any


#: A matrix parameter's shape check: (the value, a non-empty list of non-empty lists of
#: numbers; the joint count; the row count of each of the law's matrix parameters, given or
#: default) -> the problems found, none if the shape fits.
MatrixCheck = Callable[[list, int, Mapping[str, int]], list[Problem]]


@dataclass(frozen=True)
class Param:
    """One parameter: ``kind`` is vector | choice | flag | matrix; ``doc`` its meaning.

    ``rule`` is a RULES key for vectors and the tuple of allowed strings for choices. A matrix
    has a ``check`` of its shape, which depends on the joints and on other matrices; the
    config applies it, and the law checks the matrix it is given itself (:func:`as_matrix`).
    """

    kind: str
    default: Any
    rule: Any
    doc: str
    check: MatrixCheck | None = None


def vector(default: float | None, rule: str, doc: str) -> Param:
    """A per-joint number: a scalar or an array of shape (n,)."""
    if rule not in RULES:
        raise ValueError(f"unknown rule {rule!r}; valid: {', '.join(RULES)}")
    return Param("vector", default, rule, doc)


def choice(default: str, options: tuple[str, ...], doc: str) -> Param:
    """One string among ``options``."""
    return Param("choice", default, options, doc)


def flag(default: bool, doc: str) -> Param:
    """A boolean."""
    return Param("flag", default, None, doc)


def matrix(default: Any, check: MatrixCheck, doc: str) -> Param:
    """A 2-D array (None: the law derives it) whose shape ``check`` verifies."""
    return Param("matrix", default, None, doc, check)


def rows_of(width: int, row: str) -> MatrixCheck:
    """Any number of rows of ``width`` numbers, each ``row`` (what a row is)."""

    def check(value: list, n: int, sizes: Mapping[str, int]) -> list[Problem]:
        return [Problem(f"[{i}]", f"{row} of {width} numbers", r)
                for i, r in enumerate(value) if len(r) != width]

    return check


def joint_rows(width_of: str, entries: str) -> MatrixCheck:
    """One row per joint, each of as many ``entries`` as matrix ``width_of`` has rows."""

    def check(value: list, n: int, sizes: Mapping[str, int]) -> list[Problem]:
        m = sizes[width_of]
        found = [] if len(value) == n else [Problem("", f"{n} rows (one per joint)", len(value))]
        return found + [Problem(f"[{i}]", f"{m} {entries}", len(r))
                        for i, r in enumerate(value) if len(r) != m]

    return check


def _fail(controller: str, name: str, why: str, value: Any) -> ValueError:
    return ValueError(f"{controller}: parameter {name!r} {why}, got {value!r}")


def _number(controller: str, name: str, x: Any) -> float:
    if isinstance(x, bool | str) or not isinstance(x, int | float | np.integer | np.floating):
        raise _fail(controller, name, "must be a number", x)
    return float(x)


def as_vector(controller: str, name: str, value: Any, n: int, rule: str) -> tuple[float, ...]:
    """Expand a scalar or an (n,) array to n floats, each finite and satisfying ``rule``."""
    spec = RULES[rule]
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
        if not spec.holds(x):
            raise _fail(controller, label, f"must be {spec.text}", x)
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
