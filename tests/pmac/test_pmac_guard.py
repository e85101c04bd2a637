"""The command guard, typed builders, the cycle line, and the terminal's parser."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from umac_ctrl.pmac import CycleExchange, GuardError, PmacProtocolError, commands, guard
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.exchange import MAX_HEARTBEAT, max_serial_rate_hz, serial_cycle_bytes
from umac_ctrl.pmac.grammar import CommandSyntaxError, parse

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware_programs"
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
        "M139 M239 #1O1.2500#2O-100.0000 P1000=9 #1P#2P #1V#2V P1001 P1000"
    assert xch.expect_lines == 8
    r = xch.decode(["1", "0", "10.5", "-20", "0.25", "-1e-3", "8", "9"], 9)
    assert r.pos_counts == [10.5, -20.0] and r.vel_counts == [0.25, -0.001]
    assert all(type(a) is bool for a in r.amp_enabled) and r.amp_enabled == [True, False]
    assert r.echo == 8


def test_setup_commands_define_the_amplifier_bits_as_mvars_pmc_does():
    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    texts = [c.text for c in xch.setup_commands()]
    assert texts[0] == "M139->X:$0000B0,19,1" and texts[1] == "M239->X:$000130,19,1"
    mvars = (FIRMWARE / "mvars.pmc").read_text().splitlines()
    assert texts == [ln for ln in mvars if ln[:1] == "M" and ln.split("->")[0].endswith("39")]
    assert all(c.expect_lines == 0 for c in xch.setup_commands())


GOOD = ["1", "1", "10.5", "-20", "0.25", "-1e-3", "8", "9"]


@pytest.mark.parametrize("lines", [
    ["1", "1", "1", "2", "3", "4", "5"],  # a line short
    ["1", "1", "1", "nan", "3", "4", "5", "9"],
    ["1", "1", "1", "2", "3", "4", "5.5", "9"],  # a fractional echo
    ["1", "1", "1e999", "2", "3", "4", "5", "9"],
    ["1", "1", "1", "2", "3", "4", "0x5", "9"],
    ["1", "1", "9" * 400, "2", "3", "4", "5", "9"],  # a mantissa float() turns into inf
    ["1", "1", "1", "2", "3", "4", "9" * 400, "9"],  # the same as the echo
    ["1", "1", "1", "2", "3", "4", "5", "9" * 400],  # and as the read-back
    ["1", "2", "1", "2", "3", "4", "5", "9"],  # an amplifier bit that is not a bit
    ["-1", "1", "1", "2", "3", "4", "5", "9"],
    ["0.5", "1", "1", "2", "3", "4", "5", "9"],
])
def test_cycle_refuses_bad_replies(lines):
    xch = CycleExchange([1, 2], 1000, 1001)
    xch.decode(GOOD, 9)
    with pytest.raises(PmacProtocolError):
        xch.decode(lines, 9)
    r = xch.reading  # a refused reply leaves the last good reading as it was
    assert r.pos_counts == [10.5, -20.0] and all(r.amp_enabled) and r.echo == 8


@pytest.mark.timeout(10)
def test_long_digit_runs_do_not_make_the_reply_regex_backtrack():
    # With an ambiguous NUMBER pattern this takes longer than the age of the universe.
    with pytest.raises(PmacProtocolError, match="not a number"):
        CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001).decode(["9" * 100] * 19 + ["x"], 9)


@pytest.mark.parametrize("readback", ["8", "10", "9.5", "0"])
def test_cycle_refuses_a_stale_reply(readback):
    with pytest.raises(PmacProtocolError, match="stale reply"):
        CycleExchange([1, 2], 1000, 1001).decode([*GOOD[:-1], readback], 9)


@pytest.mark.parametrize("pct", [[np.nan, 0.0], [np.inf, 0.0], [100.5, 0.0], [0.0]])
def test_cycle_refuses_bad_outputs(pct):
    with pytest.raises(GuardError):
        CycleExchange([1, 2], 1000, 1001).encode(np.array(pct), 1)


@pytest.mark.parametrize("hb", [-1, 1 << 35, 1.5, True])
def test_cycle_refuses_bad_heartbeat(hb):
    with pytest.raises(GuardError):
        CycleExchange([1, 2], 1000, 1001).encode(np.zeros(2), hb)


def test_serial_budget_formula():
    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    n = serial_cycle_bytes(xch)
    assert n == xch.request_bytes() + 1 + 6 * 2 + 6 * 15 + 6 * 11 + 2 * 12 + 1
    assert xch.request_bytes() == len(xch.encode(np.full(6, -100.0), MAX_HEARTBEAT))
    assert n == 364  # the README figure: at most 10.5 cycles/s at 38400 baud, 31.6 at 115200
    assert max_serial_rate_hz(n, 38400) == pytest.approx(38400 / (10 * n))
