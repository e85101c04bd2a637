"""Wire codec: request encoding, reply framing in every I3/I6 mode, split and coalesced
streams, ERR parsing, strict numbers."""

from __future__ import annotations

import struct

import pytest
from hypothesis import given
from hypothesis import strategies as st

from umac_ctrl.pmac import codec
from umac_ctrl.pmac.codec import Framing, ReplyAssembler
from umac_ctrl.pmac.errors import PmacBusy, PmacError, PmacProtocolError
from umac_ctrl.pmac.wire import Request

printable = st.text(st.characters(min_codepoint=0x20, max_codepoint=0x7E), max_size=40)


def _header(packet: bytes) -> tuple[int, int, int, int, int]:
    return struct.unpack(">BBHHH", packet[:8])


@pytest.mark.parametrize("n", [0, 1, 255, 256, 1400, 1492])
def test_getresponse_length_is_a_real_16_bit_field(n):
    packet = codec.encode_getresponse(b"P" * n)
    assert _header(packet) == (0x40, 0xBF, 0, 0, n)
    assert packet[6:8] == n.to_bytes(2, "big")
    assert packet[8:] == b"P" * n


def test_request_data_over_1492_bytes_is_refused():
    with pytest.raises(ValueError, match="1492"):
        codec.encode_getresponse(b"P" * 1493)


@given(st.binary(max_size=1492))
def test_getresponse_round_trip(data):
    packet = codec.encode_getresponse(data)
    rtype, req, _value, _index, length = _header(packet)
    assert (rtype, req, length, packet[8:]) == (0x40, 0xBF, len(data), data)


def test_each_request_has_its_direction_and_arguments():
    assert _header(codec.encode_flush()) == (0x40, 0xB3, 0, 0, 0)
    assert _header(codec.encode_readready()) == (0xC0, 0xC2, 0, 0, 2)
    assert _header(codec.encode_getbuffer()) == (0xC0, 0xC5, 0, 0, 2048)
    assert _header(codec.encode_ctrl_response(0x0B)) == (0xC0, 0xC4, 0x0B, 0, 0)
    assert _header(codec.encode_getmem(0x100, 64)) == (0xC0, 0xB4, 0x100, 0, 64)
    assert _header(codec.encode_setmem(8, b"ab"))[1:] == (0xB5, 8, 0, 2)
    assert _header(codec.encode_setbit(4, 1, set_bits=True))[1:] == (0xBA, 4, 1, 4)
    assert _header(codec.encode_setbits(4, 1, 2))[4] == 8
    assert _header(codec.encode_writebuffer(b"A\0"))[:2] == (0x40, 0xC6)
    assert _header(codec.encode_ipaddress())[:2] == (0xC0, Request.IPADDRESS)
    assert codec.encode_ipaddress(bytes([10, 0, 0, 5]))[8:] == bytes([10, 0, 0, 5])
    with pytest.raises(ValueError):
        codec.encode_writebuffer(b"x" * 1025)
    with pytest.raises(ValueError):
        codec.encode_ctrl_response(0x41)


def _assemble(data: bytes, framing=codec.DEFAULT_FRAMING, expect=None, command="cmd"):
    asm = ReplyAssembler(framing)
    asm.reset(expect)
    assert asm.feed(data)
    return asm.finish(command)


@pytest.mark.parametrize(("framing", "raw", "expect", "lines"), [
    (Framing(2, 1), b"1\r2\r\x06", None, ["1", "2"]),
    (Framing(2, 1), b"\x06", None, []),
    (Framing(3, 1), b"\n1\r\n2\r\x06", None, ["1", "2"]),
    (Framing(0, 1), b"1\r2\r", 2, ["1", "2"]),
    (Framing(1, 1), b"\n1\r\n2\r\n", 2, ["1", "2"]),
    (Framing(1, 1), b"\n", 0, []),
    (Framing(1, 1), b"\n7\r\n", None, ["7"]),
    (Framing(2, 1), b"\x02MSG FROM PLC\r5\r\x06", 1, ["5"]),
])
def test_framing_modes(framing, raw, expect, lines):
    assert _assemble(raw, framing, expect).lines == lines


def test_i3_0_with_no_output_is_complete_at_once():
    asm = ReplyAssembler(Framing(0, 1))
    asm.reset(0)
    assert asm.complete and asm.finish("P1=1").lines == []


