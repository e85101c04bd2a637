"""The endpoints the emulator's I/O thread waits on, read-ready only, in ``select(2)``.

``select`` because its timeout has microseconds, where ``poll`` and ``epoll`` round up to a
millisecond (a servo tick is 443 us). ``selectors.SelectSelector`` does the same, but builds two
frozensets and a list of keys for every wake-up: every cycle's request paid 1.5 us for it.
"""

from __future__ import annotations

import select
from typing import Any


class Readers:
    """File objects (sockets, or fds as ints) with their data, and which of them are readable."""

    def __init__(self) -> None:
        self._fds: list[int] = []
        self._entries: dict[int, tuple[Any, Any]] = {}  # fd -> (file object, data)

    def register(self, fileobj: Any, data: Any) -> None:
        fd = fileobj if isinstance(fileobj, int) else fileobj.fileno()
        if fd in self._entries:
            raise KeyError(f"fd {fd} is already registered")
        self._entries[fd] = (fileobj, data)
        self._fds.append(fd)

    def unregister(self, fileobj: Any) -> None:
        """Forget ``fileobj`` (before it is closed: a closed socket has no fd to find it by)."""
        fd = fileobj if isinstance(fileobj, int) else fileobj.fileno()
        del self._entries[fd]
        self._fds.remove(fd)

    def select(self, timeout: float) -> list[tuple[Any, Any]]:
        """(file object, data) of each readable one, waiting at most ``timeout`` s (>= 0)."""
        ready, _w, _x = select.select(self._fds, (), (), timeout)  # retried on EINTR (PEP 475)
        entries = self._entries
        return [entries[fd] for fd in ready]

    def close(self) -> None:
        self._entries.clear()
        self._fds.clear()
