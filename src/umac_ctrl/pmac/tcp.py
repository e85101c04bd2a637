"""TCP back-end (port 1025): the transport every known host program uses."""

from __future__ import annotations

import select
import socket
import time

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing
from umac_ctrl.pmac.errors import PmacCommError, PmacTimeout
from umac_ctrl.pmac.transport import EthernetTransport

_RECV_SIZE = 65536


class TcpTransport(EthernetTransport):
    """Ethernet protocol over one TCP connection.

    Resynchronisation after a failure is a reconnect followed by FLUSH: a late reply to the
    failed request is then on a closed connection and cannot be read as a later one's. A lost
    connection is re-opened by the next request.
    """

    def __init__(self, host: str, port: int, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.address = (host, port)
        self._sock: socket.socket | None = None
        self._connect()

    def _connect(self) -> socket.socket:
        try:
            sock = socket.create_connection(self.address, timeout=self.timeout_s)
        except TimeoutError as exc:
            raise PmacTimeout(f"connect to {self._where()} timed out") from exc
        except OSError as exc:
            why = exc.strerror or exc
            raise PmacCommError(f"cannot connect to {self._where()}: {why}") from exc
        sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        self._sock = sock
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN)
        return sock

    def _where(self) -> str:
        return f"tcp://{self.address[0]}:{self.address[1]}"

    def _drop(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _send_raw(self, data: bytes, deadline: float) -> None:
        sock = self._sock or self._connect()
        try:
            sock.settimeout(max(deadline - time.monotonic(), 1e-6))
            sock.sendall(data)
        except TimeoutError as exc:
            self._drop()
            raise PmacTimeout(f"send to {self._where()} timed out") from exc
        except OSError as exc:
            self._drop()
            raise PmacCommError(f"send to {self._where()} failed: {exc}") from exc

    def _recv_raw(self, deadline: float) -> bytes:
        sock = self._sock
        if sock is None:
            raise PmacCommError(f"not connected to {self._where()}")
        remaining = deadline - time.monotonic()
        if remaining <= 0:
            raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s")
        try:
            sock.settimeout(remaining)
            data = sock.recv(_RECV_SIZE)
        except TimeoutError as exc:
            raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s") from exc
        except OSError as exc:
            self._drop()
            raise PmacCommError(f"receive from {self._where()} failed: {exc}") from exc
        if not data:
            self._drop()
            raise PmacCommError(f"{self._where()} closed the connection")
        return data

    def _discard_input(self) -> int:
        # poll() answers "anything pending?" without the cost of a failing non-blocking recv.
        n = 0
        while self._sock is not None and self._poll.poll(0):
            try:
                data = self._sock.recv(_RECV_SIZE)
            except OSError:
                self._drop()
                break
            if not data:  # the peer closed: the request will reconnect
                self._drop()
                break
            n += len(data)
        return n

    def _resync(self) -> None:
        self._drop()
        self._connect()
        self._flush_request()

    def _close(self) -> None:
        self._drop()
