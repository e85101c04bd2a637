"""Real-time set-up of the loop thread: each measure applied when permitted, reported, undoable.

Nothing here raises for lack of privilege: a refused measure is recorded with its reason and a
warning is logged, and the loop runs anyway (slower to wake, that is all).
"""

from __future__ import annotations

import ctypes
import gc
import logging
import os
import threading
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from umac_ctrl.runtime.affinity import AUTO, resolve_cpu
from umac_ctrl.runtime.cpulatency import DEVICE, LatencyRequest
from umac_ctrl.runtime.libc import libc as _libc
from umac_ctrl.runtime.timeslice import MAX_SLICE_NS, MIN_SLICE_NS, set_slice_ns

log = logging.getLogger(__name__)

_MCL_CURRENT = 1
_MCL_FUTURE = 2
_PR_SET_TIMERSLACK = 29
_PR_GET_TIMERSLACK = 30


@dataclass(frozen=True)
class RealtimeOptions:
    """What to apply; the fields of config ``loop.realtime`` (``cpu`` resolved: an int or
    None, see :func:`loop_cpu`)."""

    sched_fifo: bool = False
    priority: int = 80
    cpu: int | None = None
    mlockall: bool = False
    gc_freeze: bool = True
    timer_slack_ns: int | None = None
    slice_us: int | None = None
    cpu_latency_us: int | None = None

    @classmethod
    def from_config(cls, realtime) -> RealtimeOptions:
        """From ``cfg.loop.realtime``."""
        return cls(
            sched_fifo=bool(realtime.sched_fifo),
            priority=int(realtime.priority),
            cpu=loop_cpu(realtime),
            mlockall=bool(realtime.mlockall),
            gc_freeze=bool(realtime.gc_freeze),
            timer_slack_ns=(
                None if realtime.timer_slack_ns is None else int(realtime.timer_slack_ns)
            ),
            slice_us=None if realtime.slice_us is None else int(realtime.slice_us),
            cpu_latency_us=(
                None if realtime.cpu_latency_us is None else int(realtime.cpu_latency_us)
            ),
        )


@dataclass
class RealtimeSetup:
    """What was applied and refused, and how to undo it (``restore``)."""

    applied: list[str] = field(default_factory=list)
    refused: list[str] = field(default_factory=list)
    cpu: int | None = None  # the CPU the loop thread was pinned to
    _undo: list[Callable[[], None]] = field(default_factory=list, repr=False)

    def restore(self) -> None:
        """Undo everything applied, in reverse order; safe to call twice."""
        while self._undo:
            undo = self._undo.pop()
            try:
                undo()
            except OSError as exc:  # e.g. the old policy is no longer permitted
                log.warning("real-time: could not undo a setting: %s", exc)

    def report(self) -> dict[str, list[str]]:
        return {"applied": list(self.applied), "refused": list(self.refused)}

    def _refuse(self, what: str, why: object) -> None:
        self.refused.append(f"{what}: {why}")
        log.warning("real-time: %s refused (%s); running without it", what, why)


def fifo_refusal(priority: int) -> str | None:
    """Try SCHED_FIFO in a thread of its own (the policy is per thread): None if permitted."""
    if not hasattr(os, "sched_setscheduler"):
        return "not supported on this platform"
    result: list[str | None] = []

    def attempt() -> None:
        try:
            os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
            result.append(None)
        except (OSError, ValueError) as exc:
            result.append(str(exc))

    probe = threading.Thread(target=attempt, name="fifo-probe")
    probe.start()
    probe.join()
    return result[0]


def fifo_granted(realtime) -> bool:
    """Whether config ``loop.realtime`` asks for SCHED_FIFO and this process may have it."""
    return bool(realtime.sched_fifo) and fifo_refusal(int(realtime.priority)) is None


def loop_cpu(realtime) -> int | None:
    """The CPU to pin the loop to for config ``loop.realtime``: an int is itself, ``auto``
    the choice of ``resolve_cpu`` — but none when the loop gets SCHED_FIFO: then it and the
    emulator preempt everything else wherever they run, and left to the scheduler they missed
    fewer cycles at 1.5-2 kHz than pinned (docs/benchmarks.md, 2026-12-17 night)."""
    if realtime.cpu == AUTO and fifo_granted(realtime):
        return None
    return resolve_cpu(realtime.cpu)


