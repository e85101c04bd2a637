"""The per-cycle exchange: one request, one reply, every control cycle.

The line of cycle k reads each motor's amplifier-enabled bit, writes the outputs computed in
cycle k-1 and heartbeat k, and reads the motors, the watchdog's echo and the heartbeat back
(docs/DESIGN.md "One control cycle"):

    M139…M639 #1O{pct}…#6O{pct} P1000={k} #1P…#6P #1V…#6V P1001 P1000

The amplifier bits are read BEFORE the ``#nO`` writes: on a Turbo PMAC ``#nO`` re-enables a
killed motor, so a read after it would hide a kill by the controller (the watchdog PLC, ^K).
The read-back of the heartbeat ties the reply to this request: a reply to an earlier line
(late, duplicated, or left over on a serial line) carries an earlier k and is refused.
The Mn39 definitions come from :meth:`CycleExchange.setup_commands`, sent once at start-up.

The reply is 3n+2 CR-terminated numbers then ACK; it is parsed into arrays allocated once.
A reply of plain decimals (digits, sign, point: what the controller prints) takes a fast
path; anything else goes through the strict parse, which names what is wrong.
"""

from __future__ import annotations

import math
import re
from collections.abc import Sequence

import numpy as np

from umac_ctrl.pmac import commands, guard
from umac_ctrl.pmac.codec import NUMBER, fixed_line, parse_number, plain_floats
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.errors import GuardError, PmacProtocolError
from umac_ctrl.pmac.wire import (
    AMP_ENABLED_BIT,
    AMP_ENABLED_MVAR,
    MOTOR_BLOCK,
    MOTOR_STATUS1_REG,
)

# P-variables are 48-bit floats: integers are exact up to 2**35 (about 397 days at 1 kHz).
MAX_HEARTBEAT = (1 << 35) - 1
OUTPUT_DECIMALS = 4  # 0.0001 % of Ixx69: finer than a 16-bit DAC step (0.003 %)
_BITS = (0.0, 1.0)


def amp_enabled_mvar(motor: int) -> int:
    """The M-variable that reads motor ``motor``'s amplifier-enabled bit: Mn39."""
    return 100 * guard.index(motor, 1, commands.MAX_MOTOR, "motor") + AMP_ENABLED_MVAR


class CycleReading:
    """One cycle's measurements, lists filled in place: ``pos_counts`` (counts),
    ``vel_counts`` (counts per servo cycle), ``amp_enabled`` (bool per motor, read before this
    cycle's writes: False means the controller killed the motor), ``echo`` (the watchdog's
    copy of the heartbeat). Lists, not arrays: the loop's scalar code reads them as they are,
    where arrays cost a conversion each way every cycle."""

    __slots__ = ("amp_enabled", "echo", "pos_counts", "vel_counts")

    def __init__(self, n: int) -> None:
        self.pos_counts = [0.0] * n
        self.vel_counts = [0.0] * n
        self.amp_enabled = [False] * n
        self.echo = 0


