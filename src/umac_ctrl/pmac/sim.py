"""In-process back-end: Ethernet packets handed to a peer object (normally the emulator).

The peer is either a plain :class:`SimPeer` (every reply arrives at once, waiting costs no
time) or a :class:`SimLink`, a wire with its own clock (normally the stepped runs' virtual
clock): each reply packet has an arrival time, receiving waits on that clock, and a reply
that has not arrived by the request's deadline is a timeout at the deadline of that clock —
exactly what a socket does in real time.
"""

from __future__ import annotations

import heapq
import itertools
from typing import NamedTuple, Protocol, runtime_checkable

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing
from umac_ctrl.pmac.errors import PmacTimeout
from umac_ctrl.pmac.transport import EthernetTransport


class SimPeer(Protocol):
    """Anything that answers one Ethernet request packet with the raw reply bytes."""

    def handle_request(self, packet: bytes) -> bytes:
        """The reply bytes, as a TCP peer would send them (b"" = no reply)."""
        ...


class Delivery(NamedTuple):
    """One reply packet and the link time (s) at which it reaches the host."""

    at: float
    data: bytes


@runtime_checkable
class SimLink(Protocol):
    """A wire to an in-process peer that keeps its own time."""

    def now(self) -> float:
        """The link's current time in seconds."""
        ...

    def wait_until(self, t: float) -> None:
        """Let the link's time run to ``t`` (no-op when already there)."""
        ...

    def send(self, packet: bytes) -> list[Delivery]:
        """Hand ``packet`` to the peer; the reply packets it will deliver (none: lost)."""
        ...


class InstantLink:
    """A :class:`SimPeer` as a link whose replies arrive at once; its clock moves only when
    waited on, so a wait costs no real time and a deadline still comes."""

    def __init__(self, peer: SimPeer) -> None:
        self.peer = peer
        self._t = 0.0

    def now(self) -> float:
        return self._t

    def wait_until(self, t: float) -> None:
        self._t = max(self._t, t)

    def send(self, packet: bytes) -> list[Delivery]:
        reply = self.peer.handle_request(packet)
        return [Delivery(self._t, reply)] if reply else []


class SimTransport(EthernetTransport):
    """Every request is encoded exactly as for TCP/UDP and decoded by the same codec; only the
    socket is missing. Each reply is one whole packet (as over UDP); a reply that never
    arrives is a timeout. Deadlines are on the link's clock."""

    datagram = True

    def __init__(self, peer: SimPeer | SimLink, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.peer = peer
        self.link: SimLink = peer if isinstance(peer, SimLink) else InstantLink(peer)
        # Replies on their way, by arrival time; the counter keeps equal times in send order.
        self._inbox: list[tuple[float, int, bytes]] = []
        self._order = itertools.count()

    def _now(self) -> float:
        return self.link.now()

    def _pause(self, seconds: float) -> None:
        self.link.wait_until(self.link.now() + seconds)

    def _send_raw(self, data: bytes, deadline: float) -> None:
        for at, reply in self.link.send(data):
            heapq.heappush(self._inbox, (at, next(self._order), reply))

    def _arrived_by(self, t: float) -> bool:
        return bool(self._inbox) and self._inbox[0][0] <= t

    def _recv_raw(self, deadline: float) -> bytes:
        if not self._arrived_by(deadline):
            self.link.wait_until(deadline)
            raise PmacTimeout(f"no reply from the in-process peer within {self.timeout_s:g} s")
        at, _, reply = heapq.heappop(self._inbox)
        self.link.wait_until(at)
        return reply

    def _discard_input(self) -> int:
        now, n = self.link.now(), 0
        while self._arrived_by(now):
            n += len(heapq.heappop(self._inbox)[2])
        return n

    def _resync(self) -> None:
        # As UDP's fresh socket and TCP's new connection: replies still on their way are lost.
        self._inbox.clear()
        self._flush_request()

    def _close(self) -> None:
        self._inbox.clear()
