"""Wire codec: Ethernet request packets, reply framing for every I3/I6 setting, strict numbers.

Requests are 8-byte big-endian headers plus data (docs/PMAC.md "Ethernet packets"). Replies carry no
header, so their end is found from the framing bytes; :class:`ReplyAssembler` does that
incrementally, for TCP streams split or coalesced at any byte and for whole datagrams alike.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from umac_ctrl.compiled import text_kernels
from umac_ctrl.pmac.errors import PmacBusy, PmacError, PmacProtocolError
from umac_ctrl.pmac.wire import (
    ACK,
    BEL,
    CR,
    GETBUFFER_ASK,
    HEADER,
    MAX_REPLY_PACKET,
    MAX_REQUEST_DATA,
    MAX_WRITEBUFFER_DATA,
    NUL,
    STX,
    VR_DOWNLOAD,
    VR_UPLOAD,
    WRITEBUFFER_ERROR,
    WRITEBUFFER_OK,
    WRITEBUFFER_STATUS,
    Request,
)

# Direction of each request (docs/PMAC.md's "type" column). IPADDRESS is both; see encode_ipaddress.
_UPLOAD = frozenset(
    {Request.GETLINE, Request.GETMEM, Request.READREADY, Request.CTRL_RESPONSE, Request.GETBUFFER}
)


# ---------------------------------------------------------------------------------------------
# Requests


def encode_request(request: Request, value: int = 0, index: int = 0, data: bytes = b"",
                   length: int | None = None) -> bytes:
    """One request packet. ``length`` defaults to ``len(data)``; upload requests pass the size
    of the reply they want instead. The length is a real 16-bit field (never only its low byte)."""
    if len(data) > MAX_REQUEST_DATA:
        raise ValueError(f"request data is {len(data)} bytes, at most {MAX_REQUEST_DATA} allowed")
    n = len(data) if length is None else length
    rtype = VR_UPLOAD if request in _UPLOAD else VR_DOWNLOAD
    return HEADER.pack(rtype, request, value, index, n) + data


def encode_getresponse(line: bytes) -> bytes:
    """GETRESPONSE: one command line (several commands may share it), no CR."""
    return encode_request(Request.GETRESPONSE, data=line)


def encode_sendline(line: bytes) -> bytes:
    """SENDLINE: a command line whose response is left in the controller (1-byte reply)."""
    return encode_request(Request.SENDLINE, data=line)


def encode_getline() -> bytes:
    """GETLINE: fetch one pending response line."""
    return encode_request(Request.GETLINE, length=MAX_REPLY_PACKET)


def encode_flush() -> bytes:
    """FLUSH: discard pending responses (reply: one byte, '@' on real controllers)."""
    return encode_request(Request.FLUSH)


def encode_readready() -> bytes:
    """READREADY: 2-byte reply, first byte non-zero while response text is waiting."""
    return encode_request(Request.READREADY, length=2)


def encode_getbuffer() -> bytes:
    """GETBUFFER: the next part of a long response."""
    return encode_request(Request.GETBUFFER, length=GETBUFFER_ASK)


def encode_ctrl_response(char: int) -> bytes:
    """CTRL_RESPONSE: a control character, sent as the 16-bit wValue (so on the wire in byte 3;
    docs/PMAC.md has controllers accept it in either byte of wValue)."""
    if not 0 < char < 0x20:
        raise ValueError(f"not a control character: {char:#x}")
    return encode_request(Request.CTRL_RESPONSE, value=char)


def encode_writebuffer(data: bytes) -> bytes:
    """WRITEBUFFER: NUL-terminated program lines, at most 1024 bytes in one packet."""
    if len(data) > MAX_WRITEBUFFER_DATA:
        raise ValueError(f"WRITEBUFFER data is {len(data)} bytes, at most "
                         f"{MAX_WRITEBUFFER_DATA} allowed")
    return encode_request(Request.WRITEBUFFER, data=data)


def encode_getmem(offset: int, length: int) -> bytes:
    """GETMEM: ``length`` (≤ 1400) raw bytes of DPRAM from byte ``offset``."""
    if not 0 < length <= MAX_REPLY_PACKET:
        raise ValueError(f"GETMEM length must be 1..{MAX_REPLY_PACKET}, got {length}")
    return encode_request(Request.GETMEM, value=offset, length=length)


def encode_setmem(offset: int, data: bytes) -> bytes:
    """SETMEM: write raw bytes to DPRAM at byte ``offset``."""
    return encode_request(Request.SETMEM, value=offset, data=data)


def encode_setbit(offset: int, mask: int, *, set_bits: bool) -> bytes:
    """SETBIT: OR (``set_bits``) or AND a 4-byte mask into the DPRAM word at ``offset``."""
    return encode_request(Request.SETBIT, value=offset, index=int(set_bits),
                          data=mask.to_bytes(4, "little"))


def encode_setbits(offset: int, set_mask: int, clear_mask: int) -> bytes:
    """SETBITS: set and clear masks (4 bytes each) for the DPRAM word at ``offset``."""
    data = set_mask.to_bytes(4, "little") + clear_mask.to_bytes(4, "little")
    return encode_request(Request.SETBITS, value=offset, data=data)


def encode_ipaddress(address: bytes | None = None) -> bytes:
    """IPADDRESS: read (``None``) or set the controller's 4-byte IP address."""
    if address is None:
        return HEADER.pack(VR_UPLOAD, Request.IPADDRESS, 0, 0, 4)
    if len(address) != 4:
        raise ValueError("an IPv4 address is 4 bytes")
    return HEADER.pack(VR_DOWNLOAD, Request.IPADDRESS, 0, 0, 4) + address


