"""Arbitrary input never breaks the emulator: every packet gets bytes back, every serial byte
stream is consumed, and the controller still answers afterwards."""

from __future__ import annotations

import struct

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hil_sim.ethernet import FramingError, request_size

CODES = [0xB0, 0xB1, 0xB3, 0xB4, 0xB5, 0xBA, 0xBB, 0xBF, 0xC2, 0xC4, 0xC5, 0xC6, 0xE0, 0x00]
TEXT = st.text(alphabet="#&0123456789.-+=?PIMQJKOVFABRHXYZ>$:() ,;\"^LCDENSTW", max_size=60)

headers = st.tuples(
    st.sampled_from([0x40, 0xC0, 0x00, 0xFF]), st.sampled_from(CODES),
    st.integers(0, 0xFFFF), st.integers(0, 0xFFFF),
)  # fmt: skip


@st.composite
def packets(draw):
    rtype, code, value, index = draw(headers)
    data = draw(TEXT).encode() if draw(st.booleans()) else draw(st.binary(max_size=80))
    length = draw(st.one_of(st.just(len(data)), st.integers(0, 0xFFFF)))
    return struct.pack(">BBHHH", rtype, code, value, index, length) + data


SETTINGS = settings(max_examples=300, deadline=None,
                    suppress_health_check=[HealthCheck.function_scoped_fixture])  # fmt: skip


@SETTINGS
@given(st.lists(packets(), max_size=8))
def test_any_packet_gets_bytes_back(emu, pkts):
    for p in pkts:
        assert isinstance(emu.handle_request(p), bytes)
    emu.handle_request(struct.pack(">BBHHH", 0xC0, 0xC4, 0x18, 0, 0))  # ^X: drop leftovers
    emu.handle_request(struct.pack(">BBHHH", 0x40, 0xBF, 0, 0, 5) + b"CLOSE")
    assert emu.command("I3=2 I6=1 VER") == b"1.947  \r\x06"


@SETTINGS
@given(st.binary(max_size=200))
def test_any_serial_bytes_are_consumed(emu, data):
    assert isinstance(emu.serial_feed(data), bytes)
    emu.serial_feed(b"\x18\rCLOSE\r")
    assert emu.command("I3=2 I6=1 VER") == b"1.947  \r\x06"


@given(st.binary(max_size=40))
def test_request_size_frames_or_refuses(data):
    try:
        size = request_size(data)
    except FramingError:
        return
    assert size is None or size >= 8