class CycleExchange:
    """The request line and reply parser of the cycle for ``motors``."""

    def __init__(self, motors: Sequence[int], heartbeat_var: int, echo_var: int) -> None:
        # Built once through the typed builders, so every fixed part passes the guard.
        self.motors = tuple(guard.index(m, 1, commands.MAX_MOTOR, "motor") for m in motors)
        amps = commands.chain([commands.get_var("M", amp_enabled_mvar(m)) for m in self.motors])
        reads = commands.chain([commands.positions(self.motors),
                                commands.velocities(self.motors),
                                commands.get_var("P", echo_var),
                                commands.get_var("P", heartbeat_var)])
        self.n = len(self.motors)
        self.heartbeat_var, self.echo_var = int(heartbeat_var), int(echo_var)
        # The text around the line's numbers: the outputs after each #nO, the heartbeat.
        self._parts = (f"{amps.text} #{self.motors[0]}O", *(f"#{m}O" for m in self.motors[1:]),
                       f" P{self.heartbeat_var}=", f" {reads.text}")
        self.expect_lines = 3 * self.n + 2
        # One regex over the whole reply is several times cheaper than one per value.
        self._shape = re.compile(rf"(?:{NUMBER.pattern}\r){{{self.expect_lines - 1}}}"
                                 rf"{NUMBER.pattern}")
        self._all_on = [1.0] * self.n
        self._all_true = [True] * self.n
        self.reading = CycleReading(self.n)
        self._sent = -1  # the heartbeat of the line last encoded

    def setup_commands(self) -> list[Command]:
        """The Mn39 definitions the line reads (``M139->X:$0000B0,19,1`` for motor 1): send
        them once before the first exchange. Without them the bits read 0 (killed)."""
        return [commands.define_m(amp_enabled_mvar(m), "X", MOTOR_BLOCK * m + MOTOR_STATUS1_REG,
                                  AMP_ENABLED_BIT, 1) for m in self.motors]

    def encode(self, outputs_pct: Sequence[float], heartbeat: int) -> str:
        """The request line for n outputs (a list of floats, or an array); GuardError if an
        output is not finite within ±100 % or the heartbeat is not an int in 0..2**35-1."""
        vals = outputs_pct if type(outputs_pct) is list else (
            outputs_pct.tolist() if isinstance(outputs_pct, np.ndarray) else list(outputs_pct))
        if len(vals) != self.n:
            raise GuardError(f"refused: {len(vals)} outputs for {self.n} motors")
        for x in vals:
            if not -100.0 <= x <= 100.0:  # also false for NaN
                raise GuardError(f"refused: output {x!r} % is not finite within ±100")
        if type(heartbeat) is not int:
            heartbeat = guard.index(heartbeat, 0, MAX_HEARTBEAT, "heartbeat")
        elif not 0 <= heartbeat <= MAX_HEARTBEAT:
            raise GuardError(f"refused: heartbeat {heartbeat} outside 0..{MAX_HEARTBEAT}")
        self._sent = heartbeat
        return fixed_line(self._parts, vals, OUTPUT_DECIMALS, heartbeat)

    def is_current(self, lines: list[str]) -> bool:
        """False for a reply of the right length whose heartbeat read-back is not the one last
        encoded: a late duplicate of an earlier cycle's reply, which the transport skips to read
        on for this cycle's own. Anything else is left for ``decode`` to judge."""
        if len(lines) != self.expect_lines:
            return True
        try:
            return float(lines[-1]) == self._sent
        except ValueError:
            return True

    def decode(self, lines: list[str], heartbeat: int) -> CycleReading:
        """Parse the reply to the line of ``heartbeat`` into ``reading``. PmacProtocolError for
        anything but 3n+2 finite numbers, amplifier bits of 0 or 1, an integer echo and the
        heartbeat read back exactly (else "stale reply"); ``reading`` is left untouched then."""
        if len(lines) != self.expect_lines:
            raise PmacProtocolError(
                f"cycle reply has {len(lines)} lines, expected {self.expect_lines}: {lines!r}")
        vals = plain_floats(lines)  # a reply of plain decimals, as the controller prints them
        if vals is None:
            vals = self._strict_values(lines)
        # NUMBER admits no nan/inf spelling, but a mantissa of 309+ digits still overflows.
        # A finite sum rules that out at once; only an overflowing one needs each value seen.
        if not math.isfinite(sum(vals)) and not all(map(math.isfinite, vals)):
            raise PmacProtocolError(f"cycle reply {lines!r} has a value out of range")
        if vals[-1] != heartbeat:
            raise PmacProtocolError(f"stale reply: heartbeat read back as {lines[-1]!r}, "
                                    f"sent {heartbeat}")
        n, r = self.n, self.reading
        amps = vals[:n]
        all_on = amps == self._all_on  # the usual reply: one comparison instead of n
        if not all_on:
            for a in amps:
                if a not in _BITS:
                    raise PmacProtocolError(f"amplifier-enabled bit {a!r} is neither 0 nor 1")
        echo = vals[-2]
        if echo != int(echo):
            raise PmacProtocolError(f"heartbeat echo {lines[-2]!r} is not an integer")
        r.amp_enabled[:] = self._all_true if all_on else [a == 1.0 for a in amps]
        r.pos_counts[:] = vals[n:2 * n]
        r.vel_counts[:] = vals[2 * n:3 * n]
        r.echo = int(echo)
        return r

    def _strict_values(self, lines: list[str]) -> list[float]:
        """The reply's values if every line matches NUMBER, else PmacProtocolError naming the
        first bad value (or the reply, when the lines are numbers but the whole is not)."""
        if self._shape.fullmatch("\r".join(lines)) is None:
            for s in lines:
                parse_number(s, "cycle reply")  # raises, naming the bad value
            raise PmacProtocolError(f"cycle reply {lines!r} is malformed")
        return [float(s) for s in lines]

    def request_bytes(self, heartbeat_digits: int = 11) -> int:
        """Worst-case bytes of the request line (every output ``-100.0000``), without framing."""
        worst = fixed_line(self._parts, [-100.0] * self.n, OUTPUT_DECIMALS, 0)
        return len(worst) - 1 + heartbeat_digits


def serial_cycle_bytes(xch: CycleExchange, *, position_chars: int = 14,
                       velocity_chars: int = 10, echo_chars: int = 11) -> int:
    """Bytes on a serial link per cycle: request + CR, then 3n+2 values + CR each and ACK.

    Value widths are assumptions about the controller's printing: amplifier bits 1 character,
    positions up to 14 (sign, 9 digits, point, 3 decimals), velocities up to 10, the echo and
    the heartbeat read-back up to 11 digits each.
    """
    n = xch.n
    reply = (n * 2 + n * (position_chars + 1) + n * (velocity_chars + 1)
             + 2 * (echo_chars + 1) + 1)
    return xch.request_bytes() + 1 + reply


def max_serial_rate_hz(bytes_per_cycle: int, baud: int, bits_per_byte: int = 10) -> float:
    """Upper bound of the cycle rate: baud / (bits per byte · bytes per cycle), 8N1 = 10 bits,
    request and reply back to back with no controller latency."""
    return baud / (bits_per_byte * bytes_per_cycle)
