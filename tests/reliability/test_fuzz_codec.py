"""Fuzzing the reply side of the wire: whatever bytes arrive, the client raises only the typed
protocol errors (PmacCommError subclasses) and never puts a non-finite value into a
CycleReading."""

from __future__ import annotations

import math
import socket
import threading

import numpy as np
import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from umac_ctrl.pmac import CycleExchange, PmacCommError
from umac_ctrl.pmac.codec import Framing, ReplyAssembler
from umac_ctrl.pmac.udp import UdpTransport
from umac_ctrl.pmac.wire import HEADER, HEADER_SIZE, Request

MOTORS = [1, 2, 3, 4, 5, 6]
N = len(MOTORS)
EXPECT = 3 * N + 2  # amplifier bits, positions, velocities, echo, heartbeat read-back
HB = 7  # the heartbeat every decode here is for
FAST = settings(max_examples=300, deadline=None)
SLOW = settings(max_examples=20_000, deadline=None)

# Bytes that matter to the framing, weighted up so that random replies exercise every branch.
special = st.sampled_from(b"\x00\x02\x06\x07\r\n0123456789.-+eE ERR")
reply_bytes = st.lists(st.integers(0, 255) | special.map(int), max_size=300).map(bytes)
number_text = st.one_of(
    st.floats(allow_nan=True, allow_infinity=True).map(repr),
    st.integers(-(10**400), 10**400).map(str),
    st.from_regex(r"[+-]?[0-9]{0,400}\.?[0-9]{0,40}([eE][+-]?[0-9]{1,3})?", fullmatch=True),
    st.text(alphabet="0123456789.eE+-x_ $", max_size=30),
)


def valid_reply(values: list[str]) -> bytes:
    return ("\r".join(values) + "\r").encode() + b"\x06"


def cycle_values(motor_values: list[str], echo: str) -> list[str]:
    """A cycle reply's lines: amplifiers on, 2n motor values, the echo, the read-back."""
    return ["1"] * N + motor_values + [echo, str(HB)]


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    points = sorted({c % (len(data) + 1) for c in cuts})
    out, start = [], 0
    for p in [*points, len(data)]:
        out.append(data[start:p])
        start = p
    return out


def assert_reading_finite(xch: CycleExchange) -> None:
    r = xch.reading
    assert all(map(math.isfinite, r.pos_counts + r.vel_counts))
    assert all(type(a) is bool for a in r.amp_enabled) and isinstance(r.echo, int)


def decode_path(data: bytes, cuts: list[int], framing: Framing, expect: int | None) -> None:
    """Bytes → assembler (in pieces) → reply lines → cycle decode; only PmacCommError escapes."""
    asm = ReplyAssembler(framing)
    asm.reset(expect)
    xch = CycleExchange(MOTORS, 1000, 1001)
    try:
        done = False
        for chunk in _chunks(data, cuts):
            done = asm.feed(chunk)
        if not done:
            return  # the transport would time out waiting: PmacTimeout, a typed error
        reply = asm.finish("fuzz")
        for line in reply.lines:
            assert isinstance(line, str) and "\r" not in line
        xch.decode(reply.lines, HB)
    except PmacCommError:
        return
    assert_reading_finite(xch)


@FAST
@given(reply_bytes, st.lists(st.integers(0, 400), max_size=6), st.integers(0, 3),
       st.integers(0, 3), st.none() | st.integers(0, 20))
def test_arbitrary_reply_bytes_raise_only_typed_errors(data, cuts, i3, i6, expect):
    decode_path(data, cuts, Framing(i3, i6), expect)


@pytest.mark.slow
@SLOW
@given(reply_bytes, st.lists(st.integers(0, 400), max_size=6), st.integers(0, 3),
       st.integers(0, 3), st.none() | st.integers(0, 20))
def test_arbitrary_reply_bytes_raise_only_typed_errors_long(data, cuts, i3, i6, expect):
    decode_path(data, cuts, Framing(i3, i6), expect)


# A cycle reply whose values are anything a broken or hostile peer could print.
# Amplifier bits and the read-back are mostly valid, so that the values behind them are reached.
near_valid_lines = st.tuples(
    st.lists(st.sampled_from(["0", "1"]) | number_text, min_size=N, max_size=N),
    st.lists(number_text, min_size=2 * N + 1, max_size=2 * N + 1),
    st.just(str(HB)) | number_text,
).map(lambda t: [*t[0], *t[1], t[2]])

# The reading is filled in place: a value the parser let through would be in these arrays.
KNOWN_BAD = [
    cycle_values(["9" * 400] + ["0"] * (2 * N - 1), "0"),  # a long mantissa: float() gives inf
    cycle_values(["0"] * (2 * N), "9" * 400),  # the same as the heartbeat echo: OverflowError
    [*cycle_values(["0"] * (2 * N), "0")[:-1], "9" * 400],  # and as the read-back
]


