"""Plans for command lines of a repeated shape, so that the cycle line is not parsed each time.

A host sends the same cycle line every cycle with other numbers in it (README "Running the
controller"). ``PlanCache.run_line`` cuts a line into its *shape*, the text around the numbers
written after ``=`` and ``O``, and those numbers; the first line of a shape is compiled into a
list of steps, and every later line of that shape runs the steps on its own numbers.

Only a small grammar is planned, chosen so that every line of a planned shape parses the same
way in the interpreter whatever its numbers: ``#n``; the addressed motor's ``O{v}``, ``P``,
``V``, ``F``; reads of ``Pn``, ``In``, ``Mn``; writes ``Pn={v}``; ``{v}`` a plain decimal
number. A plan keeps the parsing, not the meaning: its steps call what the interpreter's own
handlers call (``set_open_loop``, ``running_motors``, ``MOTOR_VALUES``, the variable
accessors), and look everything up when they run (the addressed motor, M-variable definitions,
variables), so a plan stays valid when the state changes. A run of motor commands is one step,
and so is a run of M-variable reads: a call per command was most of what a command cost.
Anything else — and every line while a buffer is open, which stores lines instead of running
them — goes to the interpreter (hil_sim.interpreter), the reference: tests/emulator/
test_plans.py checks that both give the same replies and leave the same state.

Where the install has the compiled kernels, a plan of the cycle's grammar also has a program
for the compiled runner (``run_plan``, src/umac_ctrl/_pmactext.c), which does what its steps
do without a bytecode per command: in place it took the cycle line's handling from about
36 us to 19 (docs/benchmarks.md, 2026-12-24). It first checks everything a step could refuse
or look up differently, and leaves such a line, unchanged, to the steps.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Callable

from hil_sim.framing import format_value
from hil_sim.interpreter import (
    HOST_DATA_ERRORS,
    MOTOR_FIELDS,
    MOTOR_VALUES,
    OPEN_LOOP_STATE,
    CommandError,
    Interpreter,
    Port,
    set_open_loop,
)
from hil_sim.memory import MOTOR_BLOCK, REG_STATUS1
from hil_sim.plc import VAR_LIMITS, PmacSyntaxError
from hil_sim.state import (
    MAX_MOTORS,
    N_MOTORS,
    ST1_AMP_ENABLED,
    ControllerState,
    MDef,
    Motor,
    MotorMode,
)
from umac_ctrl.compiled import text_kernels

MAX_PLANS = 256  # shapes remembered; a host sending ever new shapes only refills the cache
# A number written by '=' or '#nO': the interpreter reads the same characters as its value,
# unless an exponent or an operator follows, which the compiler refuses. The letter is matched,
# not looked behind for: then the regex engine scans for it instead of trying every position
# (half the cost of the split).
_SLOT = re.compile(r"([=Oo])(-?(?:[0-9]+\.?[0-9]*|\.[0-9]+))")
_HOLE = "\x00"  # a slot's number, in a shape
_BLANK = " \t"  # what the interpreter's scanner skips between tokens
_OPERATORS = "+-*/%&|^"  # would carry a written value on into an expression
_ENDS_LETTER = ("", " ", "\t", "#")  # after P/V/F: no keyword or variable can start there

# Mn39 as the cycle line defines it, the amplifier-enabled bit of motor n's first status word:
# read without building the whole word (hil_sim.memory.status_words), as it is 6 of 20 reads.
_AMP_BITS = {
    MDef("X", MOTOR_BLOCK * n + REG_STATUS1, ST1_AMP_ENABLED.bit_length() - 1, 1): n
    for n in range(1, N_MOTORS + 1)
}

Step = Callable[[Port, list[str], list[str]], None]
Result = tuple[list[str], int | None]
# What the compiler reads, before steps are made of it: (kind, number or read letter, slot).
Op = tuple[str, int | str, int]
_ADDRESS, _OPEN, _READ = "#", "O", "read"  # the motor commands, made into one step per run
_MOTOR_OPS = (_ADDRESS, _OPEN, _READ)


class Plan:
    """The compiled steps of one shape, and its program for the compiled runner if it has one."""

    __slots__ = ("events", "program", "state", "steps")

    def __init__(self, steps: list[Step], events: deque[str], state: ControllerState,
                 program: Program | None) -> None:
        self.steps = steps
        self.events = events
        self.state = state
        self.program = program

    def run(self, port: Port, line: str, values: list[str]) -> Result:
        """Run on ``values`` (the line's slot texts): (data lines, ERR code or None), with
        the interpreter's error handling (hil_sim.interpreter.Interpreter.run_line). The
        compiled runner takes the line where it can; where it leaves it, having changed
        nothing, the steps run it."""
        if self.program is not None:
            lines = run_plan(self.program, port, values, self.state)  # type: ignore[misc]
            if lines is not None:
                return lines, None
        out: list[str] = []
        try:
            for step in self.steps:
                step(port, values, out)
        except (CommandError, PmacSyntaxError) as exc:
            return out, exc.code
        except HOST_DATA_ERRORS as exc:
            self.events.append(f"line {line!r} refused: {exc!r}")
            return out, 3
        return out, None


class PlanCache:
    """Runs host command lines through plans where it can, else through ``interpreter``."""

    def __init__(self, interpreter: Interpreter) -> None:
        self.interpreter = interpreter
        self._plans: dict[str, Plan | None] = {}

    def run_line(self, port: Port, line: str) -> Result:
        """Execute one command line: (data lines, ERR code or None), as the interpreter."""
        it = self.interpreter
        if it.state.open_buffer is not None:
            return it.run_line(port, line)
        shape, values = split_slots(line)
        if shape is None:
            return it.run_line(port, line)
        try:
            plan = self._plans[shape]
        except KeyError:
            if len(self._plans) >= MAX_PLANS:
                self._plans.clear()
            plan = self._plans[shape] = compile_shape(shape, it)
        if plan is None:
            return it.run_line(port, line)
        return plan.run(port, line, values)


def python_split_slots(line: str) -> tuple[str | None, list[str]]:
    """``line`` cut at its slots: (its shape — the line with each slot's number replaced by a
    hole, ``\\x00`` — and the slots' numbers), or (None, []) for a line that has a ``\\x00``
    of its own, which a hole could not be told from. The reference of the compiled
    ``split_slots``."""
    if _HOLE in line:
        return None, []
    parts = _SLOT.split(line)  # text, letter, number, text, letter, number, …, text
    values = parts[2::3]
    parts[2::3] = [_HOLE] * len(values)
    return "".join(parts), values


#: ``python_split_slots``, compiled where the install built src/umac_ctrl/_pmactext.c: the
#: same shape and numbers, found by one pass where the regex engine tries a match at every
#: character, and the shape one str, hashed once to find its plan, where a tuple of the
#: texts between the slots was hashed part by part (docs/benchmarks.md, 2026-12-24).
split_slots: Callable[[str], tuple[str | None, list[str]]] = (
    python_split_slots if text_kernels is None else text_kernels.split_slots)


def compile_shape(shape: str, it: Interpreter) -> Plan | None:
    """The plan of a shape (the line with a hole for each slot's number), or None when it is
    outside the grammar."""
    try:
        ops = _Compiler(shape.upper(), it).ops()
    except ValueError:  # a number int() refuses: the interpreter says what to answer
        return None
    if ops is None:
        return None
    return Plan(_steps(it, ops), it.core.events, it.state, compiled_program(it, ops))


class _Compiler:
    def __init__(self, text: str, it: Interpreter) -> None:
        self.s = text
        self.i = 0
        self.slot = 0
        self.it = it

    def _blank(self) -> None:
        while self.i < len(self.s) and self.s[self.i] in _BLANK:
            self.i += 1

    def _digits(self) -> int | None:
        j = self.i
        while j < len(self.s) and "0" <= self.s[j] <= "9":
            j += 1
        if j == self.i:
            return None
        n, self.i = int(self.s[self.i : j]), j
        return n

    def _take_slot(self) -> int | None:
        if self.s.startswith(_HOLE, self.i):
            self.i += 1
            self.slot += 1
            return self.slot - 1
        return None

    def ops(self) -> list[Op] | None:
        ops: list[Op] = []
        while True:
            self._blank()
            if self.i >= len(self.s):
                return ops
            op = self._command()
            if op is None:
                return None
            ops.append(op)

    def _command(self) -> Op | None:
        s, c = self.s, self.s[self.i]
        after = s[self.i + 1 : self.i + 2]
        if c == "#":
            self.i += 1
            self._blank()
            n = self._digits()
            if n is None or not 1 <= n <= MAX_MOTORS:
                return None
            self._blank()
            if s.startswith("-", self.i):  # '#n->': an axis definition
                return None
            return _ADDRESS, n, 0
        if c in "PIM" and "0" <= after <= "9":
            self.i += 1
            return self._variable(c)
        if c == "O":
            self.i += 1
            k = self._take_slot()
            return None if k is None else (_OPEN, 0, k)
        if c in "PVF" and after in _ENDS_LETTER:
            self.i += 1
            return _READ, c, 0
        return None

    def _variable(self, letter: str) -> Op | None:
        n = self._digits()
        if n is None or n >= VAR_LIMITS[letter]:
            return None
        self._blank()
        nxt = self.s[self.i : self.i + 1]
        if nxt in (".", "-"):  # a range, an M-variable definition, or nonsense
            return None
        if nxt != "=":
            return letter, n, 0
        if letter != "P":
            return None
        self.i += 1
        k = self._take_slot()
        if k is None:
            return None
        self._blank()
        if self.s[self.i : self.i + 1] in tuple(_OPERATORS):
            return None
        return "P=", n, k


# ---------------------------------------------------------------------- compiled programs
#: The compiled plan runner (src/umac_ctrl/_pmactext.c), or None where the install has no
#: kernels: then every plan runs its steps. It runs a program of the operations below in
#: its order on the line's numbers, or, where a step could refuse the line or would look
#: anything up differently, returns None before it changes anything.
run_plan: Callable[[Program, Port, list[str], ControllerState], list[str] | None] | None = (
    None if text_kernels is None else text_kernels.run_plan)
_AMP_BIT, _OPEN_LOOP, _SET_P, _MOTOR_READ, _P_READ = range(5)  # run_plan's operations
#: (operations, whether one writes an output, how many read, the killed mode, what an
#: output sets besides itself, the motor left addressed or None, the amplifier bits).
Program = tuple[tuple[tuple[object, ...], ...], bool, int, MotorMode,
                tuple[tuple[str, object], ...], int | None, dict[MDef, int]]


def compiled_program(it: Interpreter, ops: list[Op]) -> Program | None:
    """``ops`` as a program of the compiled runner, or None where it has none for them: the
    runner reads amplifier bits (Mn39 as the cycle defines it) and P-variables, writes
    P-variables, and writes and reads servoed motors each named by a ``#n`` before it. An
    M-variable read keeps the definition last seen and its motor, as the step does; a line
    that comes when one is not an amplifier bit is left to the steps."""
    if run_plan is None:
        return None
    st = it.state
    program: list[tuple[object, ...]] = []
    reads, opens, motor = 0, False, None
    for kind, arg, k in ops:
        if kind == _ADDRESS:
            if arg not in st.motors:
                return None  # motors 9-32: a fresh throwaway one per command (state.motor)
            motor = arg
        elif kind in (_OPEN, _READ) and motor is None:
            return None  # the port's motor, whichever it is when the line comes
        elif kind == _OPEN:
            program.append((_OPEN_LOOP, motor, k))
            opens = True
        elif kind == _READ:
            program.append((_MOTOR_READ, motor, MOTOR_FIELDS[arg]))  # type: ignore[index]
        elif kind == "P=":
            program.append((_SET_P, arg, k))
        elif kind == "P":
            program.append((_P_READ, arg))
        elif kind == "M":
            d = st.mdefs.get(arg)  # type: ignore[call-overload]
            if d not in _AMP_BITS:
                return None  # an M-variable read through memory
            program.append((_AMP_BIT, arg, [d, _AMP_BITS[d]]))
        else:
            return None  # an I-variable's print format
        reads += kind in (_READ, "P", "M")
    return tuple(program), opens, reads, MotorMode.KILLED, OPEN_LOOP_STATE, motor, _AMP_BITS


# ---------------------------------------------------------------------- steps
def _steps(it: Interpreter, ops: list[Op]) -> list[Step]:
    """The steps of ``ops``: each run of motor commands (``#n``, ``O{v}``, ``P``, ``V``,
    ``F``) and each run of M-variable reads becomes one step, as a call per command is most of
    what a command costs; every other op one step."""
    steps: list[Step] = []
    i = 0
    while i < len(ops):
        kind = ops[i][0]
        j = i + 1
        if kind in _MOTOR_OPS or kind == "M":
            group = _MOTOR_OPS if kind in _MOTOR_OPS else ("M",)
            while j < len(ops) and ops[j][0] in group:
                j += 1
        run = ops[i:j]
        if kind in _MOTOR_OPS:
            steps.append(_motor_commands(it, run))
        elif kind == "M":
            steps.append(_read_ms(it, [n for _kind, n, _k in run]))
        elif kind == "P=":
            steps.append(_write_p(it, run[0][1], run[0][2]))
        else:
            steps.append(_read(it, kind, run[0][1]))
        i = j
    return steps


def _motor_commands(it: Interpreter, run: list[Op]) -> Step:
    """``#n``, ``O{v}`` and ``P``/``V``/``F`` reads of the addressed motor, in their order, as
    the interpreter runs them (hil_sim.interpreter ``open_loop``, ``MOTOR_VALUES``)."""
    st = it.state
    motors, motor = st.motors, st.motor
    items = [(kind, n if kind == _ADDRESS else (MOTOR_VALUES[n] if kind == _READ else k))
             for kind, n, k in run]
    opens = any(kind == _OPEN for kind, _n, _k in run)
    if items[0][0] is _ADDRESS:
        # Each command's motor is named in the line (the cycle's ``#1O{}#2O{}…`` and
        # ``#1P#2P…``): resolved once here, a run of one kind is a loop without branches.
        commands, n = [], 0
        for kind, arg in items:
            if kind is _ADDRESS:
                n = arg
            else:
                commands.append((kind, n, arg))
        kinds = {kind for kind, _n, _arg in commands}
        pairs = [(n, arg) for _kind, n, arg in commands]
        if kinds == {_READ}:
            return _motor_reads(motors, motor, pairs, last=n)
        if kinds == {_OPEN}:
            return _open_loops(it, motors, motor, pairs, last=n)

    def step(port: Port, values: list[str], out: list[str]) -> None:
        running = it.running_motors() if opens else None  # no command here starts or stops one
        for kind, arg in items:
            if kind is _ADDRESS:
                port.motor = arg
                continue
            m = motors.get(port.motor) or motor(port.motor)
            if kind is _READ:
                out.append(format_value(arg(m)))
            else:
                value = _slot_value(values[arg])
                if port.motor in running:  # type: ignore[operator]
                    raise CommandError(1)
                set_open_loop(m, value)

    return step


def _motor_reads(motors: dict[int, Motor], motor: Callable[[int], Motor],
                 reads: list[tuple[int, Callable[[Motor], float]]], *, last: int) -> Step:
    """A run of ``P``/``V``/``F`` reads of the motors named; ``last`` stays addressed."""

    def step(port: Port, values: list[str], out: list[str]) -> None:
        get = motors.get
        out.extend([format_value(value(get(n) or motor(n))) for n, value in reads])
        port.motor = last

    return step


def _open_loops(it: Interpreter, motors: dict[int, Motor], motor: Callable[[int], Motor],
                writes: list[tuple[int, int]], *, last: int) -> Step:
    """A run of ``O{v}`` commands (value slot numbers) to the motors named; ``last`` stays
    addressed, or the motor of a command that fails."""

    def step(port: Port, values: list[str], out: list[str]) -> None:
        running = it.running_motors()  # no command here starts or stops a program
        get = motors.get
        for n, k in writes:
            port.motor = n
            value = _slot_value(values[k])
            if n in running:
                raise CommandError(1)
            set_open_loop(get(n) or motor(n), value)
        port.motor = last

    return step


def _read(it: Interpreter, letter: str, n: int) -> Step:
    text = it.var_text  # the interpreter's print format ($ hex for address I-variables)

    def step(port: Port, values: list[str], out: list[str]) -> None:
        out.append(text(port, letter, n))

    return step


def _read_ms(it: Interpreter, ns: list[int]) -> Step:
    """Reads of M-variables ``ns``; those defined as a motor's amplifier-enabled bit are read
    from the motor's mode without building its status word."""
    st, text, motors = it.state, it.var_text, it.state.motors
    killed = MotorMode.KILLED
    # Per read: the definition last looked up and its motor (hashing a definition costs).
    seen = [[n, None, None] for n in ns]

    def step(port: Port, values: list[str], out: list[str]) -> None:
        mdefs = st.mdefs
        for item in seen:
            n = item[0]
            d = mdefs.get(n)
            if d is not item[1]:
                item[1], item[2] = d, _AMP_BITS.get(d)  # type: ignore[arg-type]
            amp = item[2]
            if amp is None:
                out.append(text(port, "M", n))
            else:
                out.append("0" if motors[amp].mode is killed else "1")

    return step


def _slot_value(text: str) -> float:
    """A slot's number as the interpreter reads it (``Scanner.number`` after an optional
    minus): the slot is a plain decimal, which ``float`` reads to the same value."""
    value = float(text)
    if not math.isfinite(value):  # hundreds of digits
        raise PmacSyntaxError(3, f"number {text} out of range")
    return value


def _write_p(it: Interpreter, n: int, k: int) -> Step:
    set_var = it.set_var

    def step(port: Port, values: list[str], out: list[str]) -> None:
        set_var(port, "P", n, _slot_value(values[k]))

    return step
