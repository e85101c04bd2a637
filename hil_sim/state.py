"""Controller state of the emulated Turbo PMAC: variables, motors, coordinate systems, buffers.

Nothing here runs: the interpreter changes this state, the servo and program runners
advance it. Defaults are the Turbo PMAC power-on values of the Software Reference where they
matter to a host (I3=1, I5=1, I6=1, I64=0, Ixx08=96, Ixx69=20480, …); the motors wired to
the plant carry a saved set-up (gains, jog speed) as a commissioned UMAC would.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass, field
from typing import Any

from hil_sim.framing import format_value
from umac_ctrl.pmac.wire import I10_NUMERATOR

N_MOTORS = 8
N_CS = 8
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


@dataclass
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


@dataclass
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


@dataclass
class Buffer:
    """A program or PLC buffer as stored lines (normalised text) plus its compiled form."""

    kind: BufferKind
    n: int
    lines: list[str] = field(default_factory=list)
    compiled: Any = None  # hil_sim.plc.Program after a CLOSE that compiled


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
    """I10 for a servo clock: 8388608 / servo-kHz (PMAC.md)."""
    return round(I10_NUMERATOR / (servo_hz / 1000.0))


def default_ivars(servo_hz: float) -> dict[int, float]:
    """Power-on I-variables that differ from zero (Turbo PMAC Software Reference defaults)."""
    iv: dict[int, float] = {
        3: 1,  # I/O handshake: <LF>…  — hosts set I3=2
        4: 1,  # communications integrity mode
        5: 1,  # foreground PLCs on, background PLCs off — hosts set I5=2 or 3
        6: 1,  # error reporting <BEL>ERRnnn<CR>
        8: 2,  # real-time interrupt period (servo cycles - 1)
        10: servo_i10(servo_hz),
        52: 7,  # CPU frequency control (80 MHz)
        54: 12,  # serial baud: 38400
        62: 0,
        63: 0,
        64: 0,  # unsolicited lines without <STX>
    }
    for m in range(1, N_MOTORS + 1):
        base = 100 * m
        iv.update({
            base + 0: 1,  # activated
            base + 8: 96,  # position scale factor
            base + 9: 96,  # velocity scale factor
            base + 11: 32000,  # fatal following error limit, 1/16 count
            base + 12: 16000,  # warning following error limit, 1/16 count
            base + 16: 32,  # max program velocity, counts/ms
            base + 17: 0.015625,  # max program acceleration, counts/ms²
            base + 19: 0.015625,  # max jog acceleration, counts/ms²
            base + 21: 50,  # jog/home S-curve time, ms
            base + 22: 32,  # jog speed, counts/ms
            base + 30: 2000,  # Kp
            base + 31: 1280,  # Kd
            base + 32: 1280,  # Kvff
            base + 33: 0,  # Ki
            base + 34: 1,  # integration mode
            base + 35: 0,  # Kaff
            base + 69: 20480,  # output limit, 16-bit DAC units
        })
    for s in range(1, N_CS + 1):
        base = 5000 + 100 * s
        iv.update({base + 87: 0, base + 88: 50, base + 89: 1000, base + 90: 1000})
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
    open_buffer: Buffer | None = None
    ticks: int = 0

    def __post_init__(self) -> None:
        if not self.ivars:
            self.ivars = default_ivars(self.servo_hz)
        if not self.motors:
            self.motors = {n: Motor(n) for n in range(1, N_MOTORS + 1)}
        if not self.cs:
            self.cs = {n: CoordSystem(n) for n in range(1, N_CS + 1)}

    def ivar(self, n: int) -> float:
        return self.ivars.get(n, 0.0)

    def motor_cs(self, motor: int) -> CoordSystem | None:
        """The coordinate system motor ``motor`` is assigned to, if any."""
        for cs in self.cs.values():
            if motor in cs.axes:
                return cs
        return None