def test_unsolicited_lines_are_kept_apart_and_do_not_end_the_reply():
    asm = ReplyAssembler()
    asm.reset(1)
    assert not asm.feed(b"\x02HELLO\r")
    assert asm.feed(b"12\r\x06")
    reply = asm.finish("P1")
    assert reply.lines == ["12"] and reply.messages == ["HELLO"]


@pytest.mark.parametrize(("framing", "raw", "code"), [
    (Framing(2, 1), b"\x07ERR003\r", 3),
    (Framing(2, 3), b"\x07\rERR019\r", 19),
    (Framing(2, 0), b"\x07", 0),
    (Framing(2, 2), b"\x07", 0),
    (Framing(0, 1), b"\x07ERR001\r", 1),
    (Framing(2, 1), b"5\r\x07ERR005\r", 5),
])
def test_errors(framing, raw, code):
    with pytest.raises(PmacError) as info:
        _assemble(raw, framing, command="#1O5")
    assert info.value.code == code and info.value.command == "#1O5"
    if code:
        assert info.value.meaning != "unknown error code"


@pytest.mark.parametrize("raw", [b"\x07ERRxyz\r", b"\x07ERR03\r", b"\x07\r\r", b"12\x01\r\x06",
                                 b"\xff\r\x06", b"1\t2\r\x06"])
def test_garbage_is_a_protocol_error(raw):
    framing = Framing(2, 3) if raw.startswith(b"\x07\r") else Framing()
    with pytest.raises(PmacProtocolError):
        _assemble(raw, framing)


def test_nul_means_busy():
    with pytest.raises(PmacBusy):
        _assemble(b"\x00")


def test_error_text_split_across_reads_waits_for_its_cr():
    asm = ReplyAssembler()
    asm.reset()
    assert not asm.feed(b"\x07ERR0")
    assert asm.feed(b"03\r")
    with pytest.raises(PmacError):
        asm.finish("X")


@given(st.lists(printable.filter(lambda s: s), max_size=12), st.data())
def test_any_split_gives_the_same_reply(lines, data):
    raw = "".join(f"{x}\r" for x in lines).encode() + b"\x06"
    cuts = sorted(data.draw(st.lists(st.integers(0, len(raw)), max_size=6)))
    asm = ReplyAssembler()
    asm.reset()
    pieces = [raw[a:b] for a, b in zip([0, *cuts], [*cuts, len(raw)], strict=True)]
    done = [asm.feed(p) for p in pieces]
    assert done[-1] and not any(done[:-1] if pieces[-1] else [])
    assert asm.finish("q").lines == lines


@given(st.lists(st.lists(printable.filter(lambda s: s), max_size=5), min_size=2, max_size=5))
def test_coalesced_replies_are_separated(replies):
    stream = b"".join("".join(f"{x}\r" for x in r).encode() + b"\x06" for r in replies)
    got = []
    while stream:
        asm = ReplyAssembler()
        asm.reset()
        assert asm.feed(stream)
        got.append(asm.finish("q").lines)
        stream = asm.leftover
    assert got == replies


@pytest.mark.parametrize("text", ["1", "-2.5", "+0.125", ".5", "7.", "1e3", "-3.2E-05"])
def test_numbers(text):
    assert codec.parse_number(text) == float(text)


@pytest.mark.parametrize("text", ["nan", "inf", "-inf", "1_000", "0x10", "", "1.2.3", "1e999",
                                  " ", "١٢"])
def test_non_numbers_are_refused(text):
    with pytest.raises(PmacProtocolError):
        codec.parse_number(text)


def test_writebuffer_status():
    ok = codec.decode_writebuffer_status(bytes([0, 0, 0, 0]))
    assert ok.ok and ok.line == 0
    bad = codec.decode_writebuffer_status(bytes([0x02, 0x01, 3, 0x80]))
    assert (bad.ok, bad.error_code, bad.line) == (False, 3, 0x0102)
    for raw in (b"\0\0\0", bytes([0, 0, 0, 0x41])):
        with pytest.raises(PmacProtocolError):
            codec.decode_writebuffer_status(raw)


def test_hex_words():
    assert codec.parse_hex("$800000") == 0x800000
    with pytest.raises(PmacProtocolError):
        codec.parse_hex("80g000")
