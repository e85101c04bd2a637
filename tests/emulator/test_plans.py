"""Plans (hil_sim.plans) against the interpreter: the same replies and the same state after
every line, over the interpreter's own cases, hand-picked state changes and random lines —
each run by the compiled plan runner where it takes the line, and by the plans' steps alone."""

from __future__ import annotations

import dataclasses

import pytest
import test_interpreter
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_sim import plans
from hil_sim.emulator import Emulator
from hil_sim.memory import read_m
from hil_sim.plans import _AMP_BITS
from hil_sim.state import MotorMode
from umac_ctrl.compiled import text_kernels

CYCLE = ("M139M239M339M439M539M639 #1O{0}#2O{1}#3O{2}#4O{3}#5O{4}#6O{5} P1000={6} "
         "#1P#2P#3P#4P#5P#6P #1V#2V#3V#4V#5V#6V P1001 P1000")  # fmt: skip
AMP_DEFS = " ".join(f"M{m}39->X:${0x80 * m + 0x30:06X},19,1" for m in range(1, 7))


class Pair:
    """Two identical stepped emulators: ``plan`` runs lines as served, ``ref`` through the
    interpreter alone."""

    def __init__(self, cfg) -> None:
        self.plan = Emulator(cfg.machine, cfg.plant, realtime=False, seed=3)
        self.ref = Emulator(cfg.machine, cfg.plant, realtime=False, seed=3)
        self.ref.core.run_line = self.ref.core.interpreter.run_line  # the reference path
        self.run("I3=2 I6=1")

    def run(self, line: str) -> bytes:
        got, want = self.plan.command(line), self.ref.command(line)
        assert got == want, line
        assert state_of(self.plan) == state_of(self.ref), line
        return got

    def ticks(self, n: int) -> None:
        self.plan.advance_ticks(n)
        self.ref.advance_ticks(n)


def state_of(emu: Emulator) -> dict:
    """Everything a line can change, as plain values."""
    core = emu.core
    s = core.state
    port = emu._default_session.port
    return {
        "ivars": dict(s.ivars), "p": list(s.p), "mdefs": dict(s.mdefs), "memory": dict(s.memory),
        "motors": {n: dataclasses.asdict(m) for n, m in s.motors.items()},
        "cs": {n: (dict(c.axes), c.program, c.feed_pct, c.held, dict(c.q), c.running)
               for n, c in s.cs.items()},
        "buffers": {(b.kind, b.n): list(b.lines) for b in (*s.progs.values(), *s.plcs.values())},
        "open": None if s.open_buffer is None else (s.open_buffer.kind, s.open_buffer.n),
        "plcs": sorted(s.plc_enabled), "port": (port.motor, port.cs),
        "events": list(core.events), "dpram": core.dpram.read(0, 64),
    }  # fmt: skip


class Runs:
    """The compiled runner, counting the lines it ran and those it left to the steps."""

    def __init__(self) -> None:
        self.ran = self.left = 0

    def __call__(self, program, port, values, state):
        lines = text_kernels.run_plan(program, port, values, state)
        if lines is None:
            self.left += 1
        else:
            self.ran += 1
        return lines


@pytest.fixture(autouse=True, params=["compiled", "steps"])
def runs(request, monkeypatch):
    """Every test twice: with the compiled runner where the install has it, and without."""
    if request.param == "steps":
        monkeypatch.setattr(plans, "run_plan", None)
        return None
    if text_kernels is None:
        pytest.skip("the install has no compiled kernels")
    counter = Runs()
    monkeypatch.setattr(plans, "run_plan", counter)
    return counter


@pytest.fixture
def pair(cfg):
    return Pair(cfg)


@pytest.mark.parametrize(("setup", "line", "_reply"),
                         test_interpreter.test_command_line.pytestmark[0].args[1])
def test_interpreter_cases_give_the_same_replies_and_state(pair, setup, line, _reply):
    for text in setup:
        pair.run(text)
    pair.run(line)
    pair.run(line)  # the second time through its plan, when it has one


def test_the_cycle_line_is_planned_and_follows_the_motors(pair, runs):
    pair.run(AMP_DEFS)
    pair.run("#1J/#2J/#3J/#4J/#5J/#6J/")
    for k in range(20):
        pct = [f"{(-1) ** k * 3.5 * (j + 1) / (k + 1):.4f}" for j in range(6)]
        reply = pair.run(CYCLE.format(*pct, k))
        assert reply.count(b"\r") == 20 and reply.endswith(f"\r{k}\r\x06".encode())
        pair.ticks(2)
    assert [p for p in pair.plan.core.plans._plans.values() if p is not None]
    if runs is not None:
        assert (runs.ran, runs.left) == (20, 0)  # every one, the first once it is compiled
    pair.run("#1K#2K")  # killed motors read 0 in their Mn39
    assert pair.run("M139M239M339") == b"0\r0\r1\r\x06"


