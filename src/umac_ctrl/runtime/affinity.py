"""Which CPU the loop runs on, and keeping other processes on or off it.

On a two-core VM the placement of the three processes of a dry-run decides the miss rate more
than any code path (docs/benchmarks.md, 2026-12-17 night): a wake-up across vCPUs can cost
hundreds of microseconds, and whatever runs beside the loop delays it. So the loop takes one
CPU, the log writer is kept off it, and the emulator — which only ever works while the loop
waits for its reply, and the other way round — takes turns with the loop on the same CPU.
With SCHED_FIFO the loop is placed by the scheduler instead (``realtime.loop_cpu``).
"""

from __future__ import annotations

import os

#: ``loop.realtime.cpu`` value that picks the CPU here (:func:`resolve_cpu`).
AUTO = "auto"


def allowed_cpus(pid: int = 0) -> set[int]:
    """The CPUs process (or thread) ``pid`` may run on; 0 is the caller."""
    return set(os.sched_getaffinity(pid))


def resolve_cpu(setting: int | str | None, allowed: set[int] | None = None) -> int | None:
    """The loop's CPU for a ``loop.realtime.cpu`` setting: an int is itself, None is none,
    ``auto`` the highest of the ``allowed`` CPUs (default: the caller's) when there are two or
    more — CPU 0 usually takes more of the system's interrupts — and none on one CPU."""
    if setting != AUTO:
        return None if setting is None else int(setting)
    cpus = allowed_cpus() if allowed is None else allowed
    return max(cpus) if len(cpus) >= 2 else None


def threads_of(pid: int) -> list[int]:
    """The thread ids of process ``pid`` (Linux /proc)."""
    return [int(tid) for tid in os.listdir(f"/proc/{pid}/task")]


def pin_process(pid: int, cpus: set[int]) -> None:
    """Restrict every thread of process ``pid`` to ``cpus``; raises OSError if refused."""
    if not cpus:
        raise OSError(f"no CPU left for process {pid}")
    for tid in threads_of(pid):
        os.sched_setaffinity(tid, cpus)
