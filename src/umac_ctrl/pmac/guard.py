"""The command guard: what may reach a controller, and how numbers are written.

Everything sent is checked here: typed commands when they are built, program lines before a
download. Refused: the reset, factory-default, save, password and delete commands; control
characters, CR/LF and ';' (a comment would hide the rest of a line from any reader) inside a
command; non-ASCII; text longer than one request. Numbers are formatted by us from finite values
with bounded precision, never taken as text.
"""

from __future__ import annotations

import math
import numbers
import re

from umac_ctrl.pmac.errors import GuardError
from umac_ctrl.pmac.wire import MAX_REQUEST_DATA

# The controller ignores spaces inside commands, so matching is done with them removed.
_FORBIDDEN = (
    ("$$$", "controller reset ($$$, and $$$*** factory defaults)"),
    ("SAVE", "SAVE writes the controller's flash"),
    ("PASSWORD", "PASSWORD changes the controller's password"),
    ("DELETE", "DELETE removes buffers"),
)
_BAD_CHARS = re.compile(r"[^\x20-\x7e]")
_SPACES = re.compile(r"\s+")
# Largest magnitude written: 48-bit PMAC floats hold about 11 significant digits exactly.
MAX_MAGNITUDE = 1e12
MAX_DECIMALS = 6


def check_words(text: str) -> None:
    """Refuse the dangerous commands and control characters anywhere in ``text``."""
    bad = _BAD_CHARS.search(text)
    if bad:
        raise GuardError(f"refused: control or non-ASCII character {bad.group()!r} in {text!r}")
    squeezed = _SPACES.sub("", text).upper()
    for word, why in _FORBIDDEN:
        if word in squeezed:
            raise GuardError(f"refused: {why}: {text!r}")


def check_line(text: str) -> None:
    """Everything :func:`check_words` refuses, plus ';' comments, emptiness and overlong text."""
    if not isinstance(text, str):
        raise GuardError(f"refused: a command is text, got {type(text).__name__}")
    check_words(text)
    if ";" in text:
        raise GuardError(f"refused: ';' (a comment would hide the rest of the line): {text!r}")
    if not text.strip():
        raise GuardError("refused: empty command")
    if len(text) > MAX_REQUEST_DATA:
        raise GuardError(f"refused: command of {len(text)} characters (max {MAX_REQUEST_DATA})")


def number(value: object, *, decimals: int = 4, limit: float = MAX_MAGNITUDE,
           what: str = "value") -> str:
    """``value`` written as the controller should read it: an int as is, a float in fixed point
    with at most ``decimals`` places (trailing zeros dropped). Non-finite, non-numeric, bool or
    out-of-range values raise GuardError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Real):
        raise GuardError(f"refused: {what} must be a number, got {value!r}")
    if not 0 <= decimals <= MAX_DECIMALS:
        raise GuardError(f"refused: {decimals} decimals (0..{MAX_DECIMALS})")
    if isinstance(value, numbers.Integral):
        if abs(int(value)) > limit:
            raise GuardError(f"refused: {what} {value} outside ±{limit:g}")
        return str(int(value))
    x = float(value)
    if not math.isfinite(x) or abs(x) > limit:
        raise GuardError(f"refused: {what} {value!r} is not a finite number within ±{limit:g}")
    text = f"{x:.{decimals}f}"
    if "." in text:
        text = text.rstrip("0").rstrip(".")
    return "0" if text in ("-0", "") else text


def index(value: object, lo: int, hi: int, what: str) -> int:
    """An integer in [lo, hi] (motor, variable, program number …); else GuardError."""
    if isinstance(value, bool) or not isinstance(value, numbers.Integral):
        raise GuardError(f"refused: {what} must be an integer, got {value!r}")
    n = int(value)
    if not lo <= n <= hi:
        raise GuardError(f"refused: {what} {n} outside {lo}..{hi}")
    return n
