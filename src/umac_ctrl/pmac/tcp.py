"""TCP back-end (port 1025): the transport every known host program uses."""

from __future__ import annotations

import select
import socket

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing
from umac_ctrl.pmac.errors import PmacCommError, PmacTimeout
from umac_ctrl.pmac.transport import EthernetTransport, poll_until

_RECV_SIZE = 65536


class TcpTransport(EthernetTransport):
    """Ethernet protocol over one TCP connection.

    Resynchronisation after a failure is a reconnect followed by FLUSH: a late reply to the
    failed request is then on a closed connection and cannot be read as a later one's. A lost
    connection is re-opened by the next request.

    The socket is non-blocking and waits in ``poll`` against the request's deadline: a Python
    socket time-out would cost three more system calls per exchange (``settimeout``'s ioctl
    before the send and the receive, and a poll before the send).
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
        sock.setblocking(False)
        self._sock = sock
        self._poll = select.poll()
        self._poll.register(sock, select.POLLIN)
        self._poll_out = select.poll()
        self._poll_out.register(sock, select.POLLOUT)
        return sock

    def _where(self) -> str:
        return f"tcp://{self.address[0]}:{self.address[1]}"

    def _drop(self) -> None:
        if self._sock is not None:
            self._sock.close()
            self._sock = None

    def _send_raw(self, data: bytes, deadline: float) -> None:
        sock = self._sock or self._connect()
        view = memoryview(data)
        while True:
            try:
                view = view[sock.send(view):]
            except BlockingIOError:
                pass  # the send buffer is full: wait below
            except OSError as exc:
                self._drop()
                raise PmacCommError(f"send to {self._where()} failed: {exc}") from exc
            if not view:
                return
            if not poll_until(self._poll_out, deadline):
                self._drop()  # part of a request may be on the wire: the stream is lost
                raise PmacTimeout(f"send to {self._where()} timed out")

    def _recv_raw(self, deadline: float) -> bytes:
        sock = self._sock
        if sock is None:
            raise PmacCommError(f"not connected to {self._where()}")
        while True:
            if not poll_until(self._poll, deadline):
                raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s")
            try:
                data = sock.recv(_RECV_SIZE)
                break
            except BlockingIOError:
                continue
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
