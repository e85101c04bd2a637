"""The loop thread's EEVDF time slice: set on this (>= 6.12) kernel without privileges, put
back by restore, refused with a reason out of bounds; never raised from apply_realtime."""

from __future__ import annotations

import threading

import pytest

from umac_ctrl.runtime import timeslice
from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime


def _supported() -> bool:
    try:
        return timeslice.slice_ns() > 0
    except OSError:
        return False


needs_slices = pytest.mark.skipif(not _supported(), reason="this kernel keeps no slice per thread")


def _in_thread(fn):
    """Run ``fn`` in a fresh thread (a slice is per thread) and return what it returned."""
    out: list = []
    t = threading.Thread(target=lambda: out.append(fn()))
    t.start()
    t.join()
    return out[0]


@needs_slices
def test_a_slice_is_set_reported_and_restored():
    def work():
        before = timeslice.slice_ns()
        setup = apply_realtime(RealtimeOptions(slice_us=100, gc_freeze=False))
        during = timeslice.slice_ns()
        setup.restore()
        return before, setup.applied, during, timeslice.slice_ns()

    before, applied, during, after = _in_thread(work)
    assert applied == ["time slice 100 us"] and during == 100_000 and after == before


@pytest.mark.parametrize("us", [99, 100_001])
def test_out_of_bounds_is_refused(us):
    with pytest.raises(ValueError, match="time slice"):
        timeslice.set_slice_ns(us * 1000)
    setup = _in_thread(lambda: apply_realtime(RealtimeOptions(slice_us=us, gc_freeze=False)))
    assert setup.applied == [] and setup.refused[0].startswith(f"time slice {us} us")


def test_an_unknown_machine_is_refused_not_crashed(monkeypatch):
    monkeypatch.setattr(timeslice, "_SYSCALLS", {})
    setup = _in_thread(lambda: apply_realtime(RealtimeOptions(slice_us=100, gc_freeze=False)))
    assert setup.applied == [] and "no syscall number" in setup.refused[0]
