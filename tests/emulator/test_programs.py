"""Motion programs: download, LIST round trip, run to completion; PVT tracking by the native PID."""

from __future__ import annotations

import math

import pytest

ACK = b"\x06"
PVT_MS = 50
MOVE_S = 1.0
SLIDER_COUNTS_PER_M = 419430400.0
# The plant's disturbance (10 N + 5 N sinusoids) and Coulomb friction move a held slider by
# about 10 µm: "in position" means within 20 µm here.
HOLD_COUNTS = 20e-6 * SLIDER_COUNTS_PER_M


def send(emu, *lines: str) -> None:
    for line in lines:
        reply = emu.command(line)
        assert reply.endswith(ACK), (line, reply)


def smooth(t: float) -> tuple[float, float]:
    """Quintic 0 → 1 over MOVE_S: (position, velocity per second)."""
    u = min(max(t / MOVE_S, 0.0), 1.0)
    return u**3 * (10 - 15 * u + 6 * u * u), 30 * u * u * (1 - u) ** 2 / MOVE_S


def pvt_lines(start: dict[str, float], travel: dict[str, float]) -> list[str]:
    lines = []
    for k in range(1, round(MOVE_S * 1000 / PVT_MS) + 1):
        s, v = smooth(k * PVT_MS / 1000.0)
        lines.append(" ".join(
            f"{a}{start[a] + d * s:.3f}:{d * v:.3f}" for a, d in travel.items()
        ))  # fmt: skip
    return lines


def closed_loop(emu, motors=(1, 2, 3, 4, 5, 6)) -> None:
    """Close the loops; the mechanism couples the joints, so a held joint needs the others."""
    send(emu, "".join(f"#{n}J/" for n in motors))
    emu.advance(0.5)  # the integrators take up gravity


def test_download_list_round_trip(emu):
    body = ["LINEAR", "INC", "TA100 F5000", "X1000", "DWELL 50", "P10 = P10 + 1", "X-1000"]
    send(emu, "OPEN PROG 7 CLEAR", *body, "CLOSE")
    listed = emu.command("LIST PROG 7").decode().split("\r")
    assert listed[-1] == "\x06"
    assert listed[:-1] == ["LINEAR", "INC", "TA100 F5000", "X1000", "DWELL 50", "P10 = P10 + 1",
                           "X-1000"]  # fmt: skip


def test_listing_normalises_case_comments_and_spaces(emu):
    send(emu, "open prog 8 clear", "linear   ; the mode", 'cmd"#1j/"', "close")
    assert emu.command("LIST PROG 8") == b'LINEAR\rCMD"#1j/"\r\x06'


def test_open_clear_empties_and_reopen_appends(emu):
    send(emu, "OPEN PROG 9 CLEAR", "LINEAR", "CLOSE", "OPEN PROG 9", "ABS", "CLOSE")
    assert emu.command("LIST PROG 9") == b"LINEAR\rABS\r\x06"
    send(emu, "OPEN PROG 9 CLEAR", "CLOSE")
    assert emu.command("LIST PROG 9") == ACK


def test_bad_buffer_line_is_refused_and_not_stored(emu):
    send(emu, "OPEN PLC 5 CLEAR")
    assert emu.command("IF (P1 = ") == b"\x07ERR003\r"
    send(emu, "P1 = 2", "CLOSE")
    assert emu.command("LIST PLC 5") == b"P1 = 2\r\x06"


def test_structure_error_is_reported_on_close(emu):
    send(emu, "OPEN PLC 6 CLEAR", "IF (P1 = 1)", "P2 = 1")
    assert emu.command("CLOSE") == b"\x07ERR009\r"


def test_linear_program_runs_to_completion(emu):
    closed_loop(emu)
    start = emu.core.state.motors[1].cmd_pos
    send(emu, "&1#1->X", "OPEN PROG 1 CLEAR", "LINEAR INC TA50 F20000", "X4000", "P20=1",
         "CLOSE", "&1B1R")  # fmt: skip
    emu.advance(0.05)
    assert emu.command("&1??")[:6] == b"000001"  # running
    emu.advance(1.0)
    assert emu.command("&1??")[:6] == b"000000"
    assert emu.get_var("P", 20) == 1.0
    assert emu.core.state.motors[1].cmd_pos == pytest.approx(start + 4000)
    emu.advance(0.5)
    assert emu.motor(1)["counts"] == pytest.approx(start + 4000, abs=HOLD_COUNTS)


def test_abort_stops_a_program(emu):
    closed_loop(emu, (1,))
    send(emu, "&1#1->X", "OPEN PROG 2 CLEAR", "LINEAR INC TM1000", "X100000", "CLOSE", "&1B2R")
    emu.advance(0.3)
    send(emu, "&1A")
    assert emu.command("&1??")[:6] == b"000000"
    held = emu.core.state.motors[1].cmd_pos
    emu.advance(0.2)
    assert emu.core.state.motors[1].cmd_pos == held


def test_while_loop_program_with_moves(emu):
    closed_loop(emu, (1,))
    send(emu, "&1#1->X", "OPEN PROG 4 CLEAR", "P30=0", "LINEAR INC TM20 TA10",
         "WHILE (P30 < 3)", "X100", "P30=P30+1", "ENDWHILE", "CLOSE", "&1B4R")  # fmt: skip
    emu.advance(0.5)
    assert emu.get_var("P", 30) == 3.0
    assert emu.command("&1??")[:6] == b"000000"


