"""The calling thread's time slice under Linux's EEVDF scheduler (``sched_setattr``).

Since Linux 6.12 a SCHED_OTHER thread may ask for its own slice (``sched_attr.sched_runtime``,
100 µs to 100 ms; the default is 0.75 ms × (1 + log2 of the cores), 1.4 ms on two cores), and
no privilege is needed. A thread with a shorter slice than the one running preempts it when it
wakes; with the default slice a woken loop may wait for the other process's slice to end. On a
2-core VM with a busy process on the same core, a thread that sleeps until 200 µs before each
1-kHz deadline woke up to 2.2 ms late with the default slice and at most 2 µs late with 100 µs
(docs/benchmarks.md). Older kernels ignore the field: ``set_slice_ns`` then raises.
"""

from __future__ import annotations

import ctypes
import os

from umac_ctrl.runtime.libc import libc as _libc

_SYSCALLS = {"x86_64": (314, 315), "aarch64": (274, 275)}  # (setattr, getattr)
MIN_SLICE_NS = 100_000  # the kernel's bounds for a custom slice
MAX_SLICE_NS = 100_000_000


class _SchedAttr(ctypes.Structure):
    _fields_ = [  # struct sched_attr, SCHED_ATTR_SIZE_VER1 (include/uapi/linux/sched/types.h)
        ("size", ctypes.c_uint32),
        ("sched_policy", ctypes.c_uint32),
        ("sched_flags", ctypes.c_uint64),
        ("sched_nice", ctypes.c_int32),
        ("sched_priority", ctypes.c_uint32),
        ("sched_runtime", ctypes.c_uint64),
        ("sched_deadline", ctypes.c_uint64),
        ("sched_period", ctypes.c_uint64),
        ("sched_util_min", ctypes.c_uint32),
        ("sched_util_max", ctypes.c_uint32),
    ]


def _syscalls() -> tuple[int, int]:
    machine = os.uname().machine
    if machine not in _SYSCALLS:
        raise OSError(f"sched_setattr: no syscall number known for {machine}")
    return _SYSCALLS[machine]


def _get(libc: ctypes.CDLL) -> _SchedAttr:
    attr = _SchedAttr()
    if libc.syscall(_syscalls()[1], 0, ctypes.byref(attr), ctypes.sizeof(attr), 0) != 0:
        raise OSError(ctypes.get_errno(), f"sched_getattr: {os.strerror(ctypes.get_errno())}")
    return attr


def slice_ns() -> int:
    """The calling thread's time slice in ns (0 where the kernel keeps none per thread)."""
    return int(_get(_libc()).sched_runtime)


def set_slice_ns(ns: int) -> int:
    """Ask for a time slice of ``ns`` for the calling thread, keeping its policy and nice
    value; returns the slice it had. Raises OSError if refused or if the kernel ignores it."""
    if not MIN_SLICE_NS <= ns <= MAX_SLICE_NS:
        raise ValueError(f"a time slice is {MIN_SLICE_NS}..{MAX_SLICE_NS} ns, got {ns}")
    libc = _libc()
    attr = _get(libc)
    old = int(attr.sched_runtime)
    attr.size = ctypes.sizeof(attr)
    attr.sched_flags = 0
    attr.sched_runtime = ns
    if libc.syscall(_syscalls()[0], 0, ctypes.byref(attr), 0) != 0:
        raise OSError(ctypes.get_errno(), f"sched_setattr: {os.strerror(ctypes.get_errno())}")
    if int(_get(libc).sched_runtime) != ns:
        raise OSError("this kernel keeps no time slice per thread (EEVDF slices: Linux >= 6.12)")
    return old
