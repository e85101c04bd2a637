"""Typed commands: the only way text reaches a controller (besides ``Pmac.unsafe``).

A :class:`Command` is made by the builders below, from typed values formatted by the guard; its
constructor refuses anything else. Each knows how many reply lines it produces (needed under
I3 = 0/1, checked otherwise) and whether it is a pure read (may be re-sent over UDP).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

from umac_ctrl.pmac import guard
from umac_ctrl.pmac.errors import GuardError
from umac_ctrl.pmac.wire import PLC_CONTROL_BASE, Ctrl

MAX_MOTOR = 32
MAX_CS = 16
MAX_PROGRAM = 32767
MAX_PLC = 31
MAX_VARIABLE = 8191
VARIABLE_KINDS = ("I", "P", "Q", "M")
MOTOR_ITEMS = {"P": "position", "V": "velocity", "F": "following error", "?": "status"}
M_SPACES = ("X", "Y", "D", "L")
_BUILT = object()  # held only by this module's builders


@dataclass(frozen=True, slots=True)
class Command:
    """One guarded command line (or control character, ``ctrl``).

    ``text`` is what goes on the wire (for a control character, its ``^X`` name);
    ``expect_lines`` the number of reply lines (None: not known in advance, e.g. LIST);
    ``idempotent`` True for pure reads.
    """

    text: str
    expect_lines: int | None
    idempotent: bool
    ctrl: int | None = None
    _token: object = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        if self._token is not _BUILT:
            raise GuardError("refused: commands are made by umac_ctrl.pmac.commands builders")


def _make(text: str, expect: int | None, idempotent: bool) -> Command:
    guard.check_line(text)
    return Command(text, expect, idempotent, None, _BUILT)


def _motors(motors: Iterable[int]) -> list[int]:
    ms = [_motor(m) for m in motors]
    if not ms:
        raise GuardError("refused: no motors given")
    return ms


def _variable(kind: str, n: int) -> str:
    k = str(kind).upper()
    if k not in VARIABLE_KINDS:
        raise GuardError(f"refused: variable kind {kind!r} (one of {', '.join(VARIABLE_KINDS)})")
    return f"{k}{guard.index(n, 0, MAX_VARIABLE, f'{k}-variable')}"


# -- motors ---------------------------------------------------------------------------------------

def motor_reads(motors: Iterable[int], items: str = "P") -> Command:
    """Read ``items`` (any of P V F ?) of each motor in one line: ``#1P#2P…`` or ``#1PV#2PV…``;
    one reply line per motor and item, in that order."""
    if not items or any(c not in MOTOR_ITEMS for c in items):
        raise GuardError(f"refused: motor items {items!r} (any of {''.join(MOTOR_ITEMS)})")
    ms = _motors(motors)
    return _make("".join(f"#{m}{items}" for m in ms), len(ms) * len(items), True)


def positions(motors: Iterable[int]) -> Command:
    """Actual positions (counts, fractional)."""
    return motor_reads(motors, "P")


def velocities(motors: Iterable[int]) -> Command:
    """Filtered velocities (counts per servo cycle)."""
    return motor_reads(motors, "V")


def following_errors(motors: Iterable[int]) -> Command:
    """Following errors (counts)."""
    return motor_reads(motors, "F")


def statuses(motors: Iterable[int]) -> Command:
    """Motor status words (12 hex digits each)."""
    return motor_reads(motors, "?")


def _motor(motor: int) -> int:
    return guard.index(motor, 1, MAX_MOTOR, "motor")


def _cs(cs: int) -> int:
    return guard.index(cs, 1, MAX_CS, "coordinate system")


def open_loop(motor: int, pct: float) -> Command:
    """``#nO{pct}``: open-loop output, percent of Ixx69 (-100..100)."""
    return _make(f"#{_motor(motor)}O{guard.number(pct, limit=100.0, what='output %')}", 0, False)


def kill(motor: int) -> Command:
    """``#nK``: kill one motor (open loop, zero output, amplifier disabled)."""
    return _make(f"#{_motor(motor)}K", 0, False)


def enable(motor: int) -> Command:
    """``#nJ/``: close the loop at the present position (enables the amplifier)."""
    return _make(f"#{_motor(motor)}J/", 0, False)


# -- variables ------------------------------------------------------------------------------------

def get_var(kind: str, n: int) -> Command:
    """Query one I/P/Q/M variable."""
    return _make(_variable(kind, n), 1, True)


def get_vars(kind: str, first: int, last: int) -> Command:
    """Query a range, ``P100..105``: one line per variable."""
    a, b = _variable(kind, first), _variable(kind, last)
    if last < first:
        raise GuardError(f"refused: empty range {a}..{last}")
    return _make(f"{a}..{b[1:]}", last - first + 1, True)


def set_var(kind: str, n: int, value: float, *, decimals: int = 6) -> Command:
    """Assign one variable: ``P1000=12.5``."""
    return _make(f"{_variable(kind, n)}={guard.number(value, decimals=decimals)}", 0, False)


