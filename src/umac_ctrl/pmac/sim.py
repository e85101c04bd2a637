"""In-process back-end: Ethernet packets handed to a peer object (normally the emulator)."""

from __future__ import annotations

from collections import deque
from typing import Protocol

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing
from umac_ctrl.pmac.errors import PmacTimeout
from umac_ctrl.pmac.transport import EthernetTransport


class SimPeer(Protocol):
    """Anything that answers one Ethernet request packet with the raw reply bytes."""

    def handle_request(self, packet: bytes) -> bytes:
        """The reply bytes, as a TCP peer would send them (b"" = no reply)."""
        ...


class SimTransport(EthernetTransport):
    """Every request is encoded exactly as for TCP/UDP and decoded by the same codec; only the
    socket is missing. Each reply is one whole packet; an empty reply counts as a lost one."""

    datagram = True

    def __init__(self, peer: SimPeer, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.peer = peer
        self._replies: deque[bytes] = deque()

    def _send_raw(self, data: bytes, deadline: float) -> None:
        reply = self.peer.handle_request(data)
        if reply:
            self._replies.append(reply)

    def _recv_raw(self, deadline: float) -> bytes:
        if not self._replies:
            raise PmacTimeout("the in-process peer sent no reply")
        return self._replies.popleft()

    def _discard_input(self) -> int:
        n = sum(map(len, self._replies))
        self._replies.clear()
        return n

    def _resync(self) -> None:
        self._replies.clear()
        self._flush_request()

    def _close(self) -> None:
        self._replies.clear()