def decode_lines(lines: list[str]) -> None:
    xch = CycleExchange(MOTORS, 1000, 1001)
    try:
        xch.decode(lines, HB)
    except PmacCommError:
        return
    assert_reading_finite(xch)


@FAST
@given(near_valid_lines)
@example(KNOWN_BAD[0])
@example(KNOWN_BAD[1])
@example(KNOWN_BAD[2])
def test_cycle_values_are_finite_or_refused(lines):
    decode_lines(lines)


@pytest.mark.slow
@SLOW
@given(near_valid_lines.filter(lambda ls: all(len(s) < 300 for s in ls)))
def test_cycle_values_of_ordinary_length_are_finite_or_refused_long(lines):
    decode_lines(lines)


@FAST
@given(st.lists(st.floats(-1e12, 1e12), min_size=2 * N, max_size=2 * N),
       st.integers(0, 1 << 35), st.integers(0, 5_000), st.integers(0, 7))
def test_one_flipped_bit_in_a_valid_reply_is_typed_or_finite(values, echo, where, bit):
    data = bytearray(valid_reply(cycle_values([f"{v:.3f}" for v in values], str(echo))))
    data[where % len(data)] ^= 1 << bit
    decode_path(bytes(data), [], Framing(), EXPECT)


# ---------------------------------------------------------------------------------------------
# Through the real UDP transport (long replies fetched with READREADY/GETBUFFER, resync after
# a failure), against a peer on a loopback socket that answers with the fuzz bytes.


class FuzzPeer:
    """A UDP peer: GETRESPONSE and GETBUFFER pop the next queued reply chunk (none: silence),
    READREADY says whether one is left, FLUSH answers '@'."""

    def __init__(self) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.sock.settimeout(0.05)
        self.port = self.sock.getsockname()[1]
        self.chunks: list[bytes] = []
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._serve, name="fuzz-peer")
        self._thread.start()

    def load(self, chunks: list[bytes]) -> None:
        with self._lock:
            self.chunks = list(chunks)

    def _answer(self, packet: bytes) -> bytes:
        if len(packet) < HEADER_SIZE:
            return b""
        request = HEADER.unpack_from(packet)[1]
        with self._lock:
            if request == Request.FLUSH:
                return b"@"
            if request == Request.READREADY:
                return b"\x01\x00" if self.chunks else b"\x00\x00"
            return self.chunks.pop(0) if self.chunks else b""

    def _serve(self) -> None:
        while not self._stop.is_set():
            try:
                packet, addr = self.sock.recvfrom(65536)
            except TimeoutError:
                continue
            reply = self._answer(packet)
            if reply:
                self.sock.sendto(reply, addr)

    def close(self) -> None:
        self._stop.set()
        self._thread.join()
        self.sock.close()


@pytest.fixture(scope="module")
def peer():
    p = FuzzPeer()
    yield p
    p.close()


@pytest.fixture(scope="module")
def udp(peer):
    t = UdpTransport("127.0.0.1", peer.port, timeout_s=0.01, retries=1)
    yield t
    t.close()


def exchange_once(udp: UdpTransport, peer: FuzzPeer, chunks: list[bytes]) -> None:
    from umac_ctrl.pmac import Pmac

    peer.load(chunks)
    xch = CycleExchange(MOTORS, 1000, 1001)
    try:
        Pmac(udp).exchange(xch, np.zeros(N), HB)
    except PmacCommError:
        return
    assert_reading_finite(xch)


@settings(max_examples=60, deadline=None)
@given(st.lists(reply_bytes, min_size=0, max_size=3))
def test_udp_exchange_with_arbitrary_replies_raises_only_typed_errors(udp, peer, chunks):
    exchange_once(udp, peer, chunks)


def test_a_long_mantissa_over_udp_never_reaches_the_reading(udp, peer):
    amps = b"1\r" * N
    exchange_once(udp, peer, [amps + b"1" * (1400 - len(amps)),
                              b"\r" + b"0\r" * (EXPECT - N - 2) + b"%d\r\x06" % HB])


def test_udp_transport_still_works_after_fuzzing(udp, peer):
    good = valid_reply(cycle_values(["1.5"] * (2 * N), "7"))
    exchange_once(udp, peer, [good])
    peer.load([good])
    xch = CycleExchange(MOTORS, 1000, 1001)
    from umac_ctrl.pmac import Pmac

    reading = Pmac(udp).exchange(xch, np.zeros(N), HB)
    assert reading.pos_counts == [1.5] * 6 and reading.echo == 7
    assert all(reading.amp_enabled)
