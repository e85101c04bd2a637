"""When a request reached the emulator: the kernel's receive time stamp of its bytes.

A PMAC answers from its servo state at the moment a request arrives. Beside its host on one
CPU the emulator reads a request only once the host gives the CPU up, 20-40 us after the
request arrived (docs/EMULATOR.md, Clocks); a servo tick that came due in between is after the
arrival, and the reply need not wait for it. ``SO_TIMESTAMPNS`` has the kernel stamp every
packet it receives on a socket (on the wall clock); :func:`arrival` turns the stamp into
``time.monotonic()``, the servo clock's time base.
"""

from __future__ import annotations

import socket
import struct
import sys
import time

#: Linux's SO_TIMESTAMPNS (asm-generic/socket.h), which Python's socket module does not name;
#: its control messages carry the same number.
SO_TIMESTAMPNS = 35
#: Room for the one control message: a struct timespec.
ANCILLARY_SIZE = socket.CMSG_SPACE(16)
_TIMESPEC = struct.Struct("qq")


def enable(sock: socket.socket) -> bool:
    """Have the kernel stamp what ``sock`` receives; False where it cannot (not Linux)."""
    if not sys.platform.startswith("linux"):
        return False
    try:
        sock.setsockopt(socket.SOL_SOCKET, SO_TIMESTAMPNS, 1)
    except OSError:
        return False
    return True


def arrival(ancdata: list[tuple[int, int, bytes]]) -> float | None:
    """The ``time.monotonic()`` at which the bytes of a ``recvmsg`` arrived, from its control
    messages; None without a stamp. Never later than now (the wall clock may be stepped)."""
    for level, kind, data in ancdata:
        if level == socket.SOL_SOCKET and kind == SO_TIMESTAMPNS and len(data) >= 16:
            sec, nsec = _TIMESPEC.unpack_from(data)
            age = time.time() - (sec + nsec * 1e-9)  # how long ago, on the clock it was stamped
            return time.monotonic() - max(age, 0.0)
    return None