def test_the_compiled_runner_leaves_a_line_it_cannot_run_whole_to_the_steps(pair, runs):
    """A program running, a number out of range, an M-variable defined anew: the runner
    changes nothing and the steps answer (and refuse) as the interpreter; once the cause is
    gone, the runner takes the line again, from the new definitions."""
    pair.run(AMP_DEFS)
    pair.run("OPEN PROG 1 CLEAR")
    pair.run("DWELL 10000")
    pair.run("CLOSE")
    pair.run("#1J/ #2J/")
    line = "M139M239 #2O{} P7={} #2P#2V#2F P7 #1O0"
    pair.run(line.format(1.5, 1))
    pair.run("&1#1->1000X #1J/ &1B1R")
    assert pair.run(line.format(2.5, 2)).endswith(b"\x07ERR001\r")  # #1 is in &1, which runs
    pair.run("&1A")
    pair.run(line.format(3.5, 3))
    pair.run(line.format("9" * 400, 4))  # the steps refuse it at #2O
    pair.run("M139->X:$0000B0,18,1")  # the open-loop bit: an M-variable read through memory
    pair.run(line.format(4.5, 5))
    pair.run(AMP_DEFS)  # the amplifier bit again, a new definition of it
    pair.run(line.format(5.5, 6))
    pair.run(line.format(6.5, 7))
    if runs is not None:
        # left: the running program, the number out of range, M139 through memory
        assert (runs.ran, runs.left) == (4, 3)


@pytest.mark.skipif(text_kernels is None, reason="the install has no compiled kernels")
def test_the_compiled_runner_refuses_a_malformed_program(pair):
    emu = pair.plan
    port, st = emu._default_session.port, emu.core.state
    with pytest.raises(TypeError):
        text_kernels.run_plan((), port, [], st)
    with pytest.raises(TypeError):
        text_kernels.run_plan(((), False, 0, None, (), None), port, [], st)  # no amplifier bits

    def program(*ops, reads=0):
        return ops, False, reads, MotorMode.KILLED, (), None, _AMP_BITS

    with pytest.raises(ValueError, match="fewer reads"):
        text_kernels.run_plan(program(reads=1), port, [], st)
    with pytest.raises(ValueError, match="more reads"):
        text_kernels.run_plan(program((plans._P_READ, 1)), port, [], st)
    assert text_kernels.run_plan(program((9, 1)), port, [], st) is None  # no such operation
    assert text_kernels.run_plan(program((plans._P_READ, 8192), reads=1), port, [], st) is None
    assert text_kernels.run_plan(program((plans._AMP_BIT, 139, None), reads=1),
                                 port, [], st) is None  # no [definition, motor]
    for slot in (-1, 1, "0"):  # one slot: 0 is the only one
        assert text_kernels.run_plan(program((plans._SET_P, 1, slot)), port, ["5"], st) is None
        assert text_kernels.run_plan(program((plans._OPEN_LOOP, 1, slot)), port, ["5"],
                                     st) is None
    assert text_kernels.run_plan(program([plans._P_READ, 1], reads=1), port, [], st) is None
    bad_state = ((((plans._OPEN_LOOP, 1, 0),), True, 0, MotorMode.KILLED, ("mode",), None,
                  _AMP_BITS))
    with pytest.raises(TypeError, match="pairs"):
        text_kernels.run_plan(bad_state, port, ["5"], st)


def test_an_open_buffer_takes_a_planned_line_into_the_program(pair):
    pair.run("P1=1 P2=1")
    pair.run("P1=2 P2=2")
    pair.run("OPEN PLC 5 CLEAR")
    assert pair.run("P1=3 P2=3") == b"\x06"  # stored, not run
    pair.run("CLOSE")
    assert pair.plan.get_var("P", 1) == 2.0
    assert pair.run("LIST PLC 5") == b"P1=3 P2=3\r\x06"
    assert pair.run("P1=4 P2=4 P1") == b"4\r\x06"


def test_redefined_m_variables_and_framing_are_followed(pair):
    pair.run("M139->X:$0000B0,19,1 #1J/")
    assert pair.run("M139 P1=5") == b"1\r\x06"
    pair.run("M139->X:$0000B0,18,1")  # the open-loop bit instead
    assert pair.run("M139 P1=6") == b"0\r\x06"
    pair.run("M139->Y:$010010,0,8 M139=7")
    assert pair.run("M139 P1=7") == b"7\r\x06"
    pair.run("I3=1")
    assert pair.run("M139 P1=8") == b"\n7\r\n"
    pair.run("I3=2 M139->*")
    assert pair.run("M139 P1=9") == b"0\r\x06"


