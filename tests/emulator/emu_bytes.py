"""Hand-written request bytes (docs/PMAC.md) and reply readers for the emulator tests."""

from __future__ import annotations

import socket
import struct

HEADER = struct.Struct(">BBHHH")  # written out here, not taken from the client


def packet(request: int, data: bytes = b"", *, rtype: int = 0x40, value: int = 0,
           index: int = 0, length: int | None = None) -> bytes:  # fmt: skip
    """An Ethernet request packet built by hand from docs/PMAC.md "Ethernet packets"."""
    n = len(data) if length is None else length
    return HEADER.pack(rtype, request, value, index, n) + data


def getresponse(text: str) -> bytes:
    return packet(0xBF, text.encode())


def address(endpoint: str) -> tuple[str, int]:
    host, port = endpoint.rsplit(":", 1)
    return host, int(port)


def recv_until(sock: socket.socket, done, limit: int = 1 << 16) -> bytes:
    """Read from a stream socket until ``done(data)`` is true."""
    data = b""
    while not done(data):
        chunk = sock.recv(limit)
        if not chunk:
            break
        data += chunk
    return data


def ends_reply(data: bytes) -> bool:
    """docs/PMAC.md's end-of-reply rule: ACK or LF, or the first CR after a BEL or STX."""
    if not data:
        return False
    if data[-1:] in (b"\x06", b"\n"):
        return True
    return data[-1:] == b"\r" and (b"\x07" in data or b"\x02" in data)
