"""The Ethernet (ACC-54E style) request protocol of docs/PMAC.md, one session per host connection.

A request is the 8-byte header (RequestType, Request, wValue, wIndex, wLength; big-endian)
plus, for host→PMAC requests (0x40), wLength data bytes; PMAC→host requests (0xC0) carry no
data and wLength is the reply size wanted. Replies have no header and are at most 1400
bytes: a longer response is cut there without its terminator and the rest waits for
READREADY / GETBUFFER. Bad requests get ``<BEL>ERR003<CR>`` (unknown code or argument) or
``<BEL>ERR004<CR>`` (framing), whatever I6 says, so that a host never waits for nothing.
"""

from __future__ import annotations

import struct
from typing import TYPE_CHECKING

from hil_sim.dpram import DpramError
from hil_sim.framing import frame_reply, frame_unsolicited
from hil_sim.interpreter import Port
from umac_ctrl.pmac.wire import (
    ACK,
    CR,
    FLUSH_ACK,
    HEADER,
    HEADER_SIZE,
    LF,
    MAX_REPLY_PACKET,
    MAX_REQUEST_DATA,
    VR_DOWNLOAD,
    VR_UPLOAD,
    WRITEBUFFER_ERROR,
    WRITEBUFFER_OK,
    Request,
)

if TYPE_CHECKING:
    from hil_sim.core import Core

ERR_UNKNOWN = b"\x07ERR003\r"
ERR_FRAMING = b"\x07ERR004\r"
_ONE = bytes([FLUSH_ACK])
_U32 = struct.Struct(">I")


class FramingError(ValueError):
    """A byte stream that is not a sequence of well-formed requests."""


def request_size(buffer: bytes | bytearray) -> int | None:
    """Bytes the request at the start of ``buffer`` needs, None if the header is incomplete.

    Raises FramingError for a header no PMAC host sends (bad RequestType, oversized data).
    """
    if len(buffer) < HEADER_SIZE:
        return None
    rtype, _req, _value, _index, length = HEADER.unpack_from(buffer)
    if rtype == VR_UPLOAD:
        return HEADER_SIZE
    if rtype != VR_DOWNLOAD:
        raise FramingError(f"RequestType 0x{rtype:02X}")
    if length > MAX_REQUEST_DATA:
        raise FramingError(f"wLength {length} > {MAX_REQUEST_DATA}")
    return HEADER_SIZE + length


