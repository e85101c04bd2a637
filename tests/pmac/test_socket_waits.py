"""The Ethernet back-ends wait in poll() on non-blocking sockets: a send that cannot finish by
the deadline is a timeout that drops the connection, a reply that never comes is a timeout at
the deadline, and a socket found readable with nothing left to read is waited on again (real
loopback sockets)."""

from __future__ import annotations

import socket
import time
from collections.abc import Callable

import pytest

from umac_ctrl.pmac.errors import PmacTimeout
from umac_ctrl.pmac.tcp import TcpTransport
from umac_ctrl.pmac.udp import UdpTransport


@pytest.fixture
def deaf_server():
    """A TCP server that accepts one connection and never reads from it."""
    server = socket.create_server(("127.0.0.1", 0))
    yield server
    server.close()


def test_a_tcp_send_that_cannot_finish_times_out_and_drops_the_connection(deaf_server):
    t = TcpTransport("127.0.0.1", deaf_server.getsockname()[1], timeout_s=1.0)
    conn, _ = deaf_server.accept()
    try:
        start = time.monotonic()
        with pytest.raises(PmacTimeout, match=r"send to tcp://127\.0\.0\.1:\d+ timed out"):
            # Far more than both sockets' buffers hold: the send must wait, then give up.
            t._send_raw(b"x" * (64 << 20), start + 0.2)
        assert time.monotonic() - start >= 0.2  # not before the deadline
        assert t._sock is None  # part of a request is on the wire: that stream is lost
    finally:
        conn.close()
        t.close()


@pytest.fixture
def link(deaf_server):
    """Makes a transport of a kind and its silent peer: (transport, send), where send(bytes)
    makes the peer send to the transport. Closes both after the test."""
    made = []

    def make(kind: str, timeout_s: float) -> tuple[UdpTransport | TcpTransport, Callable]:
        if kind == "udp":
            peer = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            peer.bind(("127.0.0.1", 0))
            t = UdpTransport("127.0.0.1", peer.getsockname()[1], timeout_s=timeout_s)
            where = t._sock.getsockname()
            made.append((t, peer))
            return t, lambda data: peer.sendto(data, where)
        t = TcpTransport("127.0.0.1", deaf_server.getsockname()[1], timeout_s=timeout_s)
        peer, _ = deaf_server.accept()
        made.append((t, peer))
        return t, peer.sendall

    yield make
    for t, peer in made:
        t.close()
        peer.close()


@pytest.mark.parametrize("kind", ["udp", "tcp"])
def test_no_reply_times_out_at_the_deadline(kind, link):
    t, _send = link(kind, 0.15)
    start = time.monotonic()
    with pytest.raises(PmacTimeout, match="no reply"):
        t._recv_raw(start + 0.15)
    assert time.monotonic() - start >= 0.15

class _ReadinessThief:
    """Stands in for a transport's poller: the first time its socket is readable, a second
    descriptor of that socket takes everything there before the transport reads, as when the
    kernel drops a datagram between poll and recv; at the next wait the peer sends ``then``."""

    def __init__(self, poller, sock: socket.socket, send_then: Callable[[], None]) -> None:
        self.poller, self.send_then = poller, send_then
        self.thief = sock.dup()
        self.stolen = b""
        self.waits = 0

    def poll(self, timeout_ms: float):
        self.waits += 1
        if self.waits == 2:
            self.send_then()
        ready = self.poller.poll(timeout_ms)
        if ready and self.waits == 1:
            self.thief.setblocking(False)
            while True:
                try:
                    self.stolen += self.thief.recv(65536)
                except BlockingIOError:
                    break
        return ready


@pytest.mark.parametrize("kind", ["udp", "tcp"])
def test_a_socket_readable_with_nothing_to_read_is_waited_on_again(kind, link):
    t, send = link(kind, 1.0)
    thief = t._poll = _ReadinessThief(t._poll, t._sock, lambda: send(b"kept"))
    try:
        send(b"first")
        assert t._recv_raw(time.monotonic() + 1.0) == b"kept"
        assert thief.stolen == b"first"
        assert thief.waits == 2
    finally:
        thief.thief.close()
