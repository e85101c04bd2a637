"""Clocks (stepped and real time), determinism, and the PLC language subset."""

from __future__ import annotations

import threading
import time

import pytest

from hil_sim.emulator import Emulator


def plc(emu, n: int, *lines: str) -> None:
    for line in (f"OPEN PLC {n} CLEAR", *lines, "CLOSE"):
        assert emu.command(line) == b"\x06", line


def test_stepped_mode_is_bit_for_bit_repeatable(cfg):
    runs = []
    for _ in range(2):
        e = Emulator(cfg.machine, cfg.plant, realtime=False, seed=7)
        e.command("#1J/#2J/#3J/#4O3#5O-2#6J/")
        e.advance(0.3)
        e.command("#6J^50000")
        e.advance(0.2)
        runs.append((list(e.core.wired.sim.x), [e.motor(n)["counts"] for n in range(1, 9)]))
    assert runs[0] == runs[1]


def test_nothing_happens_between_steps(emu):
    emu.command("#1O20")
    before = emu.snapshot()
    assert emu.snapshot() == before
    emu.advance(0.01)
    assert emu.snapshot()["q"] != before["q"]


def test_advance_counts_ticks_of_the_servo_clock(emu):
    assert emu.advance(1.0) == round(emu.servo_hz)
    assert emu.ticks == round(emu.servo_hz)
    assert emu.time == pytest.approx(emu.ticks / emu.servo_hz)


def test_open_loop_output_reaches_the_amplifier_at_the_next_tick(emu):
    emu.command("#4O12.5")
    assert emu.motor(4)["output_pct"] == 0.0
    emu.advance_ticks(1)
    assert emu.motor(4)["output_pct"] == 12.5


def test_killed_joints_are_held_by_their_brakes(emu):
    q0 = emu.snapshot()["q"]
    emu.advance(0.5)
    assert emu.snapshot()["q"] == q0
    emu.command("#1O0")  # amplifier on, brake released, no force: the slider sinks
    emu.advance(0.2)
    assert emu.snapshot()["q"][0] > q0[0]


def test_realtime_clock_runs_and_stops(cfg):
    e = Emulator(cfg.machine, cfg.plant, realtime=True)
    with pytest.raises(RuntimeError):
        e.advance(0.1)
    e.start()
    try:
        deadline = time.monotonic() + 10.0
        while e.ticks < 200:
            assert time.monotonic() < deadline, "the servo clock did not run"
            time.sleep(0.01)
    finally:
        e.stop()
    ticks = e.ticks
    assert not any(t.name == "pmac-servo" for t in threading.enumerate())
    time.sleep(0.05)
    assert e.ticks == ticks  # stopped means stopped
    e.stop()  # idempotent


def test_stepped_emulator_refuses_start(emu):
    with pytest.raises(RuntimeError):
        emu.start()


def test_plc_runs_one_scan_per_tick_with_i5(emu):
    plc(emu, 2, "P10=P10+1")
    emu.command("ENABLE PLC 2")
    emu.advance_ticks(5)
    assert emu.get_var("P", 10) == 0  # I5=1: background PLCs off
    emu.command("I5=2")
    emu.advance_ticks(5)
    assert emu.get_var("P", 10) == 5
    emu.command("DISABLE PLC 2")
    emu.advance_ticks(5)
    assert emu.get_var("P", 10) == 5


def test_plc0_is_foreground(emu):
    plc(emu, 0, "P11=P11+1")
    emu.command("ENABLE PLC 0 I5=1")
    emu.advance_ticks(3)
    assert emu.get_var("P", 11) == 3