class EthernetSession:
    """One host's view: its addressed motor / coordinate system and its pending response."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.port = Port()
        self.pending = bytearray()
        self.ip = bytes([127, 0, 0, 1])

    def handle(self, packet: bytes) -> bytes:
        """The reply bytes to one complete request packet."""
        if len(packet) < HEADER_SIZE:
            return ERR_FRAMING
        rtype, req, value, index, length = HEADER.unpack_from(packet)
        data = packet[HEADER_SIZE:]
        if rtype == VR_DOWNLOAD:
            if len(data) < length or length > MAX_REQUEST_DATA:
                return ERR_FRAMING
            data = data[:length]
        elif rtype != VR_UPLOAD:
            return ERR_FRAMING
        handler = _HANDLERS.get(req)  # IntEnum keys: the raw code finds its handler
        if handler is None:
            return ERR_UNKNOWN
        return handler(self, rtype, value, index, length, bytes(data))

    # ------------------------------------------------------------------ text responses
    def _framed(self, lines: list[str], error: int | None) -> bytes:
        iv = self.core.state.ivars
        return frame_reply(lines, error, int(iv.get(3, 1)), int(iv.get(6, 1)))

    def _respond(self, text: bytes) -> bytes:
        """Send up to 1400 bytes now; keep the rest for READREADY / GETBUFFER."""
        self.pending.clear()
        if len(text) <= MAX_REPLY_PACKET:
            return text
        self.pending += text[MAX_REPLY_PACKET:]
        return text[:MAX_REPLY_PACKET]

    def _run_text(self, data: bytes) -> bytes:
        text = data.rstrip(b"\x00").decode("latin-1")
        if "\r" not in text and "\n" not in text:  # one line: the cycle's, every cycle
            lines, error = self.core.run_line(self.port, text if text.strip() else "")
            return self._framed(lines, error)
        out = bytearray()
        lines_in = [ln for ln in text.replace("\n", "\r").split("\r") if ln.strip()] or [""]
        for line in lines_in:
            lines, error = self.core.run_line(self.port, line)
            out += self._framed(lines, error)
            if error is not None:
                break
        return bytes(out)

    def _take_pending(self, limit: int) -> bytes:
        if not self.pending:
            return self._framed([], None) or bytes([ACK])
        n = min(limit, MAX_REPLY_PACKET)
        chunk = bytes(self.pending[:n])
        del self.pending[:n]
        return chunk

    def _getline(self) -> bytes:
        if not self.pending and self.core.unsolicited:
            i64 = int(self.core.state.ivars.get(64, 0))
            return frame_unsolicited(self.core.unsolicited.popleft(), i64)
        for i, b in enumerate(self.pending):
            if b in (CR, ACK, LF):
                chunk = bytes(self.pending[: i + 1])
                del self.pending[: i + 1]
                return chunk
        return self._take_pending(MAX_REPLY_PACKET)


def _sendline(s: EthernetSession, rtype: int, value: int, index: int, length: int,
              data: bytes) -> bytes:  # fmt: skip
    s.pending[:] = s._run_text(data)
    return _ONE


def _getline(s: EthernetSession, rtype: int, value: int, index: int, length: int,
             data: bytes) -> bytes:  # fmt: skip
    return s._getline()


def _flush(s: EthernetSession, rtype: int, value: int, index: int, length: int,
           data: bytes) -> bytes:  # fmt: skip
    s.pending.clear()
    return _ONE


def _getmem(s: EthernetSession, rtype: int, value: int, index: int, length: int,
            data: bytes) -> bytes:  # fmt: skip
    # wLength is 1..1400 (docs/PMAC.md "Ethernet packets"): 0 is a bad argument like any other, not
    # an empty reply, which a UDP host would wait for in vain.
    if not 0 < length <= MAX_REPLY_PACKET:
        return ERR_UNKNOWN
    try:
        return s.core.dpram.read(value, length)
    except DpramError:
        return ERR_UNKNOWN


def _setmem(s: EthernetSession, rtype: int, value: int, index: int, length: int,
            data: bytes) -> bytes:  # fmt: skip
    try:
        s.core.dpram.write(value, data)
    except DpramError:
        return ERR_UNKNOWN
    return _ONE


def _setbit(s: EthernetSession, rtype: int, value: int, index: int, length: int,
            data: bytes) -> bytes:  # fmt: skip
    if len(data) != 4:
        return ERR_UNKNOWN
    (mask,) = _U32.unpack(data)
    try:
        if index:  # OR
            s.core.dpram.update_bits(value, mask, 0)
        else:  # AND
            s.core.dpram.update_bits(value, 0, ~mask & 0xFFFFFFFF)
    except DpramError:
        return ERR_UNKNOWN
    return _ONE


def _setbits(s: EthernetSession, rtype: int, value: int, index: int, length: int,
             data: bytes) -> bytes:  # fmt: skip
    if len(data) != 8:
        return ERR_UNKNOWN
    set_mask, clear_mask = struct.unpack(">II", data)
    try:
        s.core.dpram.update_bits(value, set_mask, clear_mask)
    except DpramError:
        return ERR_UNKNOWN
    return _ONE


def _getresponse(s: EthernetSession, rtype: int, value: int, index: int, length: int,
                 data: bytes) -> bytes:  # fmt: skip
    return s._respond(s._run_text(data))


def _readready(s: EthernetSession, rtype: int, value: int, index: int, length: int,
               data: bytes) -> bytes:  # fmt: skip
    return b"\x01\x00" if s.pending else b"\x00\x00"


def _ctrl_response(s: EthernetSession, rtype: int, value: int, index: int, length: int,
                   data: bytes) -> bytes:  # fmt: skip
    # Hosts disagree on which byte of wValue carries the character: accept either.
    code = value & 0xFF or value >> 8
    if code == 0x18:  # ^X: cancel the pending output
        s.pending.clear()
    lines = s.core.interpreter.run_control(s.port, code)
    return s._respond(s._framed(lines, None))


def _getbuffer(s: EthernetSession, rtype: int, value: int, index: int, length: int,
               data: bytes) -> bytes:  # fmt: skip
    return s._take_pending(length or MAX_REPLY_PACKET)


def _writebuffer(s: EthernetSession, rtype: int, value: int, index: int, length: int,
                 data: bytes) -> bytes:  # fmt: skip
    # Line numbers count the non-empty lines of this packet from 1; "bytes 1..0, MSB first"
    # is read as byte 1 = most significant, as the client reads it **[unconfirmed]**.
    lines = [ln for ln in data.decode("latin-1").split("\x00") if ln.strip()]
    for number, line in enumerate(lines, start=1):
        _out, error = s.core.run_line(s.port, line)
        if error is not None:
            return bytes([number & 0xFF, number >> 8 & 0xFF, error, WRITEBUFFER_ERROR])
    return bytes([0, 0, 0, WRITEBUFFER_OK])


def _ipaddress(s: EthernetSession, rtype: int, value: int, index: int, length: int,
               data: bytes) -> bytes:  # fmt: skip
    if rtype == VR_DOWNLOAD:
        if len(data) != 4:
            return ERR_UNKNOWN
        s.ip = data
    return s.ip


_HANDLERS = {
    Request.SENDLINE: _sendline,
    Request.GETLINE: _getline,
    Request.FLUSH: _flush,
    Request.GETMEM: _getmem,
    Request.SETMEM: _setmem,
    Request.SETBIT: _setbit,
    Request.SETBITS: _setbits,
    Request.GETRESPONSE: _getresponse,
    Request.READREADY: _readready,
    Request.CTRL_RESPONSE: _ctrl_response,
    Request.GETBUFFER: _getbuffer,
    Request.WRITEBUFFER: _writebuffer,
    Request.IPADDRESS: _ipaddress,
}
