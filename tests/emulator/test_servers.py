"""Raw bytes against the served emulator: TCP, UDP and the pseudo-terminal, written by hand
from the tables of docs/PMAC.md "Ethernet packets" (not with our client)."""

from __future__ import annotations

import os
import select
import socket
import struct
import time

import pytest
from emu_bytes import address, ends_reply, getresponse, packet, recv_until

SENDLINE, GETLINE, FLUSH, GETMEM, SETMEM = 0xB0, 0xB1, 0xB3, 0xB4, 0xB5
SETBIT, SETBITS, GETRESPONSE, READREADY = 0xBA, 0xBB, 0xBF, 0xC2
CTRL_RESPONSE, GETBUFFER, WRITEBUFFER, IPADDRESS = 0xC4, 0xC5, 0xC6, 0xE0
UP = 0xC0


@pytest.fixture
def udp(served):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(5)
        s.connect(address(served.endpoints["udp"]))
        yield s


def ask(sock: socket.socket, pkt: bytes) -> bytes:
    sock.sendall(pkt)
    return recv_until(sock, ends_reply)


def test_tcp_getresponse(tcp):
    assert ask(tcp, getresponse("VER")) == b"1.947  \r\x06"
    assert ask(tcp, getresponse("P10=42 P10")) == b"42\r\x06"
    assert ask(tcp, getresponse("XYZZY")) == b"\x07ERR003\r"


def test_tcp_two_requests_in_one_send_and_one_split_across_sends(tcp):
    tcp.sendall(getresponse("P1=1") + getresponse("P1"))
    assert recv_until(tcp, lambda d: d.endswith(b"1\r\x06")) == b"\x061\r\x06"
    pkt = getresponse("P1")
    tcp.sendall(pkt[:3])
    time.sleep(0.05)
    tcp.sendall(pkt[3:9])
    time.sleep(0.05)
    tcp.sendall(pkt[9:])
    assert recv_until(tcp, ends_reply) == b"1\r\x06"


def test_length_is_a_real_16_bit_value(tcp):
    line = " ".join(["P1=1"] * 80)  # 399 bytes: the high byte of wLength matters
    assert len(line) > 256
    assert ask(tcp, getresponse(line)) == b"\x06"


def test_udp_one_request_per_datagram(udp):
    udp.send(getresponse("P11=7 P11"))
    assert udp.recv(2048) == b"7\r\x06"
    udp.send(getresponse("#1?PVF"))
    lines = udp.recv(2048).split(b"\r")
    assert len(lines) == 5 and lines[-1] == b"\x06"


def test_long_response_is_split_and_fetched_with_getbuffer(tcp, udp, emu):
    emu.command("P0..999=123.456")
    for sock in (tcp, udp):
        sock.sendall(getresponse("P0..999"))
        first = sock.recv(1400) if sock is udp else recv_until(sock, lambda d: len(d) >= 1400)
        assert len(first) == 1400 and not first.endswith(b"\x06")
        rest = b""
        while True:
            sock.sendall(packet(READREADY, rtype=UP, length=2))
            ready = sock.recv(2) if sock is udp else recv_until(sock, lambda d: len(d) >= 2)
            if ready[0] == 0:
                break
            sock.sendall(packet(GETBUFFER, rtype=UP, length=2048))
            rest += sock.recv(2048) if sock is udp else recv_until(
                sock, lambda d: len(d) >= 1400 or d.endswith(b"\x06"))  # fmt: skip
        text = first + rest
        assert text.endswith(b"\x06") and text.count(b"123.456\r") == 1000


def test_ctrl_response_accepts_the_character_in_either_byte(tcp, emu):
    for value in (0x10, 0x1000):
        reply = ask(tcp, packet(CTRL_RESPONSE, rtype=UP, value=value))
        assert reply.endswith(b"\r\x06") and len(reply[:-2].split(b" ")) == 8
    emu.command("#1J/")
    ask(tcp, packet(CTRL_RESPONSE, rtype=UP, value=0x0B))
    assert emu.motor(1)["killed"]


def test_flush_answers_at_sign(tcp):
    tcp.sendall(packet(FLUSH, value=0))
    assert recv_until(tcp, lambda d: len(d) >= 1) == b"@"


