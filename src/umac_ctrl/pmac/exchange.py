"""The per-cycle exchange: one request, one reply, every control cycle.

The line of cycle k writes the outputs computed in cycle k-1 and heartbeat k, and reads the
motors and the watchdog's echo (DESIGN.md):

    #1O{pct}…#6O{pct} P1000={k} #1P…#6P#1V…#6V P1001

The reply is 2n+1 CR-terminated numbers then ACK; it is parsed into arrays allocated once.
"""

from __future__ import annotations

import re
from collections.abc import Sequence

import numpy as np

from umac_ctrl.pmac import commands, guard
from umac_ctrl.pmac.codec import NUMBER, parse_number
from umac_ctrl.pmac.errors import GuardError, PmacProtocolError

# P-variables are 48-bit floats: integers are exact up to 2**35 (about 397 days at 1 kHz).
MAX_HEARTBEAT = (1 << 35) - 1
OUTPUT_DECIMALS = 4  # 0.0001 % of Ixx69: finer than a 16-bit DAC step (0.003 %)


class CycleReading:
    """One cycle's measurements, filled in place: ``pos_counts`` (counts), ``vel_counts``
    (counts per servo cycle), ``echo`` (the watchdog's copy of the heartbeat)."""

    __slots__ = ("echo", "pos_counts", "vel_counts")

    def __init__(self, n: int) -> None:
        self.pos_counts = np.zeros(n)
        self.vel_counts = np.zeros(n)
        self.echo = 0


class CycleExchange:
    """The request line and reply parser of the cycle for ``motors``."""

    def __init__(self, motors: Sequence[int], heartbeat_var: int, echo_var: int) -> None:
        # Built once through the typed builders, so every fixed part passes the guard.
        reads = commands.chain([commands.positions(motors), commands.velocities(motors),
                                commands.get_var("P", echo_var)])
        guard.index(heartbeat_var, 0, commands.MAX_VARIABLE, "heartbeat P-variable")
        self.motors = tuple(int(m) for m in motors)
        self.n = len(self.motors)
        self.heartbeat_var, self.echo_var = int(heartbeat_var), int(echo_var)
        writes = "".join(f"#{m}O{{:.{OUTPUT_DECIMALS}f}}" for m in self.motors)
        self._template = f"{writes} P{self.heartbeat_var}={{:d}} {reads.text}"
        self.expect_lines = 2 * self.n + 1
        # One regex over the whole reply is several times cheaper than one per value.
        self._shape = re.compile(rf"(?:{NUMBER.pattern}\r){{{self.expect_lines - 1}}}"
                                 rf"{NUMBER.pattern}")
        self.reading = CycleReading(self.n)

    def encode(self, outputs_pct: np.ndarray, heartbeat: int) -> str:
        """The request line; GuardError if an output is not finite within ±100 % or the
        heartbeat is not an int in 0..2**35-1."""
        vals = outputs_pct.tolist()
        if len(vals) != self.n:
            raise GuardError(f"refused: {len(vals)} outputs for {self.n} motors")
        for x in vals:
            if not -100.0 <= x <= 100.0:  # also false for NaN
                raise GuardError(f"refused: output {x!r} % is not finite within ±100")
        if type(heartbeat) is not int:
            heartbeat = guard.index(heartbeat, 0, MAX_HEARTBEAT, "heartbeat")
        elif not 0 <= heartbeat <= MAX_HEARTBEAT:
            raise GuardError(f"refused: heartbeat {heartbeat} outside 0..{MAX_HEARTBEAT}")
        return self._template.format(*vals, heartbeat)

    def decode(self, lines: list[str]) -> CycleReading:
        """Parse the reply lines into ``reading`` (strict numbers; PmacProtocolError else)."""
        if len(lines) != self.expect_lines:
            raise PmacProtocolError(
                f"cycle reply has {len(lines)} lines, expected {self.expect_lines}: {lines!r}")
        if self._shape.fullmatch("\r".join(lines)) is None:
            for s in lines:
                parse_number(s, "cycle reply")  # raises, naming the bad value
            raise PmacProtocolError(f"cycle reply {lines!r} is malformed")
        vals = [float(s) for s in lines]
        # NUMBER admits no nan/inf spelling and at most 2 exponent digits, so every value is
        # finite without a further check.
        n, r = self.n, self.reading
        r.pos_counts[:] = vals[:n]
        r.vel_counts[:] = vals[n:2 * n]
        echo = vals[-1]
        if echo != int(echo):
            raise PmacProtocolError(f"heartbeat echo {lines[-1]!r} is not an integer")
        r.echo = int(echo)
        return r

    def request_bytes(self, heartbeat_digits: int = 11) -> int:
        """Worst-case bytes of the request line (every output ``-100.0000``), without framing."""
        worst = self._template.format(*([-100.0] * self.n), 0)
        return len(worst) - 1 + heartbeat_digits


def serial_cycle_bytes(xch: CycleExchange, *, position_chars: int = 14,
                       velocity_chars: int = 10, echo_chars: int = 11) -> int:
    """Bytes on a serial link per cycle: request + CR, then 2n+1 values + CR each and ACK.

    Value widths are assumptions about the controller's printing: positions up to 14 characters
    (sign, 9 digits, point, 3 decimals), velocities up to 10, the echo up to 11 digits.
    """
    reply = xch.n * (position_chars + 1) + xch.n * (velocity_chars + 1) + echo_chars + 1 + 1
    return xch.request_bytes() + 1 + reply


def max_serial_rate_hz(bytes_per_cycle: int, baud: int, bits_per_byte: int = 10) -> float:
    """Upper bound of the cycle rate: baud / (bits per byte · bytes per cycle), 8N1 = 10 bits,
    request and reply back to back with no controller latency."""
    return baud / (bits_per_byte * bytes_per_cycle)
