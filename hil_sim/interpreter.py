"""The on-line command language of the emulated Turbo PMAC (docs/PMAC.md, "Command language used").

Commands run left to right; several may share a line, with or without spaces
(``#1O10.5#2O-3 P1000=5 #1P#2P``, ``#1?PVF``). The addressed motor (``#n``) and coordinate
system (``&n``) stay addressed per port (``Port``) across lines, as on the controller. The first
error ends the line: the data already produced is sent, then the error report. While a buffer
is open, lines are stored in it (each checked first) until CLOSE.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from operator import attrgetter
from typing import TYPE_CHECKING

from hil_sim.framing import format_value
from hil_sim.memory import read_m, read_raw, status_words, write_m
from hil_sim.plc import (
    AXES,
    VAR_LIMITS,
    PmacSyntaxError,
    Scanner,
    compile_buffer,
    normalise_line,
    parse_expr,
    parse_int_list,
    parse_statements,
)
from hil_sim.servo import clamp_pct, close_loop, kill
from hil_sim.state import (
    MAX_MOTORS,
    N_CS,
    N_MOTORS,
    N_PLC,
    N_PROG,
    AxisDef,
    Buffer,
    BufferKind,
    MDef,
    Motor,
    MotorMode,
)
from hil_sim.turbo_factory import format_ivar

if TYPE_CHECKING:
    from hil_sim.emulator import Core

VERSION = "1.947  "
CID = "603625"  # a UMAC Turbo model code **[unconfirmed value]**; hosts only print it
TYPE = "TURBO2, X4, EMULATED"  # starts like a real Turbo; "EMULATED" lets `run` refuse it
DATE = "01/06/2014"


HOST_DATA_ERRORS = (ArithmeticError, ValueError, IndexError, KeyError)
_OPEN_LOOP = MotorMode.OPEN_LOOP  # a module global: an Enum member's lookup costs 0.1 us


class CommandError(Exception):
    """An on-line command the controller refuses with ERR``code``."""

    def __init__(self, code: int) -> None:
        super().__init__(f"ERR{code:03d}")
        self.code = code


@dataclass
class Port:
    """Per-port (per connection) modal state."""

    motor: int = 1
    cs: int = 1


def _strip_comment(line: str) -> str:
    if ";" not in line:
        return line  # no comment: the cycle line, every millisecond
    in_str = False
    for i, ch in enumerate(line):
        if ch == '"':
            in_str = not in_str
        elif ch == ";" and not in_str:
            return line[:i]
    return line


class Interpreter:
    """Executes command lines and control characters against a ``Core``."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.state = core.state

    # ------------------------------------------------------------------ entry points
    def run_line(self, port: Port, line: str) -> tuple[list[str], int | None]:
        """Execute one command line: (data lines, ERR code or None)."""
        out: list[str] = []
        text = _strip_comment(line).replace("\r", " ").replace("\n", " ")
        try:
            if self.state.open_buffer is not None:
                self._buffer_line(port, text, out)
            else:
                self._commands(port, Scanner(text), out)
        except (CommandError, PmacSyntaxError) as exc:
            return out, exc.code
        except HOST_DATA_ERRORS as exc:
            # Values no PMAC register can hold (an absurd address, an overflow): refuse the
            # line like the controller refuses bad data, and keep serving.
            self.core.events.append(f"line {line!r} refused: {exc!r}")
            return out, 3
        return out, None

    def run_commands(self, port: Port, text: str) -> list[str]:
        """Execute ``text`` as on-line commands even while a buffer is open (PLC ``CMD``)."""
        out: list[str] = []
        self._commands(port, Scanner(_strip_comment(text)), out)
        return out

    def run_control(self, port: Port, code: int) -> list[str]:
        """Execute a control character; returns its data lines."""
        st = self.state
        motors = [st.motors[n] for n in range(1, N_MOTORS + 1)]
        if code == 0x01:  # ^A
            self.core.abort_all()
        elif code == 0x02:  # ^B
            return [" ".join("{:06X}{:06X}".format(*status_words(st, m)) for m in motors)]
        elif code == 0x04:  # ^D
            st.plc_enabled.clear()
            self.core.sync_plcs()
        elif code == 0x06:  # ^F
            return [" ".join(format_value(m.following_error) for m in motors)]
        elif code == 0x0B:  # ^K
            self.core.kill_all()
        elif code == 0x0F:  # ^O
            for cs in st.cs.values():
                cs.held = cs.running
        elif code == 0x10:  # ^P
            return [" ".join(format_value(m.actual) for m in motors)]
        elif code == 0x16:  # ^V
            return [" ".join(format_value(m.velocity) for m in motors)]
        # ^X (cancel) and ^Z (serial response port) change only the port's output queue,
        # which the caller owns; any other control character is ignored like on the PMAC.
        return []

    # ------------------------------------------------------------------ buffers
    def _buffer_line(self, port: Port, text: str, out: list[str]) -> None:
        buf = self.state.open_buffer
        assert buf is not None
        sc = Scanner(text)
        if sc.at_end():
            return
        start = sc.i
        if sc.accept("CLOSE", "CLOS"):
            self._close()
            self._commands(port, sc, out)
            return
        if sc.accept("OPEN", "LIST", "DELETE"):
            sc.i = start
            self._commands(port, sc, out)
            return
        if sc.accept("CLEAR") and sc.at_end():
            buf.lines.clear()
            return
        sc.i = start
        norm = normalise_line(text)
        parse_statements(norm, motion=buf.kind is BufferKind.PROG)  # refuse bad lines now
        buf.lines.append(norm)

    def _open(self, port: Port, sc: Scanner, out: list[str]) -> None:
        kind, n = self._buffer_ref(port, sc)
        table = self.state.buffers(kind)
        if kind is BufferKind.PROG and any(
            cs.running and cs.program == n for cs in self.state.cs.values()
        ):
            raise CommandError(1)
        buf = table.setdefault(n, Buffer(kind, n))
        if sc.accept("CLEAR"):
            buf.lines.clear()
        buf.compiled = None
        self.state.open_buffer = buf
        self.core.sync_plcs()
        rest = sc.rest()
        if rest:
            self._buffer_line(port, rest, out)

    def _close(self) -> None:
        buf = self.state.open_buffer
        self.state.open_buffer = None
        if buf is None:
            return
        try:
            buf.compiled = compile_buffer(buf.lines, motion=buf.kind is BufferKind.PROG)
        finally:
            self.core.sync_plcs()

    def _buffer_ref(self, port: Port, sc: Scanner) -> tuple[BufferKind, int]:
        # FORWARD/INVERSE: the kinematic buffers of the addressed coordinate system (&n).
        kinematic = sc.accept("FORWARD", "FWD", "INVERSE", "INV")
        if kinematic:
            kind = BufferKind.FORWARD if kinematic[0] == "F" else BufferKind.INVERSE
            return kind, port.cs
        if sc.accept("PLCC"):
            raise CommandError(3)  # compiled PLCs are not emulated
        if sc.accept("PLC"):
            n = sc.need_int()
            if not 0 <= n < N_PLC:
                raise CommandError(3)
            return BufferKind.PLC, n
        if sc.accept("PROGRAM", "PROG"):
            n = sc.need_int()
            if not 1 <= n <= N_PROG:
                raise CommandError(3)
            return BufferKind.PROG, n
        raise CommandError(3)

    # ------------------------------------------------------------------ command loop
    def _commands(self, port: Port, sc: Scanner, out: list[str]) -> None:
        while not sc.at_end():
            self._command(port, sc, out)

    def _command(self, port: Port, sc: Scanner, out: list[str]) -> None:
        # _commands has just skipped the blanks (at_end).
        c = sc.up[sc.i : sc.i + 1]
        if c == "#":
            sc.i += 1
            n = sc.need_int()
            if not 1 <= n <= MAX_MOTORS:
                raise CommandError(3)
            port.motor = n
            if sc.accept("->"):
                self._axis_def(port, sc, out)
            return
        if c == "&":
            sc.i += 1
            n = sc.need_int()
            if not 1 <= n <= N_CS:
                raise CommandError(3)
            port.cs = n
            return
        after = sc.up[sc.i + 1 : sc.i + 2]
        # Every keyword goes on with a letter or '$' (a test holds it to that), so a one-letter
        # command, most of a cycle line, skips the keyword scan.
        words = _KEYWORDS_BY_LETTER.get(c) if after.isalpha() or after == "$" else None
        word = sc.accept(*words) if words else None
        if word:
            _KEYWORDS[word](self, port, sc, out)
            return
        if c in "IPQM" and (after.isdigit() or after == "("):
            sc.i += 1
            self._variable(port, c, sc, out)
            return
        handler = _MOTOR_CMDS.get(c) or _CS_CMDS.get(c)
        if handler is not None:
            sc.i += 1
            handler(self, port, sc, out)
            return
        # A program statement sent with no buffer open is ERR005, anything else ERR003.
        try:
            parse_statements(sc.text[sc.i :], motion=True)
        except PmacSyntaxError:
            raise CommandError(3) from None
        raise CommandError(5)

    # ------------------------------------------------------------------ variables
    def _variable(self, port: Port, letter: str, sc: Scanner, out: list[str]) -> None:
        first = sc.integer()
        if first is None or first >= VAR_LIMITS[letter]:
            raise CommandError(3)  # out of range, or a computed index: only inside programs
        last = first
        nxt = sc.peek()  # one look decides between a range, a definition, a write and a read
        if nxt == "." and sc.accept(".."):
            last = sc.need_int()
            if last < first or last >= VAR_LIMITS[letter]:
                raise CommandError(3)
            nxt = sc.peek()
        if letter == "M" and nxt == "-" and sc.accept("->"):
            self._mdef(first, last, sc, out)
            return
        if nxt == "=":
            sc.i += 1
            value = self._value(sc, port)
            for n in range(first, last + 1):
                self.set_var(port, letter, n, value)
            return
        for n in range(first, last + 1):
            out.append(self.var_text(port, letter, n))

    def _value(self, sc: Scanner, port: Port) -> float:
        e = parse_expr(sc)
        if e.const is not None:
            return e.const
        return self.core.evaluate(e.src, port.cs)

    def var_text(self, port: Port, letter: str, n: int) -> str:
        """A variable's value as the controller prints it: address-type I-variables in ``$``
        hex (hil_sim.turbo_factory), everything else as hil_sim.framing.format_value."""
        value = self.get_var(port, letter, n)
        if letter == "I":
            text = format_ivar(n, value)
            if text is not None:
                return text
        return format_value(value)

    def get_var(self, port: Port, letter: str, n: int) -> float:
        st = self.state
        if letter == "P":
            return st.p[n]
        if letter == "I":
            return st.ivar(n)
        if letter == "Q":
            return st.cs[port.cs].q.get(n, 0.0)
        d = st.mdefs.get(n)
        return 0.0 if d is None else read_m(st, self.core.dpram, d)

    def set_var(self, port: Port, letter: str, n: int, value: float) -> None:
        st = self.state
        if letter == "P":
            st.p[n] = value
        elif letter == "I":
            st.ivars[n] = value
        elif letter == "Q":
            st.cs[port.cs].q[n] = value
        else:
            d = st.mdefs.get(n)
            if d is not None:
                write_m(st, self.core.dpram, d, value)

    def _mdef(self, first: int, last: int, sc: Scanner, out: list[str]) -> None:
        st = self.state
        if sc.at_end() or sc.peek() == "#" or sc.peek() == "&":
            for n in range(first, last + 1):
                d = st.mdefs.get(n)
                out.append(d.text() if d else "*")
            return
        if sc.accept("*"):
            for n in range(first, last + 1):
                st.mdefs.pop(n, None)
            return
        d = _parse_mdef(sc)
        for n in range(first, last + 1):
            st.mdefs[n] = d

    # ------------------------------------------------------------------ axes
    def _axis_def(self, port: Port, sc: Scanner, out: list[str]) -> None:
        cs = self.state.cs[port.cs]
        if sc.at_end() or sc.peek() in ("#", "&"):
            d = cs.axes.get(port.motor)
            out.append(d.text() if d else "0")
            return
        if cs.running:
            raise CommandError(1)
        scale = sc.number()
        if scale == 0.0 and not (sc.peek() in AXES and sc.peek()):
            self._unassign(port.motor)
            return
        axis = sc.peek()
        if axis not in AXES or not axis:
            raise CommandError(3)
        sc.i += 1
        offset = 0.0
        if sc.peek() in ("+", "-"):
            sign = -1.0 if sc.accept("-") else (sc.accept("+") and 1.0)
            offset = sign * (sc.number() or 0.0)
        self._unassign(port.motor)
        cs.axes[port.motor] = AxisDef(axis, 1.0 if scale is None else scale, offset)

    def _unassign(self, motor: int) -> None:
        for cs in self.state.cs.values():
            cs.axes.pop(motor, None)

    # ------------------------------------------------------------------ checks
    def _motor(self, port: Port) -> Motor:
        return self.state.motor(port.motor)

    def _not_running(self, port: Port) -> None:
        if port.motor in self.running_motors():
            raise CommandError(1)

    def running_motors(self) -> set[int]:
        """The motors of the coordinate systems that run a program (a motor is in one at
        most), which refuse a command of their own."""
        return {n for cs in self.state.cs.values() if cs.runner is not None for n in cs.axes}