def test_sendline_then_getline(tcp):
    tcp.sendall(packet(SENDLINE, b"P12=3 P12 P12"))
    assert len(recv_until(tcp, lambda d: len(d) >= 1)) == 1
    tcp.sendall(packet(GETLINE, rtype=UP))
    assert recv_until(tcp, lambda d: d.endswith(b"\r")) == b"3\r"
    tcp.sendall(packet(GETLINE, rtype=UP))
    assert recv_until(tcp, lambda d: d.endswith(b"\r")) == b"3\r"
    tcp.sendall(packet(GETLINE, rtype=UP))
    assert recv_until(tcp, lambda d: d.endswith(b"\x06")) == b"\x06"


def test_setmem_getmem_and_bits(tcp):
    tcp.sendall(packet(SETMEM, b"\x01\x02\x03\x04", value=100))
    assert len(recv_until(tcp, lambda d: len(d) >= 1)) == 1
    tcp.sendall(packet(GETMEM, rtype=UP, value=100, length=4))
    assert recv_until(tcp, lambda d: len(d) >= 4) == b"\x01\x02\x03\x04"
    tcp.sendall(packet(SETBIT, struct.pack(">I", 0xF0000000), value=100, index=1))  # OR
    recv_until(tcp, lambda d: len(d) >= 1)
    tcp.sendall(packet(SETBITS, struct.pack(">II", 0x00000100, 0x00000001), value=100))
    recv_until(tcp, lambda d: len(d) >= 1)
    tcp.sendall(packet(GETMEM, rtype=UP, value=100, length=4))
    word = struct.unpack("<I", recv_until(tcp, lambda d: len(d) >= 4))[0]
    assert word == (0x04030201 | 0xF0000000 | 0x100) & ~1
    tcp.sendall(packet(SETBIT, struct.pack(">I", 0x0000FFFF), value=100, index=0))  # AND
    recv_until(tcp, lambda d: len(d) >= 1)
    tcp.sendall(packet(GETMEM, rtype=UP, value=100, length=4))
    assert struct.unpack("<I", recv_until(tcp, lambda d: len(d) >= 4))[0] == word & 0xFFFF


def test_writebuffer_ok_and_error_status(tcp, emu):
    good = b"OPEN PLC 3 CLEAR\x00P1=P1+1\x00CLOSE\x00"
    tcp.sendall(packet(WRITEBUFFER, good))
    assert recv_until(tcp, lambda d: len(d) >= 4) == b"\x00\x00\x00\x00"
    assert emu.command("LIST PLC 3") == b"P1=P1+1\r\x06"
    bad = b"OPEN PLC 4 CLEAR\x00P1=1\x00IF (\x00CLOSE\x00"
    tcp.sendall(packet(WRITEBUFFER, bad))
    # line 3 of the packet, ERR003, error flag; bytes 1..0 hold the line (byte 1 = MSB)
    assert recv_until(tcp, lambda d: len(d) >= 4) == bytes([3, 0, 3, 0x80])


def test_ipaddress_get_and_set(tcp):
    tcp.sendall(packet(IPADDRESS, rtype=UP, length=4))
    assert recv_until(tcp, lambda d: len(d) >= 4) == bytes([127, 0, 0, 1])
    tcp.sendall(packet(IPADDRESS, bytes([192, 168, 0, 200])))
    assert recv_until(tcp, lambda d: len(d) >= 4) == bytes([192, 168, 0, 200])


def test_two_clients_at_once_keep_their_own_addressing(served):
    a = socket.create_connection(address(served.endpoints["tcp"]), timeout=5)
    b = socket.create_connection(address(served.endpoints["tcp"]), timeout=5)
    with a, b:
        ask(a, getresponse("#2"))
        ask(b, getresponse("#3"))
        ask(a, getresponse("&1#2->X"))
        assert ask(b, getresponse("&1#3->")) == b"0\r\x06"  # b addresses motor 3
        assert ask(a, getresponse("#2->")) == b"1X\r\x06"
        for k in range(20):
            a.sendall(getresponse(f"P{k}={k}"))
            b.sendall(getresponse(f"P{100 + k}={k}"))
            assert recv_until(a, ends_reply) == b"\x06"
            assert recv_until(b, ends_reply) == b"\x06"


