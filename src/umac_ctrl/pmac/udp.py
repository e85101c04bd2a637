"""UDP back-end: one request per datagram, one reply datagram [unconfirmed, docs/PMAC.md]."""

from __future__ import annotations

import select
import socket

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing
from umac_ctrl.pmac.errors import PmacCommError, PmacTimeout
from umac_ctrl.pmac.transport import EthernetTransport, poll_until

_RECV_SIZE = 65536


class UdpTransport(EthernetTransport):
    """Ethernet protocol over a connected UDP socket.

    Stale replies: the requests carry no tag, so (1) the socket is drained before every request
    and (2) after any failure the socket is replaced by a new one on a fresh ephemeral port
    before FLUSH. A reply that arrives late for a timed-out request is then addressed to a
    closed port and dropped by the kernel: it can never be taken for the current reply. Only
    idempotent reads are re-sent (``retries`` times, normally once); writes never are.

    The socket is non-blocking and waits in ``poll``: a Python socket time-out would cost two
    more system calls per exchange (``settimeout``'s ioctl, and a poll before each send).
    """

    datagram = True
    retry_reads = True

    def __init__(self, host: str, port: int, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.address = (host, port)
        self._sock = self._open()

    def _open(self) -> socket.socket:
        try:
            sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        except OSError as exc:
            raise PmacCommError(f"cannot open a UDP socket: {exc}") from exc
        try:
            sock.connect(self.address)
            sock.setblocking(False)
        except OSError as exc:
            sock.close()
            raise PmacCommError(f"cannot reach {self._where()}: {exc.strerror or exc}") from exc
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN)
        return sock

    def _where(self) -> str:
        return f"udp://{self.address[0]}:{self.address[1]}"

    def _send_raw(self, data: bytes, deadline: float) -> None:
        try:
            self._sock.send(data)
        except OSError as exc:  # e.g. ICMP port unreachable reported on a connected socket;
            # a full send buffer (EAGAIN) too: a datagram is sent whole or not at all.
            raise PmacCommError(f"send to {self._where()} failed: {exc}") from exc

    def _recv_raw(self, deadline: float) -> bytes:
        while True:
            if not poll_until(self._poll, deadline):
                raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s")
            try:
                return self._sock.recv(_RECV_SIZE)
            except BlockingIOError:
                continue  # readable but nothing to read (a datagram dropped after poll)
            except OSError as exc:
                raise PmacCommError(f"receive from {self._where()} failed: {exc}") from exc

    def _discard_input(self) -> int:
        # poll() answers "anything pending?" without the cost of a failing non-blocking recv.
        n = 0
        while self._poll.poll(0):
            try:
                n += len(self._sock.recv(_RECV_SIZE))
            except OSError:  # a queued ICMP error; the request itself will report the link
                return n
        return n

    def _resync(self) -> None:
        old, self._sock = self._sock, self._open()
        old.close()
        self._flush_request()

    def _close(self) -> None:
        self._sock.close()
