"""Schema-driven validation of parsed YAML into frozen dataclasses.

A section is a frozen dataclass whose fields carry a ``check`` (and optionally a raw YAML
``default``) in their metadata: the dataclass *is* the schema, so the key names, the rules
and the defaults live in one place. Every problem becomes one line
``SOURCE: dotted.key[i]: expected …, got …`` and validation goes on, so that a file with ten
mistakes is reported in one run, not ten.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import re
from collections.abc import Callable, Sequence
from pathlib import Path
from typing import Any, NoReturn

from umac_ctrl.errors import UsageError

#: A checker takes the raw value, its dotted path and the context; it returns the converted
#: value, raises ``Invalid`` (a problem at this path) or ``Reported`` (problems already added).
Checker = Callable[[Any, str, "Context"], Any]

_REQUIRED = object()
BAD = object()  # the value of a key that had a problem


class Invalid(UsageError):
    """The value at the current path is wrong; the message reads ``expected …, got …``.

    A UsageError, so that a checker used directly on user input (a command-line URL, say)
    reaches the user as one line with exit code 2.
    """


class Reported(Exception):
    """Problems below the current path were already added to the context."""


def show(value: Any) -> str:
    """A short, one-line, YAML-flavoured rendering of a value for a problem message."""
    if value is None:
        return "null"
    if isinstance(value, bool):
        return "true" if value else "false"
    if isinstance(value, int | float):
        text = repr(value)
        return text if len(text) <= 40 else text[:37] + "..."
    if isinstance(value, str):
        text = repr(value)
        return text if len(text) <= 42 else text[:38] + "...'"
    if isinstance(value, list):
        return f"a list of {len(value)} item{'' if len(value) == 1 else 's'}"
    if isinstance(value, dict):
        return "a mapping"
    text = f"{type(value).__name__} {value!r}"
    return text if len(text) <= 40 else text[:37] + "..."


def fail(expected: str, value: Any) -> NoReturn:
    """Raise the standard problem for ``value`` at the current path."""
    raise Invalid(f"expected {expected}, got {show(value)}")


def join(path: str, key: object) -> str:
    """The dotted path of ``key`` under ``path``."""
    return f"{path}.{key}" if path else str(key)


class Context:
    """Collects problem lines while a document is validated."""

    def __init__(self, source: str, n_joints: int, base_dir: Path) -> None:
        self.source = source
        self.n_joints = n_joints
        self.base_dir = base_dir  # relative paths in the document are relative to this
        self.problems: list[str] = []

    def add(self, path: str, message: str) -> None:
        """Record one problem at ``path`` (an empty path means the document itself)."""
        where = f"{path}: " if path else ""
        self.problems.append(f"{self.source}: {where}{message}")

    def check(self, checker: Checker, value: Any, path: str) -> Any:
        """Run ``checker``; on a problem record it and return ``BAD`` instead of raising."""
        try:
            return checker(value, path, self)
        except Invalid as exc:
            self.add(path, str(exc))
        except Reported:
            pass
        return BAD


def key(check: Checker, default: Any = _REQUIRED) -> Any:
    """A dataclass field that is a YAML key; ``default`` is raw YAML, validated like input."""
    meta = {"check": check}
    if default is not _REQUIRED:
        meta["default"] = default
    return dataclasses.field(metadata=meta)


def yaml_fields(cls: type) -> list[dataclasses.Field]:
    """The fields of a section that are YAML keys, in declaration order."""
    return [f for f in dataclasses.fields(cls) if "check" in f.metadata]


def expectation(checker: Checker) -> str:
    """What a checker expects, for 'missing required key' messages."""
    return getattr(checker, "expected", "a value")


# --------------------------------------------------------------------------- scalars


def _number_text(lo: float | None, hi: float | None, lo_open: bool, hi_open: bool) -> str:
    if lo == 0 and hi is None:
        return "a positive number" if lo_open else "a non-negative number"
    if lo is not None and hi is not None:
        left, right = "(" if lo_open else "[", ")" if hi_open else "]"
        return f"a number in {left}{lo:g}, {hi:g}{right}"
    if lo is not None:
        return f"a number {'>' if lo_open else '>='} {lo:g}"
    if hi is not None:
        return f"a number {'<' if hi_open else '<='} {hi:g}"
    return "a number"


def number(
    lo: float | None = None,
    hi: float | None = None,
    *,
    lo_open: bool = False,
    hi_open: bool = False,
    why: str = "",
) -> Checker:
    """A finite real number (ints accepted, booleans not) within the given bounds."""
    expected = _number_text(lo, hi, lo_open, hi_open) + (f" ({why})" if why else "")

    def check(value: Any, path: str, ctx: Context) -> float:
        if isinstance(value, bool) or not isinstance(value, int | float):
            fail(expected, value)
        try:
            x = float(value)
        except OverflowError:
            fail(expected, value)
        if not math.isfinite(x):
            fail(expected, value)
        if lo is not None and (x < lo or (lo_open and x == lo)):
            fail(expected, value)
        if hi is not None and (x > hi or (hi_open and x == hi)):
            fail(expected, value)
        return x

    check.expected = expected
    return check


def positive(why: str = "") -> Checker:
    """A finite number > 0."""
    return number(0, lo_open=True, why=why)


def non_negative(why: str = "") -> Checker:
    """A finite number >= 0."""
    return number(0, why=why)


def integer(lo: int | None = None, hi: int | None = None, *, why: str = "") -> Checker:
    """A whole number (YAML int, not bool, not float) within [lo, hi]."""
    if lo is not None and hi is not None:
        expected = f"an integer in {lo}..{hi}"
    elif lo is not None:
        expected = f"an integer >= {lo}"
    else:
        expected = "an integer"
    expected += f" ({why})" if why else ""

    def check(value: Any, path: str, ctx: Context) -> int:
        if isinstance(value, bool) or not isinstance(value, int):
            fail(expected, value)
        if (lo is not None and value < lo) or (hi is not None and value > hi):
            fail(expected, value)
        return value

    check.expected = expected
    return check


def flag(value: Any, path: str, ctx: Context) -> bool:
    """A YAML boolean (true/false)."""
    if not isinstance(value, bool):
        fail(flag.expected, value)
    return value


flag.expected = "true or false"


def choice(*options: str) -> Checker:
    """One of a fixed set of strings; a near miss gets a 'did you mean'."""
    expected = "one of " + ", ".join(options)

    def check(value: Any, path: str, ctx: Context) -> str:
        if isinstance(value, str) and value in options:
            return value
        hint = ""
        if isinstance(value, str):
            close = difflib.get_close_matches(value, options, n=1)
            hint = f" (did you mean '{close[0]}'?)" if close else ""
        raise Invalid(f"expected {expected}, got {show(value)}{hint}")

    check.expected = expected
    return check


_IDENT = re.compile(r"[A-Za-z_][A-Za-z0-9_]{0,63}")


def identifier(value: Any, path: str, ctx: Context) -> str:
    """A name usable in log channels and reports: letters, digits and '_'."""
    if not isinstance(value, str) or not _IDENT.fullmatch(value):
        fail(identifier.expected, value)
    return value


identifier.expected = "a name of letters, digits and '_' (at most 64, not starting with a digit)"


def text(value: Any, path: str, ctx: Context) -> str:
    """A non-empty string of printable characters (it may end up in a problem line)."""
    if not isinstance(value, str) or not value.strip() or not value.isprintable():
        fail(text.expected, value)
    return value


text.expected = "a non-empty string of printable characters"


def either(first: Checker, second: Checker, *, expected: str = "") -> Checker:
    """Whatever ``first`` accepts, else whatever ``second`` accepts; ``expected`` words the
    error when neither does (default: both expectations joined by "or")."""
    expected = expected or f"{expectation(first)} or {expectation(second)}"

    def check(value: Any, path: str, ctx: Context) -> Any:
        try:
            return first(value, path, ctx)
        except Invalid:
            pass
        try:
            return second(value, path, ctx)
        except Invalid:
            raise Invalid(f"expected {expected}, got {show(value)}") from None

    check.expected = expected
    return check


def optional(inner: Checker) -> Checker:
    """``null`` (kept as None) or whatever ``inner`` accepts."""

    def check(value: Any, path: str, ctx: Context) -> Any:
        return None if value is None else inner(value, path, ctx)

    check.expected = f"null or {expectation(inner)}"
    return check


# --------------------------------------------------------------------------- lists


def _items(value: Any, inner: Checker, path: str, ctx: Context) -> tuple:
    out = tuple(ctx.check(inner, item, f"{path}[{i}]") for i, item in enumerate(value))
    if any(v is BAD for v in out):
        raise Reported
    return out


def per_joint(inner: Checker, *, expand: bool) -> Checker:
    """One value per joint: a scalar, a list of n/2 (one side, applied to both) or of n.

    With ``expand`` a scalar becomes n copies; without, it stays a scalar (for gains, which
    make_controller broadcasts itself). Lists always come back as a tuple of n values.
    """
    def check(value: Any, path: str, ctx: Context) -> Any:
        n = ctx.n_joints
        lengths = [n // 2, n] if n % 2 == 0 and n > 1 else [n]
        if not isinstance(value, list):
            if isinstance(value, dict) or value is None:
                fail(f"{expectation(inner)}, or a list of {_lengths(lengths)}", value)
            one = inner(value, path, ctx)
            return (one,) * n if expand else one
        if len(value) not in lengths:
            fail(f"{expectation(inner)}, or a list of {_lengths(lengths)}", value)
        items = _items(value, inner, path, ctx)
        return items * (n // len(items))

    check.expected = f"{expectation(inner)} or a list of one per joint"
    return check


def _lengths(lengths: Sequence[int]) -> str:
    if len(lengths) == 1:
        return f"{lengths[0]}"
    return f"{lengths[0]} (one per joint of a side, for both sides) or {lengths[1]} (one per joint)"


def per_side(inner: Checker) -> Checker:
    """One value per side of the machine: a scalar (both sides) or a list ``[left, right]``;
    returns the pair as a tuple."""
    expected = f"{expectation(inner)}, or a list [left, right] of them"

    def check(value: Any, path: str, ctx: Context) -> tuple[Any, Any]:
        if not isinstance(value, list):
            try:
                one = inner(value, path, ctx)
            except Invalid:
                fail(expected, value)
            return one, one
        if len(value) != 2:
            fail(expected, value)
        left, right = _items(value, inner, path, ctx)
        return left, right

    check.expected = expected
    return check


def list_of(inner: Checker, *, min_len: int = 1, max_len: int | None = None) -> Checker:
    """A list whose items all pass ``inner``; returns a tuple."""
    if max_len is None:
        size = f"at least {min_len}"
    elif max_len == min_len:
        size = f"{min_len}"
    else:
        size = f"{min_len} to {max_len}"
    expected = f"a list of {size} ({expectation(inner).removeprefix('a ')})"

    def check(value: Any, path: str, ctx: Context) -> tuple:
        if not isinstance(value, list) or len(value) < min_len:
            fail(expected, value)
        if max_len is not None and len(value) > max_len:
            fail(expected, value)
        return _items(value, inner, path, ctx)

    check.expected = expected
    return check


def interval(inner: Checker, what: str = "[min, max]") -> Checker:
    """A two-item list ``[lo, hi]`` with lo < hi; returns a tuple."""
    expected = f"{what} with min < max"

    def check(value: Any, path: str, ctx: Context) -> tuple[float, float]:
        if not isinstance(value, list) or len(value) != 2:
            fail(f"a list {expected}", value)
        lo, hi = _items(value, inner, path, ctx)
        if not lo < hi:
            raise Invalid(f"expected {expected}, got [{lo:g}, {hi:g}]")
        return lo, hi

    check.expected = f"a list {expected}"
    return check


def rows(inner: Checker) -> Checker:
    """A matrix: a non-empty list of rows, each a non-empty list of items that pass ``inner``;
    returns a tuple of tuples (row lengths are the caller's to check)."""
    item = expectation(inner).removeprefix("a ")
    row_expected = f"a row (a non-empty list of {item}s)"
    expected = f"a non-empty list of rows, each a list of {item}s"

    def one_row(value: Any, path: str, ctx: Context) -> tuple:
        if not isinstance(value, list) or not value:
            fail(row_expected, value)
        return _items(value, inner, path, ctx)

    def check(value: Any, path: str, ctx: Context) -> tuple[tuple, ...]:
        if not isinstance(value, list) or not value:
            fail(expected, value)
        return _items(value, one_row, path, ctx)

    check.expected = expected
    return check


# --------------------------------------------------------------------------- sections


def unknown_key_message(name: object, known: Sequence[str]) -> str:
    """'unknown key' with the closest known key, or the list of known keys."""
    if isinstance(name, str):
        close = difflib.get_close_matches(name, known, n=1)
        if close:
            return f"unknown key (did you mean '{close[0]}'?)"
    return "unknown key, expected one of " + ", ".join(known)


def section(cls: type, *, post: Callable[[Any, str, Context], None] | None = None) -> Checker:
    """A YAML mapping validated field by field into the frozen dataclass ``cls``.

    ``post(obj, path, ctx)`` runs cross-key rules once every key is valid; it adds problems
    through ``ctx`` itself.
    """
    fields = yaml_fields(cls)
    names = [f.name for f in fields]
    expected = f"a mapping with keys {', '.join(names)}"

    def check(value: Any, path: str, ctx: Context) -> Any:
        if not isinstance(value, dict):
            fail(expected, value)
        before = len(ctx.problems)
        for name in value:
            if name not in names:
                plain = isinstance(name, str) and name.isprintable() and name.strip() == name != ""
                label = name if plain else show(name)
                ctx.add(join(path, label), unknown_key_message(name, names))
        out: dict[str, Any] = {}
        for f in fields:
            sub = join(path, f.name)
            if f.name in value:
                out[f.name] = ctx.check(f.metadata["check"], value[f.name], sub)
            elif "default" in f.metadata:
                out[f.name] = ctx.check(f.metadata["check"], f.metadata["default"], sub)
            else:
                ctx.add(sub, f"missing required key, expected {expectation(f.metadata['check'])}")
                out[f.name] = BAD
        if len(ctx.problems) > before:
            raise Reported
        obj = cls(**out)
        if post is not None:
            post(obj, path, ctx)
            if len(ctx.problems) > before:
                raise Reported
        return obj

    check.expected = expected
    return check