@dataclass(frozen=True, slots=True)
class WriteBufferStatus:
    """The 4-byte WRITEBUFFER reply: ``line`` is 1-based within the packet, 0 when OK."""

    ok: bool
    error_code: int
    line: int


def decode_writebuffer_status(reply: bytes) -> WriteBufferStatus:
    """Decode a WRITEBUFFER reply; anything but 4 bytes with status 0x00/0x80 is garbage."""
    if len(reply) != WRITEBUFFER_STATUS.size:
        raise PmacProtocolError(f"WRITEBUFFER reply must be 4 bytes, got {reply!r}")
    line, code, status = WRITEBUFFER_STATUS.unpack(reply)
    if status not in (WRITEBUFFER_OK, WRITEBUFFER_ERROR):
        raise PmacProtocolError(f"WRITEBUFFER status byte {status:#04x} is neither 0x00 nor 0x80")
    return WriteBufferStatus(ok=status == WRITEBUFFER_OK, error_code=code, line=line)


# ---------------------------------------------------------------------------------------------
# Replies


@dataclass(frozen=True, slots=True)
class Framing:
    """The controller's response format: I3 (handshake) and I6 (error reporting), 0..3 each.

    I3 = 2, I6 = 1 is what host programs set and what every default here assumes.
    """

    i3: int = 2
    i6: int = 1

    def __post_init__(self) -> None:
        if self.i3 not in range(4) or self.i6 not in range(4):
            raise ValueError(f"I3 and I6 must be 0..3, got I3={self.i3} I6={self.i6}")


DEFAULT_FRAMING = Framing()


@dataclass(slots=True)
class Reply:
    """An error-free reply: data lines, and unsolicited ``<STX>`` lines seen on the way."""

    lines: list[str]
    messages: list[str] = field(default_factory=list)

    @property
    def text(self) -> str:
        """The data lines joined with newlines."""
        return "\n".join(self.lines)


_PRINTABLE = bytes(range(0x20, 0x7F)) + b"\r\n"  # deleted, they leave only what is not
_ERR = re.compile(rb"ERR(\d{3})")
# Runs of bytes that neither end a reply nor start a special section, per handshake mode (a
# run's end is the next special byte: one C loop, cheaper than a search). In modes 0 and 1 CR
# and LF count lines or acknowledge; in modes 2 and 3 only ACK ends a normal reply.
_ORDINARY_ACK = re.compile(rb"[^\x00\x02\x06\x07]*")
_ORDINARY_LINES = re.compile(rb"[^\x00\x02\x06\x07\r\n]*")