def test_a_refused_output_keeps_the_data_before_it(pair):
    pair.run("OPEN PROG 1 CLEAR")
    pair.run("DWELL 10000")
    pair.run("CLOSE")
    pair.run("&1#1->1000X #1J/ &1B1R")
    assert pair.run("#2O1.5 P2=1 P2 #1O2.5 P3=1") == b"1\r\x07ERR001\r"
    assert pair.run("#2O-1.5 P2=2 P2 #1O-2.5 P3=2") == b"2\r\x07ERR001\r"
    assert pair.plan.get_var("P", 3) == 0.0
    pair.run("&1A")
    assert pair.run("#2O1.5 P2=3 P2 #1O7 P3=1") == b"3\r\x06"


@pytest.mark.parametrize("line", [
    "P1=" + "9" * 400, "#1O-" + "9" * 400, "P1=5+1", "P1=5 *2", "P1=5E3", "#1O5E1",
    "#1O1.2.3", "P1=.5", "P1=5.", "P1=-0", "#1O-.5", "#1O+5", "P1= 5", "#1 O5", "# 1P",
    "#1->X", "#1 ->X", "P1..3", "P1 ..3", "M1->D:$10", "#1PV", "#1VER", "#1P#2", "P1=5P1",
    "p1=5 p1 #1o5 #1p", "#0P", "#9P", "P8191=1 P8191", "P8192=1", "I5=2", "M1=3",
    "#" + "1" * 5000 + "P", "P1=5;comment", "#1O5\x00P1", "I10 I3", "P1 P2 P3",
])  # fmt: skip
def test_edge_lines_twice(pair, line):
    pair.run(line)
    pair.run(line.replace("5", "6"))
    pair.run(line)


def test_the_amplifier_bit_read_equals_the_status_word_read(pair):
    core = pair.plan.core
    for d, n in _AMP_BITS.items():
        m = core.state.motors[n]
        for mode in MotorMode:
            m.mode = mode
            want = read_m(core.state, core.dpram, d)
            core.state.mdefs[1] = d
            assert pair.plan.command("M1") == f"{want:g}\r\x06".encode()
            assert pair.plan.command("M1 P0=0") == f"{want:g}\r\x06".encode()  # planned


# ---------------------------------------------------------------------- random lines
_NUM = st.one_of(
    st.integers(-10**6, 10**6).map(str),
    st.floats(-200, 200, allow_nan=False).map(lambda x: f"{x:.4f}"),
    st.sampled_from(["0", "-0", ".5", "5.", "-.25", "1e3", "9" * 320, "1.2.3", "$10", "+3"]),
)
_SETUP = ["OPEN PROG 1 CLEAR", "DWELL 50", "CLOSE", "&1#1->1000X", "&1B1R", "&1A", "#1J/",
          "#2J/", "#3K", AMP_DEFS, "M1->Y:$010010,0,8", "I3=1", "I3=2", "I6=3",
          "OPEN PLC 3 CLEAR", "P9=P9+1", "CLOSE", "I5=2 ENABLE PLC 3", "$$$"]  # fmt: skip


@st.composite
def _token(draw) -> tuple[str, str]:
    """(text, number): the number is "" or what a line of the same shape may change."""
    kind = draw(st.sampled_from("#OPVFpimx= "))
    if kind == "#":
        return f"#{draw(st.integers(0, 9))}", ""
    if kind == "O":
        return "O", draw(_NUM)
    if kind in "PVF":
        return kind, ""
    if kind in "pim":
        letter = draw(st.sampled_from(["P", "I", "M", "p", "m", "Q"]))
        text = f"{letter}{draw(st.sampled_from([0, 1, 39, 139, 1000, 8191, 8192]))}"
        return (f"{text}=", draw(_NUM)) if draw(st.booleans()) else (text, "")
    if kind == "=":
        return draw(st.sampled_from(["=", "->", "..2", "*2", "+", "-", "E3", ";x", "&2", "J/"])), ""
    if kind == "x":
        return draw(st.sampled_from(["VER", "K", "?", "J=", "\t", "M139->", "%50"])), ""
    return " ", ""


@settings(max_examples=150, deadline=None)
@given(setup=st.lists(st.sampled_from(_SETUP), max_size=4),
       shape=st.lists(st.tuples(_token(), st.booleans()), min_size=1, max_size=12),
       other=st.lists(_NUM, min_size=12, max_size=12))
def test_random_lines_run_the_same_through_plans(cfg, setup, shape, other):
    pair = Pair(cfg)
    for text in setup:
        pair.run(text)
    first = "".join(text + num + (" " if space else "") for (text, num), space in shape)
    pair.run(first)
    pair.ticks(3)
    pair.run(first)
    # the same text with other numbers: what was compiled from the first line runs them
    nums = iter(other)
    second = "".join(text + (next(nums) if num else "") + (" " if space else "")
                     for (text, num), space in shape)  # fmt: skip
    pair.run(second)
