"""The C library, for the few system calls Python's os module does not wrap."""

from __future__ import annotations

import ctypes
import ctypes.util


def libc() -> ctypes.CDLL:
    """The process's C library, with ``ctypes.get_errno()`` kept after each call."""
    return ctypes.CDLL(ctypes.util.find_library("c") or "libc.so.6", use_errno=True)
