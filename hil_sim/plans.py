"""Plans for command lines of a repeated shape, so that the cycle line is not parsed each time.

A host sends the same cycle line every cycle with other numbers in it (README "Running the
controller"). ``PlanCache.run_line`` cuts a line into its *shape*, the text around the numbers
written after ``=`` and ``O``, and those numbers; the first line of a shape is compiled into a
list of steps, and every later line of that shape runs the steps on its own numbers.

Only a small grammar is planned, chosen so that every line of a planned shape parses the same
way in the interpreter whatever its numbers: ``#n``; the addressed motor's ``O{v}``, ``P``,
``V``, ``F``; reads of ``Pn``, ``In``, ``Mn``; writes ``Pn={v}``; ``{v}`` a plain decimal
number. A plan keeps the parsing, not the meaning: its steps call the interpreter's own motor
command handlers and variable accessors, which look everything up when they run (the addressed
motor, M-variable definitions, variables), so a plan stays valid when the state changes.
Anything else — and every line while a buffer is open, which stores lines instead of running
them — goes to the interpreter (hil_sim.interpreter), the reference: tests/emulator/
test_plans.py checks that both give the same replies and leave the same state.
"""

from __future__ import annotations

import math
import re
from collections import deque
from collections.abc import Callable

from hil_sim.interpreter import (
    _MOTOR_CMDS,
    HOST_DATA_ERRORS,
    CommandError,
    Interpreter,
    Port,
    open_loop,
)
from hil_sim.memory import MOTOR_BLOCK, REG_STATUS1
from hil_sim.plc import VAR_LIMITS, PmacSyntaxError, Scanner
from hil_sim.state import MAX_MOTORS, N_MOTORS, ST1_AMP_ENABLED, MDef, MotorMode

MAX_PLANS = 256  # shapes remembered; a host sending ever new shapes only refills the cache
# A number written by '=' or '#nO': the interpreter reads the same characters as its value,
# unless an exponent or an operator follows, which the compiler refuses.
_SLOT = re.compile(r"(?<=[=Oo])(-?(?:[0-9]+\.?[0-9]*|\.[0-9]+))")
_HOLE = "\x00"  # a slot in the joined shape text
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


class Plan:
    """The compiled steps of one shape."""

    __slots__ = ("events", "steps")

    def __init__(self, steps: list[Step], events: deque[str]) -> None:
        self.steps = steps
        self.events = events

    def run(self, port: Port, line: str, values: list[str]) -> Result:
        """Run on ``values`` (the line's slot texts): (data lines, ERR code or None), with
        the interpreter's error handling (hil_sim.interpreter.Interpreter.run_line)."""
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
        self._plans: dict[tuple[str, ...], Plan | None] = {}

    def run_line(self, port: Port, line: str) -> Result:
        """Execute one command line: (data lines, ERR code or None), as the interpreter."""
        it = self.interpreter
        if it.state.open_buffer is not None:
            return it.run_line(port, line)
        parts = _SLOT.split(line)
        shape = tuple(parts[0::2])
        try:
            plan = self._plans[shape]
        except KeyError:
            if len(self._plans) >= MAX_PLANS:
                self._plans.clear()
            plan = self._plans[shape] = compile_shape(shape, it)
        if plan is None:
            return it.run_line(port, line)
        return plan.run(port, line, parts[1::2])


def compile_shape(shape: tuple[str, ...], it: Interpreter) -> Plan | None:
    """The plan of a shape (texts between slots), or None when it is outside the grammar."""
    if any(_HOLE in part for part in shape):
        return None
    try:
        steps = _Compiler(_HOLE.join(shape).upper(), it).steps()
    except ValueError:  # a number int() refuses: the interpreter says what to answer
        return None
    return None if steps is None else Plan(steps, it.core.events)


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

    def steps(self) -> list[Step] | None:
        out: list[Step] = []
        while True:
            self._blank()
            if self.i >= len(self.s):
                return out
            step = self._command()
            if step is None:
                return None
            out.append(step)

    def _command(self) -> Step | None:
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
            return _address(n)
        if c in "PIM" and "0" <= after <= "9":
            self.i += 1
            return self._variable(c)
        if c == "O":
            self.i += 1
            k = self._take_slot()
            return None if k is None else _open_loop(self.it, k)
        if c in "PVF" and after in _ENDS_LETTER:
            self.i += 1
            return _motor_read(self.it, c)
        return None

    def _variable(self, letter: str) -> Step | None:
        n = self._digits()
        if n is None or n >= VAR_LIMITS[letter]:
            return None
        self._blank()
        nxt = self.s[self.i : self.i + 1]
        if nxt in (".", "-"):  # a range, an M-variable definition, or nonsense
            return None
        if nxt != "=":
            return _read_m(self.it, n) if letter == "M" else _read(self.it, letter, n)
        if letter != "P":
            return None
        self.i += 1
        k = self._take_slot()
        if k is None:
            return None
        self._blank()
        if self.s[self.i : self.i + 1] in tuple(_OPERATORS):
            return None
        return _write_p(self.it, n, k)


# ---------------------------------------------------------------------- steps
def _address(n: int) -> Step:
    def step(port: Port, values: list[str], out: list[str]) -> None:
        port.motor = n

    return step


def _read(it: Interpreter, letter: str, n: int) -> Step:
    text = it.var_text  # the interpreter's print format ($ hex for address I-variables)

    def step(port: Port, values: list[str], out: list[str]) -> None:
        out.append(text(port, letter, n))

    return step


def _read_m(it: Interpreter, n: int) -> Step:
    st, text, motors = it.state, it.var_text, it.state.motors
    killed = MotorMode.KILLED
    seen: list = [None, None]  # the definition last looked up and its motor (hashing costs)

    def step(port: Port, values: list[str], out: list[str]) -> None:
        d = st.mdefs.get(n)
        if d is not seen[0]:
            seen[:] = d, _AMP_BITS.get(d)  # type: ignore[arg-type]
        motor = seen[1]
        if motor is None:
            out.append(text(port, "M", n))
        else:
            out.append("0" if motors[motor].mode is killed else "1")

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


def _motor_read(it: Interpreter, letter: str) -> Step:
    """The interpreter's own handler of ``P``, ``V`` or ``F`` for the addressed motor, so that
    a plan and the interpreter cannot differ in what a motor command does."""
    handler, nothing = _MOTOR_CMDS[letter], Scanner("")  # they read nothing after the letter

    def step(port: Port, values: list[str], out: list[str]) -> None:
        handler(it, port, nothing, out)

    return step


def _open_loop(it: Interpreter, k: int) -> Step:
    """``O{v}`` through the interpreter's own ``open_loop``, on the slot's value."""

    def step(port: Port, values: list[str], out: list[str]) -> None:
        open_loop(it, port, _slot_value(values[k]))

    return step