def test_pvt_program_is_followed_by_the_native_pid(emu):
    """Six joints, 10 mm / 1 rad quintic moves in 50-ms PVT segments: the PMAC's own PID
    (the commissioned gains, with velocity and acceleration feed-forward) keeps every slider
    within 50 µm and every wheel within 2 mrad of the commanded path."""
    closed_loop(emu)
    axes = dict(zip("XYZUVW", range(1, 7), strict=True))
    start = {a: emu.core.state.motors[m].cmd_pos for a, m in axes.items()}
    wheel = emu.core.wired.encoders.counts_per_unit[2]
    travel = {a: (0.010 * SLIDER_COUNTS_PER_M if m % 3 else 1.0 * wheel) for a, m in axes.items()}
    send(emu, "&1", *(f"#{m}->{a}" for a, m in axes.items()), "OPEN PROG 5 CLEAR", "ABS",
         f"PVT{PVT_MS}", *pvt_lines(start, travel), "CLOSE", "&1B5R")  # fmt: skip
    worst = dict.fromkeys(axes.values(), 0.0)
    while emu.command("&1??")[:6] == b"000001" or emu.time < 0.6:
        emu.advance_ticks(10)
        for m in worst:
            worst[m] = max(worst[m], abs(emu.motor(m)["following_error"]))
        assert emu.time < 3.0
    for m, fe in worst.items():
        limit = 50e-6 * SLIDER_COUNTS_PER_M if m % 3 else 2e-3 * wheel
        assert fe < limit, (m, fe)
    for a, m in axes.items():
        assert emu.core.state.motors[m].cmd_pos == pytest.approx(start[a] + travel[a], abs=1)


def test_pvt_segment_is_a_cubic_through_its_ends(emu):
    """One PVT segment from rest: the commanded path is the Hermite cubic of its end points."""
    closed_loop(emu, (7,))  # an unwired motor follows its command exactly
    send(emu, "&2#7->X", "OPEN PROG 6 CLEAR", "INC PVT100", "X1000:0", "CLOSE", "&2B6R")
    emu.advance_ticks(1)
    dt = 1000.0 / emu.servo_hz
    ticks = 0
    while emu.command("&2??")[:6] == b"000001":
        t = min(ticks * dt + dt, 100.0) / 100.0
        expected = 1000.0 * (3 * t * t - 2 * t**3)
        assert emu.core.state.motors[7].cmd_pos == pytest.approx(expected, abs=1e-6)
        emu.advance_ticks(1)
        ticks += 1
        assert ticks < 1000
    assert emu.core.state.motors[7].cmd_pos == pytest.approx(1000.0)


def test_feed_hold_stops_time_and_resume_continues(emu):
    closed_loop(emu, (8,))
    send(emu, "&3#8->X", "OPEN PROG 10 CLEAR", "LINEAR INC TM500 TA100", "X1000", "CLOSE",
         "&3B10R")  # fmt: skip
    emu.advance(0.2)
    send(emu, "&3H")
    held = emu.core.state.motors[8].cmd_pos
    emu.advance(0.5)
    assert emu.core.state.motors[8].cmd_pos == held
    send(emu, "&3R")
    emu.advance(1.0)
    assert emu.core.state.motors[8].cmd_pos == pytest.approx(1000.0)


def test_jog_to_position_and_back(emu):
    closed_loop(emu)
    start = emu.core.state.motors[1].cmd_pos
    send(emu, f"#1J={start + 20000:.0f}")
    emu.advance(0.5)
    assert emu.core.state.motors[1].cmd_pos == start + 20000
    assert emu.motor(1)["counts"] == pytest.approx(start + 20000, abs=HOLD_COUNTS)
    send(emu, "#1J^-20000")
    emu.advance(0.5)
    assert emu.motor(1)["counts"] == pytest.approx(start, abs=HOLD_COUNTS)


def test_continuous_jog_moves_at_jog_speed(emu):
    send(emu, "#7J/ I719=1")  # 1 count/ms²: the factory 32 counts/ms jog speed in 32 ms
    send(emu, "#7J+")
    emu.advance(0.1)
    speed_per_cycle = emu.get_var("I", 722) * 1000.0 / emu.servo_hz
    assert emu.motor(7)["velocity"] == pytest.approx(speed_per_cycle)
    send(emu, "#7J/")
    emu.advance(0.1)
    assert emu.motor(7)["velocity"] == 0.0


@pytest.mark.parametrize("bad", ["X", "PVT", "TA", "INC(Q)", "CMD^1", 'SEND"abc'])
def test_bad_motion_statements_are_refused(emu, bad):
    send(emu, "OPEN PROG 11 CLEAR")
    assert emu.command(bad) == b"\x07ERR003\r"


def test_trig_functions_use_degrees_unless_i15_is_1(emu):
    send(emu, "P1=SIN(90)")
    assert emu.get_var("P", 1) == 1.0
    send(emu, "I15=1", "P1=COS(0)+ATAN2(1,1)")
    assert emu.get_var("P", 1) == pytest.approx(1.0 + math.pi / 4)