def _sched_fifo(setup: RealtimeSetup, priority: int) -> None:
    what = f"SCHED_FIFO priority {priority}"
    if not hasattr(os, "sched_setscheduler"):
        setup._refuse(what, "not supported on this platform")
        return
    old_policy = os.sched_getscheduler(0)
    old_param = os.sched_getparam(0)
    try:
        os.sched_setscheduler(0, os.SCHED_FIFO, os.sched_param(priority))
    except (OSError, ValueError) as exc:
        setup._refuse(what, f"{exc} (needs root or CAP_SYS_NICE and LimitRTPRIO)")
        return
    setup.applied.append(what)
    setup._undo.append(lambda: os.sched_setscheduler(0, old_policy, old_param))


def _affinity(setup: RealtimeSetup, cpu: int) -> None:
    what = f"CPU affinity {cpu}"
    old = os.sched_getaffinity(0)
    try:
        os.sched_setaffinity(0, {cpu})
    except (OSError, ValueError) as exc:
        setup._refuse(what, exc)
        return
    setup.applied.append(what)
    setup.cpu = cpu
    setup._undo.append(lambda: os.sched_setaffinity(0, old))


def _mlockall(setup: RealtimeSetup) -> None:
    libc = _libc()
    if libc.mlockall(_MCL_CURRENT | _MCL_FUTURE) != 0:
        err = ctypes.get_errno()
        setup._refuse("mlockall", f"{os.strerror(err)} (raise LimitMEMLOCK)")
        return
    setup.applied.append("mlockall(MCL_CURRENT|MCL_FUTURE)")
    setup._undo.append(libc.munlockall)


def set_timer_slack(slack_ns: int) -> int:
    """The calling thread's timer slack (``PR_SET_TIMERSLACK``; threads it starts later
    inherit it): how late the kernel may end its sleeps to batch wake-ups, 50 µs by default.
    Returns the old slack; OSError if refused."""
    libc = _libc()
    libc.prctl.restype = ctypes.c_int
    old = libc.prctl(_PR_GET_TIMERSLACK, 0, 0, 0, 0)
    if old < 0 or libc.prctl(_PR_SET_TIMERSLACK, ctypes.c_ulong(slack_ns), 0, 0, 0) != 0:
        err = ctypes.get_errno()
        raise OSError(err, os.strerror(err))
    return old


def _timer_slack(setup: RealtimeSetup, slack_ns: int) -> None:
    what = f"timer slack {slack_ns} ns"
    try:
        old = set_timer_slack(slack_ns)
    except OSError as exc:
        setup._refuse(what, exc.strerror)
        return
    setup.applied.append(what)
    setup._undo.append(lambda: set_timer_slack(old))


def _time_slice(setup: RealtimeSetup, slice_us: int) -> None:
    what = f"time slice {slice_us} us"
    try:
        old = set_slice_ns(slice_us * 1000)
    except (OSError, ValueError) as exc:
        setup._refuse(what, exc)
        return
    setup.applied.append(what)
    if MIN_SLICE_NS <= old <= MAX_SLICE_NS:
        setup._undo.append(lambda: set_slice_ns(old))


def _cpu_latency(setup: RealtimeSetup, latency_us: int, device: Path) -> None:
    what = f"CPU wake-up latency {latency_us} us"
    try:
        request = LatencyRequest(latency_us, device)
    except OSError as exc:
        setup._refuse(what, f"{exc.strerror or exc} (needs write access to {device}: root, "
                            "or the grant of config/umac-ctrl.service)")
        return
    setup.applied.append(what)
    setup._undo.append(request.release)


def _gc_freeze(setup: RealtimeSetup) -> None:
    was_enabled = gc.isenabled()
    # Collect once so that start-up garbage is not frozen, then move the survivors out of the
    # collector's reach: with gc disabled the loop never pauses for a collection.
    gc.collect()
    gc.freeze()
    gc.disable()
    setup.applied.append("gc.freeze() + gc.disable()")

    def undo() -> None:
        gc.unfreeze()
        if was_enabled:
            gc.enable()

    setup._undo.append(undo)


def apply_realtime(options: RealtimeOptions, latency_device: Path = DEVICE) -> RealtimeSetup:
    """Apply ``options`` to the calling thread/process; never raises for lack of privilege.
    The CPU-latency request goes to ``latency_device`` (umac_ctrl.runtime.cpulatency)."""
    setup = RealtimeSetup()
    if options.cpu_latency_us is not None:
        _cpu_latency(setup, options.cpu_latency_us, latency_device)
    if options.timer_slack_ns is not None:
        _timer_slack(setup, options.timer_slack_ns)
    if options.slice_us is not None:
        _time_slice(setup, options.slice_us)
    if options.cpu is not None:
        _affinity(setup, options.cpu)
    if options.mlockall:
        _mlockall(setup)
    if options.sched_fifo:
        _sched_fifo(setup, options.priority)
    if options.gc_freeze:
        _gc_freeze(setup)
    return setup