class ReplyAssembler:
    """Finds the end of one reply in bytes that arrive in pieces.

    ``feed`` returns True once the reply is complete; bytes after its end are kept in
    ``leftover``. ``finish(command)`` then parses it: the data lines, or ``PmacError`` for
    ``<BEL>ERRnnn``, ``PmacBusy`` for a NUL, ``PmacProtocolError`` for anything docs/PMAC.md does
    not allow. ``expect_lines`` (the number of data lines the command produces, or None if unknown)
    is needed only under I3 = 0 or 1, which have no ACK; under I3 = 1 with an unknown count, an LF
    that is the last byte received so far is taken as the acknowledgement [unconfirmed heuristic].
    Unsolicited ``<STX>text<CR>`` lines are collected and do not end the reply (ending there, as
    a bare end-of-reply rule would, leaves the real reply to be mistaken for the next one).
    """

    __slots__ = (
        "_buf",
        "_end",
        "_expect",
        "_kind",
        "_lines",
        "_mark",
        "_messages",
        "_ordinary",
        "_pos",
        "framing",
    )

    def __init__(self, framing: Framing = DEFAULT_FRAMING) -> None:
        self.framing = framing
        self._ordinary = _ORDINARY_ACK if framing.i3 >= 2 else _ORDINARY_LINES
        self.reset()

    def reset(self, expect_lines: int | None = None) -> None:
        """Start a new reply."""
        self._buf = bytearray()
        self._pos = 0
        self._lines = 0
        self._expect = expect_lines
        self._messages: list[tuple[int, int]] = []
        self._end = -1  # index just past the reply's last byte, once complete
        self._mark = -1  # index of the terminator (ACK, BEL, NUL) or end of data
        self._kind = ""
        if self.framing.i3 == 0 and expect_lines == 0:
            self._complete("ok", 0, 0)

    @property
    def complete(self) -> bool:
        """True once the end of the reply has been seen."""
        return self._end >= 0

    @property
    def received(self) -> int:
        """Bytes fed into this reply so far (including any leftover)."""
        return len(self._buf)

    @property
    def leftover(self) -> bytes:
        """Bytes fed after the end of the reply."""
        return bytes(self._buf[self._end:]) if self._end >= 0 else b""

    def _complete(self, kind: str, mark: int, end: int) -> bool:
        self._kind, self._mark, self._end = kind, mark, end
        return True

    def feed(self, data: bytes) -> bool:
        """Add received bytes; True once the reply is complete."""
        if self._end >= 0:
            self._buf += data
            return True
        buf = self._buf
        buf += data
        i3, ordinary = self.framing.i3, self._ordinary
        while True:
            i = ordinary.match(buf, self._pos).end()
            if i == len(buf):
                self._pos = i
                return False
            b = buf[i]
            if b == ACK:
                return self._complete("ok", i, i + 1)
            if b == NUL:
                return self._complete("busy", i, i + 1)
            if b == BEL:
                end = self._error_end(i)
                if end < 0:
                    self._pos = i  # wait for the rest of the error text
                    return False
                return self._complete("error", i, end)
            if b == STX:
                cr = buf.find(b"\r", i + 1)
                if cr < 0:
                    self._pos = i
                    return False
                self._messages.append((i, cr + 1))
                self._pos = cr + 1
                continue
            self._pos = i + 1
            if b == CR:
                self._lines += 1
                if i3 == 0 and self._lines >= (self._expect or 1):
                    return self._complete("ok", i + 1, i + 1)
            elif i3 == 1:  # LF: a line's leading LF, or the acknowledgement
                if self._expect is None:
                    if i + 1 == len(buf):
                        return self._complete("ok", i, i + 1)
                elif self._lines >= self._expect:
                    return self._complete("ok", i, i + 1)

    def _error_end(self, bel: int) -> int:
        """Index just past an error reply starting at ``bel``, or -1 if it is not all here."""
        i6 = self.framing.i6
        if i6 in (0, 2):
            return bel + 1
        start = bel + 1
        if i6 == 3:  # <BEL><CR>ERRnnn<CR>
            if len(self._buf) <= start:
                return -1
            start += 1
        cr = self._buf.find(b"\r", start)
        return -1 if cr < 0 else cr + 1

    def finish(self, command: str) -> Reply:
        """Parse the complete reply to ``command``; raises on ERR, NUL or garbage."""
        if self._end < 0:
            raise PmacProtocolError(f"reply to {command!r} is incomplete")
        buf, mark = self._buf, self._mark
        if self._messages:
            data, messages, start = bytearray(), [], 0
            for a, b in self._messages:
                if a >= mark:
                    break
                data += buf[start:a]
                messages.append(_ascii(buf[a + 1:b - 1], command))
                start = b
            data += buf[start:mark]
        else:
            data, messages = buf[:mark], []
        if self._kind == "busy":
            raise PmacBusy(f"controller answered NUL (busy or link lost) to {command!r}")
        if self._kind == "error":
            raise PmacError(self._error_code(command), command)
        return Reply(_split_lines(data, command), messages)

    def _error_code(self, command: str) -> int:
        i6 = self.framing.i6
        if i6 in (0, 2):
            return 0  # BEL only: the controller gives no code in these modes
        start = self._mark + (2 if i6 == 3 else 1)
        if i6 == 3 and self._buf[self._mark + 1] != CR:
            raise PmacProtocolError(f"I6=3 error reply without <CR> after <BEL> to {command!r}")
        m = _ERR.fullmatch(self._buf, start, self._end - 1)
        if m is None:
            raise PmacProtocolError(
                f"malformed error reply {bytes(self._buf[self._mark:self._end])!r} to {command!r}")
        return int(m.group(1))


