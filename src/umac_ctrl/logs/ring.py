"""Single-producer/single-consumer rings of fixed-size records in shared memory.

The memory is an anonymous memfd (or an unlinked temporary file where memfd does not exist),
mapped by both processes and handed to the writer process as an inherited descriptor: there is
no name to clean up and no resource-tracker process, and nothing is left behind if either side
is killed.

Each side owns its own counters: the producer writes ``written`` and ``dropped``, the consumer
writes ``read``; each is one aligned 8-byte store. The producer fills a slot before it advances
``written``, and CPython issues those stores in program order; x86-64 keeps stores in order, so
the consumer never sees a slot before its contents. (A weakly ordered CPU such as ARM would
need a fence that Python cannot express; this service targets x86-64 PCs.)
"""

from __future__ import annotations

import mmap
import os
import struct
import tempfile
from dataclasses import dataclass

import numpy as np

_HEADER = 128  # written/dropped in the first cache line, read in the second
_WRITTEN, _DROPPED, _READ = 0, 1, 8  # int64 indices into the header
_LEN = struct.Struct("<I")


@dataclass(frozen=True)
class RingSpec:
    """What the consumer process needs to map a ring: inherited fd and geometry."""

    fd: int
    capacity: int
    record_size: int


def _anonymous_fd(size: int) -> int:
    if hasattr(os, "memfd_create"):
        fd = os.memfd_create("umac_ctrl-log-ring")
    else:
        with tempfile.TemporaryFile() as fh:
            fd = os.dup(fh.fileno())
    os.ftruncate(fd, size)
    return fd


class Ring:
    """A ring of ``capacity`` records of ``record_size`` bytes.

    Create it with ``Ring.create`` in the producer, map it with ``Ring.attach(spec)`` in the
    consumer. ``put_row``/``drain_rows`` treat each slot as a row of ``record_size // 8``
    float64; ``put_bytes``/``drain_bytes`` carry length-prefixed byte records. The ring owns
    its descriptor and closes it in ``close``.
    """

    def __init__(self, fd: int, capacity: int, record_size: int) -> None:
        if capacity < 1 or record_size < 8 or record_size % 8:
            raise ValueError("ring capacity must be >= 1 and record_size a multiple of 8")
        self.capacity = capacity
        self.record_size = record_size
        self._fd = fd
        self._map = mmap.mmap(fd, _HEADER + capacity * record_size)
        self._counters = np.frombuffer(self._map, dtype=np.int64, count=_HEADER // 8)
        self._slots = np.frombuffer(self._map, dtype=np.uint8, offset=_HEADER).reshape(
            capacity, record_size
        )
        self._rows = self._slots.view(np.float64)

    @classmethod
    def create(cls, capacity: int, record_size: int) -> Ring:
        """A new zeroed ring in fresh anonymous shared memory."""
        fd = _anonymous_fd(_HEADER + capacity * record_size)
        try:
            return cls(fd, capacity, record_size)
        except BaseException:
            os.close(fd)
            raise

    @classmethod
    def attach(cls, spec: RingSpec) -> Ring:
        """Map the ring described by ``spec`` (in the consumer process)."""
        return cls(spec.fd, spec.capacity, spec.record_size)

    @property
    def spec(self) -> RingSpec:
        """The description to hand to the consumer (its fd must be inherited)."""
        return RingSpec(self._fd, self.capacity, self.record_size)

    # ---- counters ---------------------------------------------------------------------------

    @property
    def written(self) -> int:
        """Records published by the producer so far."""
        return int(self._counters[_WRITTEN])

    @property
    def dropped(self) -> int:
        """Records the producer could not publish because the ring was full."""
        return int(self._counters[_DROPPED])

    @property
    def read(self) -> int:
        """Records released by the consumer so far."""
        return int(self._counters[_READ])

    def has_room(self) -> bool:
        """True if a put would succeed now."""
        return self.written - self.read < self.capacity

    # ---- float64 rows -------------------------------------------------------------------------

    def put_row(self, row: np.ndarray) -> bool:
        """Copy ``row`` (record_size // 8 float64) into the next slot; False (and a counted
        drop) if the ring is full. Never blocks."""
        counters = self._counters
        written = counters[_WRITTEN]
        if written - counters[_READ] >= self.capacity:
            counters[_DROPPED] += 1
            return False
        np.copyto(self._rows[written % self.capacity], row)
        counters[_WRITTEN] = written + 1
        return True

    def drain_rows(self, limit: int | None = None) -> np.ndarray:
        """Copy out up to ``limit`` pending rows (oldest first) and release their slots."""
        start = int(self._counters[_READ])
        count = int(self._counters[_WRITTEN]) - start
        if limit is not None:
            count = min(count, limit)
        first = start % self.capacity
        idx = np.arange(first, first + count) % self.capacity
        out = self._rows[idx]  # fancy indexing copies, so the slots can be released at once
        self._counters[_READ] = start + count
        return out

    # ---- byte records -------------------------------------------------------------------------

    def put_bytes(self, data: bytes) -> bool:
        """Publish one byte record; False (and a counted drop) if full. Never blocks.

        Raises ValueError if ``data`` cannot fit one slot.
        """
        if len(data) + _LEN.size > self.record_size:
            raise ValueError(f"record of {len(data)} bytes exceeds the slot size")
        counters = self._counters
        written = int(counters[_WRITTEN])
        if written - int(counters[_READ]) >= self.capacity:
            counters[_DROPPED] += 1
            return False
        slot = self._slots[written % self.capacity]
        slot[: _LEN.size] = np.frombuffer(_LEN.pack(len(data)), dtype=np.uint8)
        slot[_LEN.size : _LEN.size + len(data)] = np.frombuffer(data, dtype=np.uint8)
        counters[_WRITTEN] = written + 1
        return True

    def drain_bytes(self) -> list[bytes]:
        """Every pending byte record, oldest first; their slots are released."""
        start = int(self._counters[_READ])
        end = int(self._counters[_WRITTEN])
        out = []
        for k in range(start, end):
            slot = self._slots[k % self.capacity]
            (size,) = _LEN.unpack(slot[: _LEN.size].tobytes())
            out.append(slot[_LEN.size : _LEN.size + size].tobytes())
        self._counters[_READ] = end
        return out

    def close(self) -> None:
        """Unmap the ring and close its descriptor. Idempotent."""
        if self._map.closed:
            return
        # The numpy views export the map's buffer; they must go before the map can close.
        del self._counters, self._slots, self._rows
        self._map.close()
        os.close(self._fd)
