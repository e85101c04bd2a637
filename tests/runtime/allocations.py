"""Measure memory that code in given source files keeps allocated across many calls."""

from __future__ import annotations

import tracemalloc
from collections.abc import Callable
from pathlib import Path

import umac_ctrl

SRC = Path(umac_ctrl.__file__).resolve().parent


def retained_bytes(step: Callable[[], object], cycles: int, under: Path = SRC) -> int:
    """Bytes allocated by files under ``under`` during ``cycles`` calls and still held after.

    A loop that allocates per cycle and keeps it (lists growing, caches) shows up here; so does
    anything surviving from the calls. Temporaries freed within a call do not.
    """
    for _ in range(50):  # warm-up: lazily created buffers and numpy's caches
        step()
    tracemalloc.start()
    try:
        before = tracemalloc.take_snapshot()
        for _ in range(cycles):
            step()
        after = tracemalloc.take_snapshot()
    finally:
        tracemalloc.stop()
    prefix = str(under)
    return sum(
        d.size_diff
        for d in after.compare_to(before, "filename")
        if d.size_diff > 0 and d.traceback[0].filename.startswith(prefix)
    )