# The characters of a plain decimal. On a string of only these, float() succeeds exactly when
# NUMBER (which adds only an exponent) matches, with no whitespace, "_", nan or inf.
_PLAIN_CHARS = "0123456789+-."
_PLAIN = (_PLAIN_CHARS + "\r").encode()  # deleted, they leave nothing of a plain reply
_ACK_BYTE = bytes([ACK])


def plain_lines(data: bytes) -> list[str] | None:
    """The data lines of ``data`` if it is one whole reply of CR-terminated plain decimals and
    the closing ACK (I3 = 2), as the control cycle's usually is; else None. On such bytes
    ``ReplyAssembler`` gives the same lines, by a longer way."""
    if data[-1:] != _ACK_BYTE or data[:-1].translate(None, _PLAIN):
        return None
    lines = data[:-1].decode("ascii").split("\r")
    if lines.pop():  # the last line had no CR
        return None
    return lines


_PLAIN_DELETE = str.maketrans("", "", _PLAIN_CHARS)


def python_plain_floats(lines: Sequence[str]) -> list[float] | None:
    """The values of ``lines`` if every one is a plain decimal (only digits, signs, points)
    that float() reads, else None: on such text float() accepts exactly what NUMBER does, so
    no regex is needed. The reference of the compiled ``plain_floats``."""
    # Deleting the plain characters leaves only the join's separators exactly when every
    # character of every line is plain (a CR inside a line would leave one more).
    if "\r".join(lines).translate(_PLAIN_DELETE) != "\r" * (len(lines) - 1):
        return None
    try:
        return list(map(float, lines))
    except ValueError:  # e.g. "1-2", "." or an empty line
        return None


#: ``python_plain_floats``, compiled where the install built src/umac_ctrl/_pmactext.c: the
#: same values from the same conversion (docs/benchmarks.md, 2026-12-21 night).
plain_floats: Callable[[Sequence[str]], list[float] | None] = (
    python_plain_floats if text_kernels is None else text_kernels.plain_floats)


