"""The on-line command language, line by line: replies are compared byte for byte."""

from __future__ import annotations

import pytest

ACK, BEL, CR = "\x06", "\x07", "\r"


def err(code: int) -> bytes:
    return f"{BEL}ERR{code:03d}{CR}".encode()


def ok(*lines: str) -> bytes:
    return "".join(f"{x}{CR}" for x in lines).encode() + ACK.encode()


@pytest.mark.parametrize(
    ("setup", "line", "reply"),
    [
        ([], "VER", ok("1.947  ")),
        ([], "ver", ok("1.947  ")),
        ([], "P1000=5", ok()),
        (["P1000=5"], "P1000", ok("5")),
        (["P1=2.5"], "P1", ok("2.5")),
        (["P100..105=7", "P103=-1.25"], "P100..105", ok("7", "7", "7", "-1.25", "7", "7")),
        (["P1=5"], "P2=P1*3+1 P2", ok("16")),
        (["P1=5"], "P2=(P1+1)/4P2", ok("1.5")),
        ([], "P1=$10 P1", ok("16")),
        ([], "I730..735", ok("2000", "1280", "1280", "0", "1", "0")),  # factory gains, unwired
        ([], "I5", ok("0")),  # the Turbo listing's factory I5: no PLCs run until a host says
        ([], "I124 I102 I20", ok("$1", "$78202", "$0")),  # address-type: $ hex
        (["I124=$20001"], "I124", ok("$20001")),
        (["I124=131073"], "I124", ok("$20001")),  # a decimal write of the same value
        ([], "I10", ok("3714074")),  # 8388608 / 2.2586 kHz (plant.servo_hz)
        ([], "I708 I769", ok("96", "20480")),
        ([], "Q1=3 Q1", ok("3")),
        (["&2Q1=4", "&1"], "Q1", ok("0")),
        ([], "M162->D:$00008B", ok()),
        (["M162->D:$00008B"], "M162->", ok("D:$00008B")),
        (["M130->X:$0000B0,18,1"], "M130->", ok("X:$0000B0,18,1")),
        ([], "M99->", ok("*")),
        ([], "#1->1000X", ok()),
        (["#1->1000X"], "#1->", ok("1000X")),
        (["&1#2->X+250"], "&1#2->", ok("1X+250")),
        ([], "#3->", ok("0")),
        ([], "#1?", ok("842000000000")),
        (["#1J/"], "#1?", ok("882000000001")),
        ([], "#1K #1?", ok("842000000000")),
        ([], "#1O10.5#2O-3 #1?#2?", ok("8C2000000000", "8C2000000000")),
        ([], "#1F", ok("0")),
        ([], "#7P#8V", ok("0", "0")),
        ([], "FOO", b"0\r" + err(3)),
        ([], "XYZZY", err(3)),
        ([], "LINEAR", err(5)),
        ([], "CLEAR", err(5)),
        ([], "DWELL100", err(5)),
        ([], "#9P#9V#9F#9?", ok("0", "0", "0", "000000000000")),  # unconfigured: zeros
        ([], "#32P &16%", ok("0", "100")),
        ([], "&16#32->", ok("0")),
        ([], "#33P", err(3)),
        ([], "&17", err(3)),
        ([], "P8192", err(3)),
        ([], "#1O", err(3)),
        ([], "&1B1R", err(15)),
        (["OPEN PROG 1 CLEAR", "LINEAR", "CLOSE"], "&1B1R", err(14)),
        (["OPEN PROG 1 CLEAR", "LINEAR", "CLOSE", "&1#1->X"], "&1B1R", err(12)),
        ([], "LIST PROG 2", err(15)),
        ([], "P1=1 XYZZY P2=2", err(3)),
        (["P5=3 SAVE", "P5=4"], "$$$ P5", ok("3")),
        ([], "PASSWORD=SECRET", err(3)),
        ([], "RHY:$003101", ok("400000")),
        (["ENABLE PLC 1"], "RHY:$003101", ok("000000")),
        ([], "&1??", ok("000000000000000000")),
        ([], "%50 %", ok("50")),
        ([], "P1 = 5 P1", ok("5")),  # blanks around '=' and between commands
        ([], "P1 .. 3 = 2 P1..3", ok("2", "2", "2")),
        ([], "P1. .3", b"0\r" + err(3)),  # P1 read; but no blank inside '..'
        ([], "P1..3 = 2 P3 P1", ok("2", "2")),
        ([], "P(1)", err(3)),  # a computed index: only inside programs
        ([], "M7 -> X:$0000B0,18,1 M7->", ok("X:$0000B0,18,1")),
        ([], "#1 -> 1000X #1->", ok("1000X")),
        ([], "#1O+10 #2O - 3 #1?#2?", ok("8C2000000000", "8C2000000000")),
        ([], "#1O-", err(3)),
        ([], "P1=7 ; P1=8", ok()),  # a comment runs to the end of the line
        (["P1=7 ;P1=8"], "P1", ok("7")),
        ([], "P1=1 Y", err(3)),  # a one-letter command that is no command
        ([], "VERP1", ok("1.947  ", "0")),  # a keyword, then the next command
    ],
)
def test_command_line(emu, setup, line, reply):
    for s in setup:
        assert emu.command(s)[-1:] == b"\x06", s
    assert emu.command(line) == reply