def test_while_loop_ends_the_scan_each_pass(emu):
    plc(emu, 3, "P20=P20+1", "WHILE (P21 < 3)", "P21=P21+1", "ENDWHILE", "P22=P22+1")
    emu.command("I5=2 ENABLE PLC 3")
    emu.advance_ticks(1)
    assert (emu.get_var("P", 20), emu.get_var("P", 21), emu.get_var("P", 22)) == (1, 1, 0)
    emu.advance_ticks(3)  # two more loop passes, then the condition fails and the pass ends
    assert (emu.get_var("P", 20), emu.get_var("P", 21), emu.get_var("P", 22)) == (1, 3, 1)
    emu.advance_ticks(1)  # the next scan starts at the top again
    assert (emu.get_var("P", 20), emu.get_var("P", 21), emu.get_var("P", 22)) == (2, 3, 2)


def test_if_else_and_conditions(emu):
    plc(emu, 4, "IF (P30 > 1 AND P31 = 0)", "P32=1", "ELSE", "P32=2", "ENDIF",
        "IF (P30 !> 1 OR P31 != 0) P33=P33+1")  # fmt: skip
    emu.command("I5=2 ENABLE PLC 4 P30=2")
    emu.advance_ticks(1)
    assert (emu.get_var("P", 32), emu.get_var("P", 33)) == (1, 0)
    emu.command("P31=1")
    emu.advance_ticks(1)
    assert (emu.get_var("P", 32), emu.get_var("P", 33)) == (2, 1)


def test_timers_count_down_every_servo_cycle(emu):
    emu.command("I5111=100 I5112=10")
    emu.advance_ticks(30)
    assert emu.command("I5111 I5112") == b"70\r-20\r\x06"


def test_cmd_and_address_from_a_plc(emu):
    plc(emu, 5, "ADDRESS#3", 'CMD"J/"', "ADDRESS&2", "Q7=5", "DISABLE PLC 5")
    emu.command("I5=2 ENABLE PLC 5")
    emu.advance_ticks(1)
    assert emu.motor(3)["mode"] == "closed_loop"
    assert emu.command("&2Q7") == b"5\r\x06"
    assert not emu.plc_running(5)


def test_cmd_ctrl_k_from_a_plc_kills_all(emu):
    emu.command("#1J/#2J/#7J/")
    plc(emu, 6, "IF (P40 = 1)", "CMD^K", "ENDIF")
    emu.command("I5=2 ENABLE PLC 6")
    emu.advance_ticks(3)
    assert not emu.motor(1)["killed"]
    emu.command("P40=1")
    emu.advance_ticks(1)
    assert all(emu.motor(n)["killed"] for n in range(1, 9))


def test_m_variables_in_a_plc(emu):
    emu.command("M1->Y:$010010,0,8 M2->X:$0000B0,19,1")
    plc(emu, 7, "M1=M1+3", "P41=M2")
    emu.command("I5=2 ENABLE PLC 7 #1J/")
    emu.advance_ticks(2)
    assert emu.get_var("M", 1) == 6 and emu.get_var("P", 41) == 1


def test_a_plc_that_fails_at_run_time_is_disabled(emu):
    plc(emu, 8, "P50=1/P51")
    emu.command("I5=2 ENABLE PLC 8")
    emu.advance_ticks(1)
    assert not emu.plc_running(8)
    assert any("PLC 8" in ev for ev in emu.snapshot()["events"])


def test_opening_a_plc_buffer_pauses_it(emu):
    plc(emu, 9, "P60=P60+1")
    emu.command("I5=2 ENABLE PLC 9")
    emu.advance_ticks(2)
    emu.command("OPEN PLC 9")
    emu.advance_ticks(2)
    assert emu.get_var("P", 60) == 2
    emu.command("CLOSE")
    emu.advance_ticks(2)
    assert emu.get_var("P", 60) == 4


def test_computed_indices_and_functions(emu):
    plc(emu, 10, "P(P70+100)=SQRT(16)+ABS(-1)+INT(2.7)", "DISABLE PLC 10")
    emu.command("P70=5 I5=2 ENABLE PLC 10")
    emu.advance_ticks(1)
    assert emu.get_var("P", 105) == 7.0
