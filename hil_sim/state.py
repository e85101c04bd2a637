"""Controller state of the emulated Turbo PMAC: variables, motors, coordinate systems, buffers.

Nothing here runs: the interpreter changes this state, the servo and program runners
advance it. The factory I-variables are a real Turbo PMAC2's (hil_sim.turbo_factory) with the
emulator's own hardware in place of that controller's (``emulator_factory``,
docs/emulator-factory-state.md); the motors wired to the plant carry a saved set-up (gains,
jog speed) on top, as a commissioned UMAC would (hil_sim.servo.commissioned_ivars).

A Turbo PMAC addresses 32 motors and 16 coordinate systems. The emulator servos motors 1–8
(``ControllerState.motors``); motors 9–32 have no servo, so they stay out of the servo tick and
answer as the idle, unconfigured motors they are (zero position, velocity and status).
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

from hil_sim.framing import format_value
from hil_sim.turbo_factory import TURBO_FACTORY_IVARS
from umac_ctrl.pmac.wire import I10_NUMERATOR

N_MOTORS = 8  # motors the emulator servos (1..8)
MAX_MOTORS = 32  # motors a Turbo PMAC addresses
N_CS = 16
N_P = 8192
N_I = 8192
N_Q = 8192
N_PROG = 256
N_PLC = 32  # PLC 0..31


class MotorMode(enum.Enum):
    """Servo state of a motor."""

    KILLED = "killed"  # open loop, zero output, amplifier disabled
    OPEN_LOOP = "open_loop"  # open loop, #nO output applied, amplifier enabled
    CLOSED_LOOP = "closed_loop"  # PID on the commanded position


# Motor status word bits (Turbo first word X:$0000B0 / second word Y:$0000C0 for motor 1).
ST1_ACTIVATED = 1 << 23
ST1_AMP_ENABLED = 1 << 19
ST1_OPEN_LOOP = 1 << 18
ST1_MOVE_TIMER = 1 << 17
ST1_DESIRED_VEL_ZERO = 1 << 13
ST2_CS_ASSIGNED = 1 << 15
ST2_HOME_COMPLETE = 1 << 10
ST2_FATAL_FE = 1 << 2
ST2_IN_POSITION = 1 << 0


@dataclass(slots=True)
class Motor:
    """One motor's servo and trajectory state, in counts and servo cycles."""

    n: int
    mode: MotorMode = MotorMode.KILLED
    open_loop_pct: float = 0.0  # last #nO value, % of Ixx69
    output_pct: float = 0.0  # output applied at the last servo tick
    actual: float = 0.0  # counts
    velocity: float = 0.0  # filtered, counts per servo cycle
    cmd_pos: float = 0.0  # counts
    cmd_vel: float = 0.0  # counts per servo cycle
    cmd_acc: float = 0.0  # counts per servo cycle²
    integral: float = 0.0  # sum of following error over servo cycles
    jog_target: float | None = None  # counts, for J= J^ and HM
    jog_dir: int = 0  # +1/-1 for J+ / J-, 0 when not jogging continuously
    home_complete: bool = False
    fatal_fe: bool = False

    @property
    def following_error(self) -> float:
        """Commanded minus actual position, counts."""
        return self.cmd_pos - self.actual

    @property
    def jogging(self) -> bool:
        return self.jog_dir != 0 or self.jog_target is not None


@dataclass
class AxisDef:
    """``#n->{scale}{axis}[+offset]``: motor counts = scale · axis position + offset."""

    axis: str
    scale: float
    offset: float = 0.0

    def text(self) -> str:
        off = ""
        if self.offset:
            off = ("+" if self.offset > 0 else "") + format_value(self.offset)
        return f"{format_value(self.scale)}{self.axis}{off}"


@dataclass(slots=True)
class CoordSystem:
    """A coordinate system: axis definitions, the running program, feed override."""

    n: int
    axes: dict[int, AxisDef] = field(default_factory=dict)  # motor number -> definition
    program: int | None = None  # pointed-to program (B{n})
    runner: Any = None  # hil_sim.motion.ProgramRunner while a program runs
    feed_pct: float = 100.0
    held: bool = False
    q: dict[int, float] = field(default_factory=dict)

    @property
    def running(self) -> bool:
        return self.runner is not None


class BufferKind(enum.Enum):
    PROG = "PROG"
    PLC = "PLC"
    FORWARD = "FORWARD"  # a coordinate system's forward-kinematic buffer (n = the C.S.)
    INVERSE = "INVERSE"  # … and its inverse-kinematic buffer; stored and listed, never run


def line_words(line: str) -> int:
    """Words a stored line takes in its buffer, for ``LIST …,start,length`` offsets.

    A real PMAC counts the words of the compiled line; the emulator stores text, so it counts
    one word per four characters (at least one) — the emulator's choice **[unconfirmed]**.
    Hosts use the offsets only to resume a listing where the last one stopped.
    """
    return 1 + len(line) // 4


@dataclass
class Buffer:
    """A program, PLC or kinematic buffer as stored lines (normalised text) plus compiled form."""

    kind: BufferKind
    n: int
    lines: list[str] = field(default_factory=list)
    compiled: Any = None  # hil_sim.plc.Program after a CLOSE that compiled

    def listing(self, start: int, length: int | None) -> list[str] | None:
        """``offset:text`` for the lines that overlap words [start, start + length); None when
        ``start`` lies past the last line (the controller refuses that listing)."""
        out: list[str] = []
        offset = 0
        for line in self.lines:
            words = line_words(line)
            if offset + words > start and (length is None or offset < start + length):
                out.append(f"{offset}:{line}")
            offset += words
        return out if start < offset else None