def test_every_keyword_goes_on_with_a_letter_or_dollar():
    """The interpreter tries keywords only where the second character allows one."""
    from hil_sim.interpreter import _KEYWORDS

    assert all(w[1].isalpha() or w[1] == "$" for w in _KEYWORDS)


def test_wired_motors_carry_a_commissioned_loop(emu):
    for n in range(1, 7):
        reply = emu.command(f"I{n}30..{n}35")
        kp, kd, kvff, ki, mode, kaff = (float(x) for x in reply.split(b"\r")[:6])
        assert kp > 0 and kd > 0 and ki > 0 and kaff > 0
        assert kvff == kd  # velocity feed-forward cancels the damping term while tracking
        assert mode == 1


def test_type_starts_like_a_turbo_and_says_emulated(emu):
    reply = emu.command("TYPE")
    assert reply.startswith(b"TURBO2") and b"EMULATED" in reply and reply.endswith(b"\r\x06")


def test_cid_is_a_model_code(emu):
    assert emu.command("CID")[:-2].isdigit()


def test_first_error_ends_the_line(emu):
    assert emu.command("P1=1 XYZZY P2=2") == err(3)
    assert emu.command("P1 P2") == ok("1", "0")


def test_chained_position_queries_read_each_motor(emu):
    lines = emu.command("#1P#2P#3P").decode().split(CR)
    assert len(lines) == 4 and lines[-1] == ACK
    assert [float(x) for x in lines[:3]] == [emu.motor(n)["counts"] for n in (1, 2, 3)]


@pytest.mark.parametrize(
    ("i3", "i6", "good", "bad"),
    [
        (0, 1, b"5\r", b"\x07ERR003\r"),
        (1, 1, b"\n5\r\n", b"\x07ERR003\r"),
        (2, 1, b"5\r\x06", b"\x07ERR003\r"),
        (3, 1, b"\n5\r\x06", b"\x07ERR003\r"),
        (2, 0, b"5\r\x06", b"\x07"),
        (2, 2, b"5\r\x06", b"\x07"),
        (2, 3, b"5\r\x06", b"\x07\rERR003\r"),
    ],
)
def test_framing_follows_i3_and_i6(emu, i3, i6, good, bad):
    emu.command("P7=5")
    emu.command(f"I3={i3} I6={i6}")
    assert emu.command("P7") == good
    assert emu.command("XYZZY") == bad


def test_power_on_answers_with_the_saved_host_framing(cfg):
    from hil_sim.emulator import Emulator

    e = Emulator(cfg.machine, cfg.plant, realtime=False)
    assert e.command("VER") == ok("1.947  ")