def _parse_mdef(sc: Scanner) -> MDef:
    space = sc.accept("DP:", "X:", "Y:", "D:", "L:", "F:")
    if not space:
        raise CommandError(3)
    space = space[:-1]
    address = sc.number()
    if address is None or not 0 <= address <= 0xFFFFFF or address != int(address):
        raise CommandError(3)
    offset, width, signed = 0, 24, False
    if space in ("X", "Y") and sc.accept(","):
        offset = sc.need_int()
        width = 1
        if sc.accept(","):
            width = sc.need_int()
            if sc.accept(","):
                fmt = sc.accept("S", "U")
                if not fmt:
                    raise CommandError(3)
                signed = fmt == "S"
        if not (0 <= offset < 24 and 1 <= width <= 24 - offset):
            raise CommandError(3)
    return MDef(space, int(address), offset, width, signed)


# ---------------------------------------------------------------------- handlers
Handler = Callable[[Interpreter, Port, Scanner, list[str]], None]


def _cmd_open(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it._open(port, sc, out)


def _cmd_close(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it._close()


def _cmd_clear(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    raise CommandError(5)  # CLEAR outside an open buffer


def _cmd_list(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    """``LIST {buffer}`` prints the stored lines; ``LIST {buffer},start[,length]`` prints the
    lines from word offset ``start`` (``length`` words) as ``offset:text``, the form backup
    tools read in pieces (hil_sim.state.line_words counts the words)."""
    kind, n = it._buffer_ref(port, sc)
    start = length = None
    if sc.accept(","):
        start = sc.need_int()
        if sc.accept(","):
            length = sc.need_int()
    # Backup tools probe every buffer number and read a buffer in pieces until the controller
    # refuses: dls-pmacanalyse ends a listing at any ERR reply. The codes are the emulator's
    # choice **[unconfirmed]**: ERR015 for a buffer never opened (what umac_ctrl's service
    # checks for; that tool's check for a missing motion program looks for ERR003 instead),
    # ERR003 for a start past the end.
    buf = it.state.buffers(kind).get(n)
    if buf is None:
        raise CommandError(15)
    lines = buf.lines if start is None else buf.listing(start, length)
    if lines is None:
        raise CommandError(3)
    out.extend(lines)


def _cmd_enable(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    sc.expect("PLC")
    it.state.plc_enabled.update(n for n in parse_int_list(sc) if 0 <= n < N_PLC)
    it.core.sync_plcs()


def _cmd_disable(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    sc.expect("PLC")
    it.state.plc_enabled.difference_update(parse_int_list(sc))
    it.core.sync_plcs()


def _reply(text: str) -> Handler:
    def handler(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
        out.append(text)

    return handler


def _cmd_reset(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it.core.reset(factory=False)


def _cmd_factory(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it.core.reset(factory=True)


def _cmd_save(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it.core.save()


def _cmd_read_hex(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    """``RH{X|Y|D|L}:{address}[,count]``: memory words in hex, space separated."""
    space = sc.accept("X:", "Y:", "D:", "L:")
    address = sc.number()
    if not space or address is None or not 0 <= address <= 0xFFFFFF:
        raise CommandError(3)
    count = sc.need_int() if sc.accept(",") else 1
    if not 1 <= count <= 64:
        raise CommandError(3)
    digits = 12 if space == "D:" else 6
    words = (read_raw(it.state, it.core.dpram, space[0], int(address) + k) for k in range(count))
    out.append(" ".join(f"{w:0{digits}X}" for w in words))


def _cmd_refused(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    raise CommandError(3)  # PASSWORD / DELETE: not emulated, refused rather than ignored


# Longer keywords first: the scanner takes the first that matches.
_KEYWORDS: dict[str, Handler] = {
    "$$$***": _cmd_factory,
    "$$$": _cmd_reset,
    "OPEN": _cmd_open,
    "CLOSE": _cmd_close,
    "CLEAR": _cmd_clear,
    "LIST": _cmd_list,
    "ENABLE": _cmd_enable,
    "ENA": _cmd_enable,
    "DISABLE": _cmd_disable,
    "DIS": _cmd_disable,
    "VERSION": _reply(VERSION),
    "VER": _reply(VERSION),
    "CID": _reply(CID),
    "TYPE": _reply(TYPE),
    "DATE": _reply(DATE),
    "SAVE": _cmd_save,
    "PASSWORD": _cmd_refused,
    "DELETE": _cmd_refused,
    "RH": _cmd_read_hex,
}
# Keywords by first letter: most commands are one letter, so this keeps the scan short.
_KEYWORDS_BY_LETTER: dict[str, tuple[str, ...]] = {}
for _word in _KEYWORDS:
    _KEYWORDS_BY_LETTER[_word[0]] = (*_KEYWORDS_BY_LETTER.get(_word[0], ()), _word)


def _m_jog(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it._not_running(port)
    m = it._motor(port)
    op = sc.accept("+", "-", "/", "=", "^", ":")
    if op is None:
        raise CommandError(3)
    if op == "/":
        if m.mode is MotorMode.CLOSED_LOOP and m.jogging:
            b = 100 * m.n
            accel = it.state.ivar(b + 19) or 1e-9
            v = m.cmd_vel / it.core.dt_ms
            m.jog_dir = 0
            m.jog_target = m.cmd_pos + v * abs(v) / (2.0 * accel)
        close_loop(m)
        return
    close_loop(m)
    if op in "+-":
        m.jog_target = None
        m.jog_dir = 1 if op == "+" else -1
        return
    value = _signed_number(sc)
    m.jog_dir = 0
    if op == "=":
        # J= alone returns to the last jog target (the pre-jog position on a PMAC).
        if value is None:
            value = m.cmd_pos if m.jog_target is None else m.jog_target
        m.jog_target = value
        return
    if value is None:
        raise CommandError(3)
    m.jog_target = (m.actual if op == "^" else m.cmd_pos) + value


def _signed_number(sc: Scanner) -> float | None:
    sign = sc.peek()
    if sign in ("-", "+"):
        sc.i += 1
    v = sc.number()
    if v is None:
        return None
    return -v if sign == "-" else v


def _m_open_loop(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    value = _signed_number(sc)
    if value is None:
        raise CommandError(3)
    open_loop(it, port, value)


def open_loop(it: Interpreter, port: Port, value: float) -> None:
    """``#nO{value}`` once its value is read: the addressed motor to open loop at value %."""
    it._not_running(port)
    set_open_loop(it._motor(port), value)


#: What ``#nO{value}`` sets besides the output, as (attribute, value): no jog, open loop, no
#: commanded motion. The compiled plan runner (hil_sim.plans) is handed the same table.
OPEN_LOOP_STATE: tuple[tuple[str, object], ...] = (
    ("jog_dir", 0), ("jog_target", None), ("mode", _OPEN_LOOP), ("cmd_vel", 0.0),
    ("cmd_acc", 0.0),
)


def set_open_loop(m: Motor, value: float) -> None:
    """What ``#nO{value}`` does to motor ``m`` once permitted."""
    for name, v in OPEN_LOOP_STATE:
        setattr(m, name, v)
    m.open_loop_pct = clamp_pct(value)


def _m_kill(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    cs = it.state.motor_cs(port.motor)
    if cs is not None and cs.running:
        it.core.abort(cs)
    kill(it._motor(port))


def _m_home(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    # Absolute encoders: the position is known at power-on, so homing completes at once.
    if not sc.accept("M"):
        # 'H' alone is the coordinate system's feed hold.
        _cs_hold(it, port, sc, out)
        return
    sc.accept("Z")
    it._not_running(port)
    m = it._motor(port)
    close_loop(m)
    m.home_complete = True


#: What ``#nP``, ``#nV`` and ``#nF`` print of the addressed motor, in counts: the attribute
#: (hil_sim.plans reads the same) ...
MOTOR_FIELDS = {"P": "actual", "V": "velocity", "F": "following_error"}
#: ... and its getter.
MOTOR_VALUES: dict[str, Callable[[Motor], float]] = {
    letter: attrgetter(name) for letter, name in MOTOR_FIELDS.items()}


def _motor_value(letter: str) -> Handler:
    value = MOTOR_VALUES[letter]

    def handler(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
        out.append(format_value(value(it._motor(port))))

    return handler


def _m_status(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    if sc.accept("??"):
        out.append("000000000000")  # global status: no errors emulated
    elif sc.accept("?"):
        out.append(it.core.cs_status(port.cs))
    else:
        out.append("{:06X}{:06X}".format(*status_words(it.state, it._motor(port))))


_MOTOR_CMDS: dict[str, Handler] = {
    "J": _m_jog,
    "O": _m_open_loop,
    "K": _m_kill,
    "H": _m_home,
    "P": _motor_value("P"),
    "V": _motor_value("V"),
    "F": _motor_value("F"),
    "?": _m_status,
}


def _cs_begin(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    n = sc.integer()
    cs = it.state.cs[port.cs]
    if cs.running:
        raise CommandError(1)
    cs.program = n if n is not None else cs.program


def _cs_run(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it.core.run_program(it.state.cs[port.cs])


def _cs_abort(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    it.core.abort(it.state.cs[port.cs])


def _cs_quit(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    cs = it.state.cs[port.cs]
    if cs.runner is not None:
        cs.runner.quit = True


def _cs_hold(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    cs = it.state.cs[port.cs]
    cs.held = cs.running


def _cs_feed(it: Interpreter, port: Port, sc: Scanner, out: list[str]) -> None:
    cs = it.state.cs[port.cs]
    v = sc.number()
    if v is None:
        out.append(format_value(cs.feed_pct))
    else:
        cs.feed_pct = v


_CS_CMDS: dict[str, Handler] = {
    "B": _cs_begin,
    "R": _cs_run,
    "A": _cs_abort,
    "Q": _cs_quit,
    "%": _cs_feed,
}
