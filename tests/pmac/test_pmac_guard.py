"""The command guard, typed builders, the cycle line, and the terminal's parser."""

from __future__ import annotations

import math

import numpy as np
import pytest

from umac_ctrl.pmac import CycleExchange, GuardError, PmacProtocolError, commands, guard
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.exchange import max_serial_rate_hz, serial_cycle_bytes
from umac_ctrl.pmac.grammar import CommandSyntaxError, parse

REFUSED = ["1.0\r$$$***", "$$$", "$$$***", "$ $ $", "SAVE", "save", "S A V E", "#1K;",
           "PASSWORD=x", "DELETE GATHER", "P1=1\nP2=2", "#1K\x0b", "\x1b[A", "P1=nan", "P1=inf",
           "P1=1e5", "hello", "#1O", "P" * 1500, "", "   ", "P1=é", "LIST FOO 1", "^Q",
           "&1B0R", "#33P", "P8192", "#1O100.1"]


@pytest.mark.parametrize("text", REFUSED)
def test_terminal_refuses(text):
    with pytest.raises(GuardError):
        parse(text)


@pytest.mark.parametrize(("text", "sent"), [
    ("#1P#2P", ["#1P", "#2P"]),
    ("#1?PVF", ["#1?", "#1P", "#1V", "#1F"]),
    ("#1O-5.5 #2o3", ["#1O-5.5", "#2O3"]),
    ("#3K #3J/", ["#3K", "#3J/"]),
    ("p100..105", ["P100..105"]),
    ("P1000=12 I3=2", ["P1000=12", "I3=2"]),
    ("M162->D:$00008B", ["M162->D:$00008B"]),
    ("M131->X:$B0,21,1", ["M131->X:$0000B0,21,1"]),
    ("M166->X:$9D,0,24,S", ["M166->X:$00009D,0,24,S"]),
    ("M162->", ["M162->"]),
    ("&1B10R &1A &2??", ["&1B10R", "&1A", "&2??"]),
    ("list plc 1", ["LIST PLC 1"]),
    ("ENABLE PLC 1 DISABLE PLC 2", ["ENABLE PLC 1", "DISABLE PLC 2"]),
    ("VER CID TYPE", ["VER", "CID", "TYPE"]),
    ("^K", ["^K"]),
    ("^a", ["^A"]),
])
def test_terminal_parses(text, sent):
    assert [c.text for c in parse(text)] == sent


def test_syntax_errors_are_guard_errors():
    with pytest.raises(CommandSyntaxError):
        parse("FOO")


def test_commands_are_only_made_by_builders():
    with pytest.raises(GuardError):
        Command("$$$", 0, False)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "1", None, True, 1e13,
                                   np.float64("nan")])
def test_numbers_must_be_finite_numbers(value):
    with pytest.raises(GuardError):
        commands.set_var("P", 1, value)


@pytest.mark.parametrize(("value", "text"), [(12.5, "12.5"), (3, "3"), (-0.0, "0"),
                                             (1 / 3, "0.333333"), (np.int64(7), "7"),
                                             (1e-9, "0"), (-2.50, "-2.5")])
def test_number_format(value, text):
    assert guard.number(value, decimals=6) == text


def test_builders():
    assert commands.get_vars("P", 100, 105).expect_lines == 6
    assert commands.define_m(162, "D", 0x8B).text == "M162->D:$00008B"
    assert commands.plc_control_word(1).text == "RHY:$003101"
    assert commands.chain([commands.version(), commands.positions([1])]).expect_lines == 2
    for bad in (lambda: commands.define_m(1, "D", 0x8B, bit=3),
                lambda: commands.get_vars("P", 5, 4),
                lambda: commands.motor_reads([1], "Z"), lambda: commands.positions([]),
                lambda: commands.control(0x41), lambda: commands.chain([commands.kill_all()]),
                lambda: commands.list_program("PLC", 32)):
        with pytest.raises(GuardError):
            bad()


def test_cycle_line_and_parse():
    xch = CycleExchange([1, 2], 1000, 1001)
    assert xch.encode(np.array([1.25, -100.0]), 9) == \
        "#1O1.2500#2O-100.0000 P1000=9 #1P#2P #1V#2V P1001"
    r = xch.decode(["10.5", "-20", "0.25", "-1e-3", "9"])
    assert r.pos_counts.tolist() == [10.5, -20.0] and r.vel_counts.tolist() == [0.25, -0.001]
    assert r.echo == 9


@pytest.mark.parametrize("pct", [[np.nan, 0.0], [np.inf, 0.0], [100.5, 0.0], [0.0]])
def test_cycle_refuses_bad_outputs(pct):
    with pytest.raises(GuardError):
        CycleExchange([1, 2], 1000, 1001).encode(np.array(pct), 1)


@pytest.mark.parametrize("hb", [-1, 1 << 35, 1.5, True])
def test_cycle_refuses_bad_heartbeat(hb):
    with pytest.raises(GuardError):
        CycleExchange([1, 2], 1000, 1001).encode(np.zeros(2), hb)


@pytest.mark.parametrize("lines", [["1", "2", "3", "4"], ["1", "nan", "3", "4", "5"],
                                   ["1", "2", "3", "4", "5.5"], ["1e999", "2", "3", "4", "5"],
                                   ["1", "2", "3", "4", "0x5"]])
def test_cycle_refuses_bad_replies(lines):
    with pytest.raises(PmacProtocolError):
        CycleExchange([1, 2], 1000, 1001).decode(lines)


def test_serial_budget_formula():
    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    n = serial_cycle_bytes(xch)
    assert n == xch.request_bytes() + 1 + 6 * 15 + 6 * 11 + 12 + 1
    assert max_serial_rate_hz(n, 38400) == pytest.approx(38400 / (10 * n))