def test_factory_reset_restores_turbo_defaults(emu):
    emu.command("OPEN PROG 1 CLEAR")
    emu.command("LINEAR")
    emu.command("CLOSE")
    emu.command("$$$***")
    assert emu.command("I3 I5 I130") == b"\n1\r\n0\r\n2000\r\n"  # I3=1: <LF>DATA<CR>…<LF>
    emu.command("I3=2")
    assert emu.command("LIST PROG 1") == err(15)


def test_open_loop_output_is_refused_while_a_program_runs(emu):
    for line in ("&1#1->X", "#1J/", "OPEN PROG 3 CLEAR", "DWELL 1000", "CLOSE", "&1B3R"):
        assert emu.command(line)[-1:] == b"\x06", line
    emu.advance_ticks(2)
    assert emu.command("#1O5") == err(1)
    assert emu.command("#1J+") == err(1)
    assert emu.command("#2O5") == ok()  # motor 2 is not in the running coordinate system


@pytest.mark.parametrize(
    ("code", "expect_words"),
    [(0x02, 8), (0x06, 8), (0x10, 8), (0x16, 8)],
)
def test_reporting_control_characters_cover_eight_motors(emu, code, expect_words):
    reply = emu.serial_feed(bytes([code]))
    assert reply.endswith(b"\r\x06")
    assert len(reply[:-2].split(b" ")) == expect_words


def test_ctrl_p_reports_the_motor_positions(emu):
    words = emu.serial_feed(b"\x10")[:-2].split(b" ")
    assert [float(w) for w in words] == [emu.motor(n)["counts"] for n in range(1, 9)]


def test_ctrl_k_kills_every_motor(emu):
    emu.command("#1J/#2J/#3J/ #4O5")
    emu.serial_feed(b"\x0b")
    assert all(emu.motor(n)["killed"] for n in range(1, 9))


def test_ctrl_d_disables_every_plc(emu):
    emu.command("OPEN PLC 2 CLEAR")
    emu.command("P2=P2+1")
    emu.command("CLOSE")
    emu.command("I5=2 ENABLE PLC 2")
    assert emu.plc_running(2)
    emu.serial_feed(b"\x04")
    assert not emu.plc_running(2)


def test_m_variable_reads_the_motor_actual_position(emu):
    emu.command("M162->D:$00008B M262->D:$00010B")
    m1, m2 = (float(x) for x in emu.command("M162 M262").decode().split(CR)[:2])
    assert m1 == emu.motor(1)["counts"] * 96 * 32
    assert m2 == emu.motor(2)["counts"] * 96 * 32


def test_m_variable_status_bits_follow_the_motor(emu):
    emu.command("M138->X:$0000B0,18,1 M139->X:$0000B0,19,1")
    assert emu.command("M138 M139") == ok("1", "0")  # killed: open loop, amplifier off
    emu.command("#1J/")
    assert emu.command("M138 M139") == ok("0", "1")


def test_user_memory_m_variables_hold_their_bits(emu):
    emu.command("M10->Y:$010000,4,4 M11->Y:$010000,0,24")
    emu.command("M10=9")
    assert emu.command("M11") == ok(str(9 << 4))


def test_dpram_m_variable_shares_the_getmem_block(emu):
    emu.command("M20->Y:$060010,0,16")
    emu.command("M20=4660")
    assert emu.core.dpram.read(0x40, 2) == (4660).to_bytes(2, "little")


@pytest.mark.parametrize(
    "line",
    ["#1J=1E999", "P1=1E300*1E300", "P1=SQRT(-1)", "P1=1/0", "M1->D:$1000000", "M1->X:1.5",
     "RHX:$1000000", "RHX:$0,99", "M1->X:$10,24,1", "M1->Z:$10"],
)  # fmt: skip
def test_values_no_register_can_hold_are_refused(emu, line):
    assert emu.command(line) == err(3)
    assert emu.command("VER") == ok("1.947  ")


@pytest.mark.parametrize(
    ("value", "text"),
    [(5.0, "5"), (-2.5, "-2.5"), (1e-7, "0.0000001"), (1e300, "1e+300"),
     (123456789.25, "123456789.25")],
)  # fmt: skip
def test_number_formatting(value, text):
    from hil_sim.framing import format_value

    assert format_value(value) == text
