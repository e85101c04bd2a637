"""What a Turbo PMAC2 answers where backup tools look: address I-variables in hex, 32 motors and
16 coordinate systems, listings in ``offset:text`` pieces, kinematic buffers, Mxx68.

Each feature both ways: hand-written request bytes over TCP (docs/PMAC.md, not our client), and
our client (umac_ctrl.pmac) over TCP; the stepped emulator for what needs servo time.
"""

from __future__ import annotations

import socket

import pytest
from emu_bytes import ends_reply, getresponse, recv_until

from hil_sim.state import N_MOTORS
from umac_ctrl.pmac import Pmac, PmacError, open_transport

PLC = ("OPEN PLC 3 CLEAR", "P1=1", "IF(P1>0)", "P2=P2+1", "ENDIF", "CLOSE")


def err(code: int) -> bytes:
    return b"\x07ERR%03d\r" % code


@pytest.fixture
def client(served):
    with Pmac(open_transport(f"tcp://{served.endpoints['tcp']}", timeout_s=2.0)) as p:
        yield p


def ask(sock: socket.socket, text: str) -> bytes:
    sock.sendall(getresponse(text))
    return recv_until(sock, ends_reply)


def lines(client: Pmac, text: str) -> list[str]:
    return client.transport.query(text).lines


# ---------------------------------------------------------------------- I-variable formats
def test_address_ivariables_print_in_hex_raw(tcp):
    assert ask(tcp, "I124 I102 I20 I21 I24 I10") == b"$1\r$78202\r$0\r$0\r$60000\r3714074\r\x06"
    assert ask(tcp, "I124=$20001 I124") == b"$20001\r\x06"
    assert ask(tcp, "I124=131073 I124 I124..125") == b"$20001\r$20001\r$78200\r\x06"


def test_address_ivariables_print_in_hex_client(client):
    assert lines(client, "I102 I730") == ["$78202", "2000"]
    client.set_var("I", 124, 0x20001)  # the client writes decimal
    assert lines(client, "I124") == ["$20001"]
    assert client.get_var("I", 10) == 3714074


# ---------------------------------------------------------------------- 32 motors, 16 C.S.
def test_unconfigured_motors_and_coordinate_systems_raw(tcp):
    assert ask(tcp, "#9P#9V#9F#9?") == b"0\r0\r0\r000000000000\r\x06"
    assert ask(tcp, "#32P &16%") == b"0\r100\r\x06"
    assert ask(tcp, "&9#32-> &16#1-> &16Q1..2") == b"0\r0\r0\r0\r\x06"
    assert ask(tcp, "&1#9->X &1#9->") == b"1X\r\x06"  # an axis definition for any motor
    assert ask(tcp, "&1#9->0 &1#9->") == b"0\r\x06"
    assert ask(tcp, "#33P") == err(3)
    assert ask(tcp, "&17") == err(3)


def test_unconfigured_motors_and_coordinate_systems_client(client):
    assert lines(client, "#20P#20?") == ["0", "000000000000"]
    for cs in range(1, 17):
        assert lines(client, f"&{cs}#32->") == ["0"]
    with pytest.raises(PmacError) as refused:
        lines(client, "#33P")
    assert refused.value.code == 3


def test_unconfigured_motors_stay_out_of_the_servo_tick(emu):
    assert emu.command("#12J+ #12O50 #20HM #9J=1000") == b"\x06"  # accepted, and nothing moves
    emu.advance_ticks(100)
    assert sorted(emu.core.state.motors) == list(range(1, N_MOTORS + 1))
    assert emu.command("#12P#12?#20?") == b"0\r000000000000\r000000000000\r\x06"
    # A program cannot run them either: they are not activated (and have no servo).
    for line in ("&2#9->X", "OPEN PROG 4 CLEAR", "LINEAR X1", "CLOSE", "I900=1"):
        assert emu.command(line) == b"\x06", line
    assert emu.command("&2B4R") == err(13)


def test_mxx68_is_the_filter_output_register(emu):
    # mvars.pmc's M168 (Turbo SRM suggested M-variables): X:$0000BF,8,16,S, motor 1's output.
    assert emu.command("M168->X:$0000BF,8,16,S M175->X:$0000B9,8,16,S #1O25") == b"\x06"
    emu.advance_ticks(2)
    assert emu.command("M168 M175") == b"5120\r0\r\x06"  # 25 % of I169 = 20480; no current model


# ---------------------------------------------------------------------- listings in pieces
def test_listing_in_offset_pieces_raw(tcp):
    for line in PLC:
        assert ask(tcp, line) == b"\x06", line
    assert ask(tcp, "LIST PLC 3") == b"P1=1\rIF(P1>0)\rP2=P2+1\rENDIF\r\x06"
    assert ask(tcp, "LIST PLC 3,0,80") == b"0:P1=1\r2:IF(P1>0)\r5:P2=P2+1\r7:ENDIF\r\x06"
    assert ask(tcp, "LIST PLC 3,2,4") == b"2:IF(P1>0)\r5:P2=P2+1\r\x06"
    assert ask(tcp, "LIST PLC 3,6") == b"5:P2=P2+1\r7:ENDIF\r\x06"  # a start inside a line
    assert ask(tcp, "LIST PLC 3,9,80") == err(3)  # past the end: how a tool knows it is done
    assert ask(tcp, "LIST PLC 4,0,80") == err(15)  # never opened
    assert ask(tcp, "LIST PROG 4") == err(15)


def test_listing_in_offset_pieces_client(client):
    for line in PLC:
        lines(client, line)
    assert client.list_program("PLC", 3) == ["P1=1", "IF(P1>0)", "P2=P2+1", "ENDIF"]
    assert lines(client, "LIST PLC 3,5,80") == ["5:P2=P2+1", "7:ENDIF"]


# ---------------------------------------------------------------------- kinematic buffers
def test_kinematic_buffers_raw(tcp):
    for line in ("&2 OPEN FORWARD CLEAR", "Q7=P1+1", "CLOSE", "&3 OPEN INVERSE", "P1=Q7-1",
                 "CLOSE"):  # fmt: skip
        assert ask(tcp, line) == b"\x06", line
    assert ask(tcp, "&2 LIST FORWARD") == b"Q7=P1+1\r\x06"
    assert ask(tcp, "&2list forward,0,80") == b"0:Q7=P1+1\r\x06"
    assert ask(tcp, "&3 LIST INVERSE,0,80") == b"0:P1=Q7-1\r\x06"
    assert ask(tcp, "&2 LIST INVERSE") == err(15)  # each C.S. has its own
    assert ask(tcp, "&3 LIST FORWARD,0,80") == err(15)


def test_kinematic_buffers_client(client):
    for line in ("&4 OPEN FORWARD CLEAR", "Q7=P1+1", "CLOSE"):
        lines(client, line)
    assert lines(client, "&4 LIST FORWARD") == ["Q7=P1+1"]


def test_kinematic_buffers_are_saved_and_cleared_like_programs(emu):
    for line in ("&1 OPEN FORWARD CLEAR", "Q7=P1+1", "CLOSE", "SAVE", "&1 OPEN FORWARD CLEAR",
                 "CLOSE", "$$$"):  # fmt: skip
        assert emu.command(line)[-1:] in (b"\x06", b"\n"), line
    emu.command("I3=2 I6=1")
    assert emu.command("&1 LIST FORWARD") == b"Q7=P1+1\r\x06"
    emu.command("$$$***")
    emu.command("I3=2 I6=1")
    assert emu.command("&1 LIST FORWARD") == err(15)
