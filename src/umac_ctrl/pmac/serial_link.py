"""RS-232 back-end: the raw command language, CR-terminated lines, ACK/BEL framing."""

from __future__ import annotations

import select
import time

import serial

from umac_ctrl.pmac.codec import DEFAULT_FRAMING, Framing, Reply
from umac_ctrl.pmac.errors import PmacCommError, PmacTimeout
from umac_ctrl.pmac.transport import Transport
from umac_ctrl.pmac.wire import CR, Ctrl

_CR = bytes([CR])
# After ^X, input counts as settled once nothing arrived for this long (plus 20 characters'
# time at the port's rate).
_QUIET_S = 0.005


class SerialTransport(Transport):
    """A serial port opened with RTS/CTS flow control and a write timeout (a stalled link must
    fail, not hang). Resynchronisation: ^X (cancel output, empty the command queue), then
    everything received until the line is quiet is discarded."""

    def __init__(self, port: str, baud: int, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        super().__init__(timeout_s=timeout_s, retries=retries, framing=framing)
        self.port, self.baud = port, baud
        try:
            # timeout=0: reads never block; waiting is done with select() against a deadline.
            self._ser = serial.Serial(port, baudrate=baud, rtscts=True, timeout=0,
                                      write_timeout=timeout_s)
        except (serial.SerialException, ValueError) as exc:
            raise PmacCommError(f"cannot open serial://{port}: {exc}") from exc

    def _where(self) -> str:
        return f"serial://{self.port}"

    # -- protocol family: raw text ------------------------------------------------------------
    def _line_request(self, data: bytes, line: str, expect_lines: int | None) -> Reply:
        return self._text(data + _CR, line, expect_lines)

    def _control_request(self, char: int, name: str, expect_lines: int | None) -> Reply:
        return self._text(bytes([char]), name, expect_lines)  # control characters take no CR

    def _text(self, data: bytes, command: str, expect_lines: int | None) -> Reply:
        asm = self._assembler
        asm.reset(expect_lines)
        self._exchange(data, asm, self._deadline())
        return asm.finish(command)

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
        except serial.SerialException as exc:
            raise PmacCommError(f"write to {self._where()} failed: {exc}") from exc

    def _recv_raw(self, deadline: float) -> bytes:
        remaining = deadline - time.monotonic()
        if remaining <= 0 or not self._wait(remaining):
            raise PmacTimeout(f"no reply from {self._where()} within {self.timeout_s:g} s")
        try:
            return self._ser.read(max(self._ser.in_waiting, 1))
        except serial.SerialException as exc:
            raise PmacCommError(f"read from {self._where()} failed: {exc}") from exc

    def _wait(self, seconds: float) -> bool:
        readable, _, _ = select.select([self._ser.fileno()], [], [], seconds)
        return bool(readable)

    def _discard_input(self) -> int:
        try:
            n = self._ser.in_waiting
            if n:
                self._ser.reset_input_buffer()
        except (serial.SerialException, OSError) as exc:
            raise PmacCommError(f"{self._where()} failed: {exc}") from exc
        return n

    def _settle(self) -> None:
        quiet = _QUIET_S + 200.0 / self.baud
        deadline = self._deadline()
        while time.monotonic() < deadline and self._wait(quiet):
            self.counters.discarded_bytes += len(self._ser.read(max(self._ser.in_waiting, 1)))

    def _resync(self) -> None:
        self._flush_request()

    def _close(self) -> None:
        self._ser.close()
