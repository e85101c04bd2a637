"""RS-232 back-end: the raw command language, CR-terminated lines, ACK/BEL framing."""

from __future__ import annotations

import select
import termios
import time
from collections.abc import Callable

import serial

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing, Reply, ReplyAssembler
from umac_ctrl.pmac.errors import PmacCommError, PmacProtocolError, PmacTimeout
from umac_ctrl.pmac.transport import Transport
from umac_ctrl.pmac.wire import CR, Ctrl

_CR = bytes([CR])
# serial.SerialException is an OSError; a hung-up pty raises plain OSError (EIO) from the
# in_waiting ioctl and termios.error from tcflush, which pyserial passes through.
_PORT_ERRORS = (OSError, termios.error)
# Resynchronisation waits for a quiet line of at least one request timeout, and gives up
# (the link is not usable) when the line is not quiet within this many quiet periods.
_RESYNC_LIMIT = 5


class SerialTransport(Transport):
    """A serial port opened with RTS/CTS flow control and a write timeout (a stalled link must
    fail, not hang). Every OSError of the port is raised as PmacCommError.

    Resynchronisation (after any failure, and :meth:`flush`): ^X (cancel output, empty the
    command queue), then everything received is discarded until the line has been quiet for
    the request timeout (at least 20 characters' time) — a reply that was still on its way
    when the request timed out arrives within that window and is dropped, instead of being
    taken for the next request's reply. A line that does not go quiet within
    ``_RESYNC_LIMIT`` such windows raises PmacProtocolError. No probe query confirms the
    resync: a probe's answer (ACK alone, a value) could equally be a late reply; the cycle
    line's heartbeat read-back (``exchange``) is the end-to-end check instead.
    """

    def __init__(self, port: str, baud: int, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.port, self.baud = port, baud
        try:
            # timeout=0: reads never block; waiting is done with select() against a deadline.
            self._ser = serial.Serial(port, baudrate=baud, rtscts=True, timeout=0,
                                      write_timeout=timeout_s)
        except (ValueError, *_PORT_ERRORS) as exc:
            raise PmacCommError(f"cannot open serial://{port}: {exc}") from exc

    def _where(self) -> str:
        return f"serial://{self.port}"

    # -- protocol family: raw text ------------------------------------------------------------
    def _line_packet(self, data: bytes) -> bytes:
        return data + _CR

    def _control_request(self, char: int, name: str, expect_lines: int | None) -> Reply:
        # Control characters take no CR.
        return self._text_request(bytes([char]), name, expect_lines)

    def _text_reply(self, asm: ReplyAssembler, command: str, expect_lines: int | None,
                    accept: Callable[[list[str]], bool] | None, deadline: float) -> Reply:
        reply = asm.finish(command)
        while accept is not None and not accept(reply.lines):
            self._skip_stale(asm, expect_lines, deadline)
            reply = asm.finish(command)
        return reply

    def _flush_request(self) -> None:
        self._send_raw(bytes([Ctrl.CANCEL]), self._deadline())
        self.counters.requests += 1
        self._settle()

    # -- back-end hooks -------------------------------------------------------------------------
    def _send_raw(self, data: bytes, deadline: float) -> None:
        try:
            self._ser.write(data)
        except serial.SerialTimeoutException as exc:
            raise PmacTimeout(f"write to {self._where()} timed out (flow control?)") from exc
        except _PORT_ERRORS as exc:
            raise PmacCommError(f"write to {self._where()} failed: {exc}") from exc

    def _recv_raw(self, deadline: float) -> bytes:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not self._wait(remaining):
            raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s")
        return self._read()

    def _read(self) -> bytes:
        try:
            return self._ser.read(max(self._ser.in_waiting, 1))
        except _PORT_ERRORS as exc:
            raise PmacCommError(f"read from {self._where()} failed: {exc}") from exc

    def _wait(self, seconds: float) -> bool:
        try:
            readable, _, _ = select.select([self._ser.fileno()], [], [], seconds)
        except _PORT_ERRORS as exc:
            raise PmacCommError(f"waiting on {self._where()} failed: {exc}") from exc
        return bool(readable)

    def _discard_input(self) -> int:
        try:
            n = self._ser.in_waiting
            if n:
                self._ser.reset_input_buffer()
        except _PORT_ERRORS as exc:
            raise PmacCommError(f"{self._where()} failed: {exc}") from exc
        return n

    def _settle(self) -> None:
        quiet = max(self.timeout_s, 200.0 / self.baud)
        give_up = time.monotonic() + _RESYNC_LIMIT * quiet
        while self._wait(quiet):
            self.counters.discarded_bytes += len(self._read())
            if time.monotonic() > give_up:
                raise PmacProtocolError(f"{self._where()} was not quiet for {quiet:g} s "
                                        f"within {_RESYNC_LIMIT * quiet:g} s after ^X")

    def _resync(self) -> None:
        self._flush_request()

    def _close(self) -> None:
        self._ser.close()
