"""Response framing of the emulated Turbo PMAC, chosen by I3 (handshake) and I6 (errors).

A reply is built from the data lines the commands of one host line produced, plus either
the acknowledgement or one error report. The rules follow docs/PMAC.md "Response framing (I3, I6)":

- I3=0: ``DATA<CR>`` per line, no acknowledgement.
- I3=1: ``<LF>DATA<CR>`` per line, ``<LF>`` as the acknowledgement.
- I3=2: ``DATA<CR>`` per line, ``<ACK>`` as the acknowledgement (what hosts set).
- I3=3: ``<LF>DATA<CR>`` per line, ``<ACK>`` as the acknowledgement.
- I6=1: ``<BEL>ERRnnn<CR>``; I6=3: ``<BEL><CR>ERRnnn<CR>``; I6=0 or 2: ``<BEL>`` alone.
  An error reply has no acknowledgement.
- Unsolicited lines (PLC ``SEND``/``CMD`` output): ``<STX>text<CR>`` when I64=1.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from umac_ctrl.compiled import text_kernels
from umac_ctrl.pmac.wire import ACK, BEL, CR, LF, STX

_CR = bytes([CR])
_LF = bytes([LF])
_ACK = bytes([ACK])
_BEL = bytes([BEL])
_STX = bytes([STX])


def frame_reply(lines: list[str], error: int | None, i3: int, i6: int) -> bytes:
    """The bytes PMAC sends for one command line: its data lines, then ACK or the error."""
    if not lines:
        out = b""
    elif i3 in (1, 3):
        out = ("\n" + "\r\n".join(lines) + "\r").encode("latin-1")
    else:
        out = ("\r".join(lines) + "\r").encode("latin-1")  # one encode for the whole reply
    if error is not None:
        return out + frame_error(error, i6)
    if i3 == 1:
        return out + _LF
    if i3 in (2, 3):
        return out + _ACK
    return out


def frame_error(code: int, i6: int) -> bytes:
    """The error report for ``ERRnnn`` under I6."""
    if i6 == 1:
        return _BEL + f"ERR{code:03d}".encode() + _CR
    if i6 == 3:
        return _BEL + _CR + f"ERR{code:03d}".encode() + _CR
    return _BEL


def frame_unsolicited(text: str, i64: int) -> bytes:
    """A line the controller sends on its own (PLC SEND / CMD output)."""
    return (_STX if i64 == 1 else b"") + text.encode("latin-1") + _CR


def python_format_value(value: float) -> str:
    """A number as PMAC prints it: integers without a point, otherwise up to 12 digits
    (an exponent only for magnitudes of 1e15 and more). The reference of the compiled
    ``format_value``."""
    if -1e15 < value < 1e15:  # false for NaN and infinities
        whole = int(value)
        if whole == value:
            return str(whole)
    elif not math.isfinite(value):
        # A PMAC register cannot hold NaN or inf; a host's own P1=1/0 is refused earlier,
        # so this only shows a broken plant — say so rather than print a plausible number.
        return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
    text = format(value, ".12g")
    if "e" in text and abs(value) < 1.0:
        text = f"{value:.12f}".rstrip("0").rstrip(".")  # small values in fixed point
    return text


#: ``python_format_value``, compiled where the install built src/umac_ctrl/_pmactext.c: the
#: same text from the same CPython conversions. The cycle line's reply prints 14 numbers,
#: which in Python took 9-15 % of its handling (docs/benchmarks.md, 2026-12-21 evening).
format_value: Callable[[float], str] = (
    python_format_value if text_kernels is None else text_kernels.format_value)