def define_m(n: int, space: str, address: int, bit: int | None = None,
             width: int | None = None, fmt: str | None = None) -> Command:
    """M-variable definition: ``M162->D:$00008B``, ``M131->X:$0000B0,21,1`` (bit and width
    only in X/Y space; ``fmt`` U or S with a width)."""
    name = _variable("M", n)
    sp = str(space).upper()
    if sp not in M_SPACES:
        raise GuardError(f"refused: M-variable address space {space!r} (one of X Y D L)")
    text = f"{name}->{sp}:${guard.index(address, 0, 0xFFFFFF, 'address'):06X}"
    if bit is not None or width is not None or fmt is not None:
        if sp not in ("X", "Y") or bit is None:
            raise GuardError("refused: bit/width/format need an X: or Y: address and a bit")
        text += f",{guard.index(bit, 0, 23, 'bit')}"
        if width is not None:
            text += f",{guard.index(width, 1, 24, 'width')}"
        if fmt is not None:
            if width is None or str(fmt).upper() not in ("U", "S"):
                raise GuardError("refused: format U or S follows a width")
            text += f",{str(fmt).upper()}"
    return _make(text, 0, False)


def m_definition(n: int) -> Command:
    """Query an M-variable's definition: ``M162->``."""
    return _make(f"{_variable('M', n)}->", 1, True)


# -- identification, buffers, coordinate systems --------------------------------------------------

def version() -> Command:
    """``VER``: firmware version, e.g. ``1.947``."""
    return _make("VER", 1, True)


def card_id() -> Command:
    """``CID``: model code."""
    return _make("CID", 1, True)


def card_type() -> Command:
    """``TYPE``: e.g. ``TURBO2, …``."""
    return _make("TYPE", 1, True)


def _buffer_kind(kind: str) -> str:
    k = str(kind).upper()
    if k not in ("PROG", "PLC"):
        raise GuardError(f"refused: buffer kind {kind!r} (PROG or PLC)")
    return k


def _buffer_number(kind: str, n: int) -> int:
    return guard.index(n, 0, MAX_PLC if kind == "PLC" else MAX_PROGRAM, f"{kind} number")


def list_program(kind: str, n: int) -> Command:
    """``LIST PROG n`` / ``LIST PLC n``: the stored lines (count not known in advance)."""
    k = _buffer_kind(kind)
    return _make(f"LIST {k} {_buffer_number(k, n)}", None, True)


def enable_plc(n: int) -> Command:
    """``ENABLE PLC n``."""
    return _make(f"ENABLE PLC {_buffer_number('PLC', n)}", 0, False)


def disable_plc(n: int) -> Command:
    """``DISABLE PLC n``."""
    return _make(f"DISABLE PLC {_buffer_number('PLC', n)}", 0, False)


def plc_control_word(n: int) -> Command:
    """``RHY:$0031nn``: PLC n's control word in hex (bit 22 set = disabled) [unconfirmed]."""
    addr = PLC_CONTROL_BASE + _buffer_number("PLC", n)
    return _make(f"RHY:${addr:06X}", 1, True)


def run_program(cs: int, prog: int) -> Command:
    """``&1B10R``: point coordinate system ``cs`` at program ``prog`` and run it."""
    return _make(f"&{_cs(cs)}B{guard.index(prog, 1, MAX_PROGRAM, 'program')}R", 0, False)


def abort(cs: int) -> Command:
    """``&nA``: abort the coordinate system's program and moves."""
    return _make(f"&{_cs(cs)}A", 0, False)


def cs_status(cs: int) -> Command:
    """``&n??``: coordinate system status, three 24-bit hex words."""
    return _make(f"&{_cs(cs)}??", 1, True)


# -- control characters ---------------------------------------------------------------------------

# Control characters the client may send, and whether they only read.
CONTROL_READS = {Ctrl.STATUS, Ctrl.FOLLOWING_ERRORS, Ctrl.POSITIONS, Ctrl.VELOCITIES}
CONTROL_ACTIONS = {Ctrl.ABORT_ALL, Ctrl.DISABLE_PLCS, Ctrl.KILL_ALL, Ctrl.FEED_HOLD, Ctrl.CANCEL}


def control(char: Ctrl | int) -> Command:
    """A control character (sent alone, without CR)."""
    try:
        c = Ctrl(char)
    except ValueError:
        raise GuardError(f"refused: control character {char!r}") from None
    if c not in CONTROL_READS | CONTROL_ACTIONS:
        raise GuardError(f"refused: control character ^{chr(c + 64)} is not sent by the client")
    return Command(f"^{chr(c + 64)}", None, c in CONTROL_READS, int(c), _BUILT)


def kill_all() -> Command:
    """``^K``: kill all motors."""
    return control(Ctrl.KILL_ALL)


def abort_all() -> Command:
    """``^A``: abort all programs and moves."""
    return control(Ctrl.ABORT_ALL)


def chain(cmds: Sequence[Command]) -> Command:
    """Several commands on one line (space separated), replies in order."""
    if not cmds or any(c.ctrl is not None for c in cmds):
        raise GuardError("refused: chain needs one or more commands and no control characters")
    expects = [c.expect_lines for c in cmds]
    total = None if None in expects else sum(expects)
    return _make(" ".join(c.text for c in cmds), total, all(c.idempotent for c in cmds))