@pytest.mark.parametrize(
    "junk",
    [
        bytes([0x40, 0x99, 0, 0, 0, 0, 0, 0]),  # unknown request code
        bytes([0xC0, 0xEE, 0, 0, 0, 0, 0, 0]),
        bytes([0x12, 0xBF, 0, 0, 0, 3]) + b"\x00\x00VER",  # bad RequestType
        bytes([0x40, 0xBF, 0, 0, 0, 0, 0xFF, 0xFF]),  # wLength beyond 1492
        bytes([0x40, 0xB4]),  # a truncated header (UDP)
        bytes([0x40, 0xBF, 0, 0, 0, 0, 0, 50]) + b"short",  # data shorter than wLength (UDP)
        bytes([0xC0, GETMEM, 0xFF, 0xFF, 0, 0, 0, 8]),  # outside the DPRAM block
        bytes([0xC0, GETMEM, 0, 100, 0, 0, 0, 0]),  # GETMEM of no bytes
    ],
)
def test_malformed_packets_get_an_error_and_the_server_lives(served, udp, junk):
    udp.send(junk)
    assert udp.recv(64).startswith(b"\x07ERR00")
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        if len(junk) >= 8 and junk[0] in (0x40, 0xC0) and junk[1] != 0xBF:
            assert ask(s, junk).startswith(b"\x07ERR00")
        elif junk[0] not in (0x40, 0xC0) or junk[6:8] == b"\xff\xff":
            assert ask(s, junk) == b"\x07ERR004\r"
    udp.send(getresponse("VER"))
    assert udp.recv(64) == b"1.947  \r\x06"


def test_tcp_connection_closed_mid_request_does_not_hurt(served):
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        s.sendall(getresponse("VER")[:5])
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        assert ask(s, getresponse("VER")) == b"1.947  \r\x06"


# ---------------------------------------------------------------------- serial


@pytest.fixture
def pty(served):
    fd = os.open(served.endpoints["pty"], os.O_RDWR | os.O_NOCTTY)
    yield fd
    os.close(fd)


def serial_read(fd: int, done, timeout: float = 5.0) -> bytes:
    data = b""
    end = time.monotonic() + timeout
    while not done(data):
        r, _, _ = select.select([fd], [], [], max(0.0, end - time.monotonic()))
        if not r:
            break
        data += os.read(fd, 4096)
    return data


def test_serial_lines_and_control_characters(pty, emu):
    os.write(pty, b"VER\r")
    assert serial_read(pty, ends_reply) == b"1.947  \r\x06"
    os.write(pty, b"P5=9\rP5\r")
    assert serial_read(pty, lambda d: d.endswith(b"9\r\x06")) == b"\x069\r\x06"
    os.write(pty, b"\x10")  # ^P needs no CR
    words = serial_read(pty, ends_reply)[:-2].split(b" ")
    assert len(words) == 8
    os.write(pty, b"#1J/\r")
    serial_read(pty, ends_reply)
    os.write(pty, b"\x0b")  # ^K
    serial_read(pty, ends_reply)
    assert emu.motor(1)["killed"]


def test_serial_error_framing(pty):
    os.write(pty, b"XYZZY\r")
    assert serial_read(pty, ends_reply) == b"\x07ERR003\r"


def test_serial_line_split_across_writes(pty):
    for part in (b"P6", b"=1", b"2 P", b"6\r"):
        os.write(pty, part)
        time.sleep(0.02)
    assert serial_read(pty, ends_reply) == b"12\r\x06"


def test_serial_program_output_is_sent_with_stx(pty, emu):
    emu.command("I64=1 I5=2")
    emu.command("OPEN PLC 9 CLEAR")
    emu.command('SEND"HELLO"')
    emu.command("DISABLE PLC 9")
    emu.command("CLOSE")
    emu.command("ENABLE PLC 9")
    emu.advance_ticks(1)
    emu.command("DISABLE PLC 9")
    assert serial_read(pty, lambda d: d.endswith(b"\r")) == b"\x02HELLO\r"