def python_fixed_line(parts: Sequence[str], values: Sequence[float], decimals: int,
                      last: int) -> str:
    """``parts[0]``, then each value to ``decimals`` places followed by the next part, then
    the integer ``last`` and the last part: a line's text with its numbers filled in, as the
    format specs ``.{decimals}f`` and ``d`` write them. The reference of the compiled
    ``fixed_line``."""
    if len(parts) != len(values) + 2:
        raise ValueError("fixed_line() needs two parts more than values")
    out = [parts[0]]
    for value, part in zip(values, parts[1:], strict=False):
        out += (f"{value:.{decimals}f}", part)
    out += (f"{last:d}", parts[-1])
    return "".join(out)


#: ``python_fixed_line``, compiled where the install built src/umac_ctrl/_pmactext.c: the
#: same text, for 0 to 4 decimals.
fixed_line: Callable[[Sequence[str], Sequence[float], int, int], str] = (
    python_fixed_line if text_kernels is None else text_kernels.fixed_line)


def _ascii(data: bytes | bytearray, command: str) -> str:
    if data.translate(None, _PRINTABLE):
        raise PmacProtocolError(f"non-printable bytes in reply to {command!r}: {bytes(data)!r}")
    return data.decode("ascii")


def _split_lines(data: bytes | bytearray, command: str) -> list[str]:
    """CR-terminated lines; LFs (line prefixes under I3 = 1 and 3) carry no data."""
    text = _ascii(data, command).replace("\n", "")
    if not text:
        return []
    lines = text.split("\r")
    if lines[-1] == "":
        lines.pop()
    return lines


class FixedReply:
    """A reply of known size (FLUSH 1, READREADY 2, WRITEBUFFER 4 bytes): same interface as the
    assembler's ``feed``/``complete``/``leftover``, for the transport's receive loop."""

    __slots__ = ("_buf", "size")

    def __init__(self, size: int) -> None:
        self.size = size
        self._buf = bytearray()

    @property
    def complete(self) -> bool:
        """True once ``size`` bytes arrived."""
        return len(self._buf) >= self.size

    @property
    def received(self) -> int:
        """Bytes fed so far."""
        return len(self._buf)

    @property
    def leftover(self) -> bytes:
        """Bytes beyond ``size``."""
        return bytes(self._buf[self.size:])

    def feed(self, data: bytes) -> bool:
        """Add received bytes; True once complete."""
        self._buf += data
        return self.complete

    def value(self) -> bytes:
        """The reply bytes."""
        return bytes(self._buf[: self.size])


# ---------------------------------------------------------------------------------------------
# Numbers

# Unambiguous on purpose: in "[0-9]+\.?[0-9]*" a run of digits splits in n ways, and a regex
# over a whole cycle reply then backtracks through the product of them (exponential time for
# a reply of long digit runs with one bad value at the end).
NUMBER = re.compile(r"[+-]?(?:[0-9]+(?:\.[0-9]*)?|\.[0-9]+)(?:[eE][+-]?[0-9]{1,2})?")
_HEX = re.compile(r"\$?[0-9A-Fa-f]{1,16}")


def parse_number(text: str, what: str = "value") -> float:
    """A decimal number as the controller prints it; anything else (nan, inf, '1_0', '0x1',
    overflow) raises PmacProtocolError. Never returns a non-finite float."""
    s = text.strip()
    if NUMBER.fullmatch(s) is None:
        raise PmacProtocolError(f"{what}: not a number: {text!r}")
    x = float(s)
    if not math.isfinite(x):
        raise PmacProtocolError(f"{what}: out of range: {text!r}")
    return x


def parse_hex(text: str, what: str = "status") -> int:
    """A hexadecimal word as in ``#n?`` / ``&n??`` replies (optional '$')."""
    s = text.strip()
    if _HEX.fullmatch(s) is None:
        raise PmacProtocolError(f"{what}: not a hex word: {text!r}")
    return int(s.lstrip("$"), 16)