@dataclass(frozen=True)
class MDef:
    """An M-variable definition: ``X:``/``Y:`` with bit offset and width, ``D:``/``L:``/``DP:``."""

    space: str  # X Y D L DP F
    address: int
    offset: int = 0
    width: int = 24
    signed: bool = False

    def text(self) -> str:
        if self.space in ("D", "L", "DP", "F"):
            return f"{self.space}:${self.address:06X}"
        fmt = ",S" if self.signed else ""
        return f"{self.space}:${self.address:06X},{self.offset},{self.width}{fmt}"


def servo_i10(servo_hz: float) -> int:
    """I10 for a servo clock: 8388608 / servo-kHz (docs/PMAC.md "Clocks and scaling")."""
    return round(I10_NUMERATOR / (servo_hz / 1000.0))


SERVO_IC_BASE = 0x078200  # the UMAC's first axis card (Servo IC 2); the second at +$100
SERVO_IC_STRIDE = 0x100
SERVO_CHANNEL_STRIDE = 8  # four channels per Servo IC, 8 registers apart


def emulator_factory(servo_hz: float) -> dict[int, float]:
    """Where the emulator's factory state differs from the Turbo listing, and why.

    docs/emulator-factory-state.md lists the same, and tests/emulator/test_factory_state.py
    holds the emulator to it.
    """
    diff: dict[int, float] = {
        3: 1,  # the listing was read after its tool set I3=2; power-on handshake <LF>…<LF>
        10: servo_i10(servo_hz),  # the emulator's own servo clock
        20: 0,  # no MACRO IC: the UMAC's axes are on local Servo ICs (the listing: $78400)
        4902: 0,  # … so no MACRO IC is reported present
        4903: 0,
    }
    for m in range(1, N_MOTORS + 1):
        ic, channel = divmod(m - 1, 4)
        reg = SERVO_IC_BASE + ic * SERVO_IC_STRIDE + channel * SERVO_CHANNEL_STRIDE
        base = 100 * m
        diff.update({
            base + 0: 1,  # all eight motors activated (the listing activates motor 1 only)
            base + 2: reg + 2,  # DAC output register (the listing: a MACRO node)
            base + 24: 1,  # PMAC2-style flags in a Servo IC, not a MACRO node ($40001)
            base + 25: reg,  # flag register
            base + 83: reg + 1,  # phase position register
        })
    for s in range(1, N_CS + 1):
        # Countdown timers, running in the listing; they start at zero at power-on.
        diff.update({5000 + 100 * s + 11: 0, 5000 + 100 * s + 12: 0})
    return diff


def default_ivars(servo_hz: float) -> dict[int, float]:
    """The factory I-variables of the emulated controller (``$$$***`` restores these)."""
    iv = dict(TURBO_FACTORY_IVARS)
    iv.update(emulator_factory(servo_hz))
    return iv


@dataclass
class ControllerState:
    """Everything a host can see and set, plus the buffers it downloads."""

    servo_hz: float
    ivars: dict[int, float] = field(default_factory=dict)
    p: list[float] = field(default_factory=lambda: [0.0] * N_P)
    mdefs: dict[int, MDef] = field(default_factory=dict)
    memory: dict[tuple[str, int], int] = field(default_factory=dict)  # X/Y words outside motors
    motors: dict[int, Motor] = field(default_factory=dict)
    cs: dict[int, CoordSystem] = field(default_factory=dict)
    progs: dict[int, Buffer] = field(default_factory=dict)
    plcs: dict[int, Buffer] = field(default_factory=dict)
    plc_enabled: set[int] = field(default_factory=set)
    forward: dict[int, Buffer] = field(default_factory=dict)
    inverse: dict[int, Buffer] = field(default_factory=dict)
    open_buffer: Buffer | None = None
    ticks: int = 0
    _tables: dict[BufferKind, dict[int, Buffer]] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        if not self.ivars:
            self.ivars = default_ivars(self.servo_hz)
        if not self.motors:
            self.motors = {n: Motor(n) for n in range(1, N_MOTORS + 1)}
        if not self.cs:
            self.cs = {n: CoordSystem(n) for n in range(1, N_CS + 1)}
        self._tables = {
            BufferKind.PROG: self.progs, BufferKind.PLC: self.plcs,
            BufferKind.FORWARD: self.forward, BufferKind.INVERSE: self.inverse,
        }  # fmt: skip

    def ivar(self, n: int) -> float:
        return self.ivars.get(n, 0.0)

    def motor(self, n: int) -> Motor:
        """Motor ``n`` (1..32): a servoed one, or a fresh idle one for motors 9–32.

        Commands to an unconfigured motor act on that throwaway copy, so they change nothing.
        """
        m = self.motors.get(n)
        return m if m is not None else Motor(n)

    def buffers(self, kind: BufferKind) -> dict[int, Buffer]:
        """The buffer table of ``kind`` (kinematic buffers are keyed by coordinate system)."""
        return self._tables[kind]

    def motor_cs(self, motor: int) -> CoordSystem | None:
        """The coordinate system motor ``motor`` is assigned to, if any."""
        for cs in self.cs.values():
            if motor in cs.axes:
                return cs
        return None
