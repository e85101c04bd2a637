"""Fuzzing a real `umac-ctrl emulator` process with random request packets over TCP and UDP.

The packets never contain '=' or '$' anywhere (header included, since a desynchronised TCP
stream may read header bytes as text): no assignment and no ``$$$`` reset can be formed, so
after the fuzz every P-variable and the framing I-variables must be exactly as they were, and
the emulator must still answer VER correctly on fresh connections of both kinds.
"""

from __future__ import annotations

import random
import select
import socket

import pytest
from reliability_helpers import address

from hil_sim.ethernet import FramingError, request_size
from umac_ctrl.pmac.codec import encode_getresponse
from umac_ctrl.pmac.wire import HEADER, MAX_REQUEST_DATA, VR_DOWNLOAD, VR_UPLOAD, Request

N_P = 8192
FORBIDDEN = frozenset(b"=$")
ALLOWED = bytes(b for b in range(256) if b not in FORBIDDEN)
TEXT = bytes(b for b in range(0x20, 0x7F) if b not in FORBIDDEN)
CODES = [int(r) for r in Request]


def _bytes(rng: random.Random, n: int, alphabet: bytes) -> bytes:
    return bytes(rng.choice(alphabet) for _ in range(n))


def _clean(packet: bytes) -> bytes:
    return bytes(b for b in packet if b not in FORBIDDEN)


def random_packet(rng: random.Random) -> bytes:
    """Well-formed headers with random codes and payloads, near-misses, and pure noise."""
    kind = rng.random()
    if kind < 0.5:  # a well-formed request: known code, random arguments, text-like payload
        code = rng.choice(CODES)
        rtype = rng.choice((VR_DOWNLOAD, VR_UPLOAD))
        data = _bytes(rng, rng.randrange(0, 60), TEXT if rng.random() < 0.7 else ALLOWED)
        length = len(data) if rtype == VR_DOWNLOAD else rng.randrange(0, 3000)
        packet = HEADER.pack(rtype, code, rng.randrange(1 << 16), rng.randrange(1 << 16),
                             length) + (data if rtype == VR_DOWNLOAD else b"")
    elif kind < 0.8:  # a header whose fields lie: any code, any length, short or long data
        packet = HEADER.pack(rng.choice((VR_DOWNLOAD, VR_UPLOAD, rng.randrange(256))),
                             rng.randrange(256), rng.randrange(1 << 16), rng.randrange(1 << 16),
                             rng.choice((rng.randrange(1 << 16), rng.randrange(40),
                                         MAX_REQUEST_DATA + 1)))
        packet += _bytes(rng, rng.randrange(0, 50), ALLOWED)
    else:  # noise of any length
        packet = _bytes(rng, rng.randrange(0, 1500), ALLOWED)
    return _clean(packet)


REPLY_WAIT_S = 2.0


def _drain(sock: socket.socket) -> int:
    """Bytes waiting on the socket right now, read without blocking."""
    n = 0
    while select.select([sock], [], [], 0.0)[0]:
        chunk = sock.recv(65536)
        if not chunk:
            break
        n += len(chunk)
    return n


def fuzz_udp(endpoint: str, packets: list[bytes]) -> int:
    """Lock-step: every non-empty datagram must be answered by exactly one reply datagram
    (a zero-length datagram carries nothing and is skipped). Returns the replies counted."""
    replies = 0
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(REPLY_WAIT_S)
        sock.connect(address(endpoint))
        for packet in packets:
            if not packet:
                continue
            sock.send(packet)
            assert sock.recv(65536), f"empty reply to {packet!r}"
            replies += 1
        sock.setblocking(False)
        assert _drain(sock) == 0, "a datagram was answered twice"
    return replies


def _replies_expected(stream: bytes) -> int:
    """Replies the server's own framing rule (``request_size``) promises for ``stream``: one per
    complete request, one ERR004 for an unframeable header (after which it drops what it holds,
    how much depending on how the bytes were split, so the count is a lower bound past it)."""
    buffered, replies = bytearray(stream), 0
    while True:
        try:
            size = request_size(buffered)
        except FramingError:
            return replies + 1
        if size is None or len(buffered) < size:
            return replies
        del buffered[:size]
        replies += 1


def fuzz_tcp(endpoint: str, packets: list[bytes], rng: random.Random) -> int:
    """Stream the packets in groups of 1..5 per connection (requests split across and sharing
    sends), then half-close: the server must answer whenever its framing rule says a reply is
    due, and close its side. Returns the connections that got a reply."""
    answered = i = 0
    while i < len(packets):
        group = packets[i:i + rng.randint(1, 5)]
        i += len(group)
        with socket.create_connection(address(endpoint)) as sock:
            sock.settimeout(REPLY_WAIT_S)
            for packet in group:
                sock.sendall(packet)
            sock.shutdown(socket.SHUT_WR)
            received = 0
            while chunk := sock.recv(65536):  # to EOF: a timeout here means it hung the link
                received += len(chunk)
        assert (received > 0) == (_replies_expected(b"".join(group)) > 0), group
        answered += received > 0
    return answered


def ver_over(kind: str, endpoint: str) -> bytes:
    """VER on a fresh connection / socket."""
    packet = encode_getresponse(b"VER")
    if kind == "tcp":
        with socket.create_connection(address(endpoint), timeout=2.0) as sock:
            sock.sendall(packet)
            return sock.recv(1400)
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as sock:
        sock.settimeout(2.0)
        sock.connect(address(endpoint))
        sock.send(packet)
        return sock.recv(1400)


def _framing_vars(control) -> str:
    return control.command("I3 I6")


def run_fuzz(emulator, control, n_packets: int, seed: int) -> None:
    control.command("I3=2 I6=1")
    rng = random.Random(seed)
    for n in rng.sample(range(N_P), 64):  # distinctive values, so a reset would show
        control.command(f"P{n}={rng.randrange(1, 10**6)}.25")
    before = control.state(range(N_P))["p"]
    framing = _framing_vars(control)

    packets = [random_packet(rng) for _ in range(n_packets)]
    assert not any(FORBIDDEN & set(p) for p in packets)
    assert fuzz_udp(emulator.endpoints["udp"], packets) == sum(1 for p in packets if p)
    assert fuzz_tcp(emulator.endpoints["tcp"], packets, rng) > 0

    assert emulator.process.poll() is None, emulator.output()
    for kind in ("tcp", "udp"):
        assert ver_over(kind, emulator.endpoints[kind]) == b"1.947  \r\x06"
    after = control.state(range(N_P))["p"]
    changed = {n: (before[n], after[n]) for n in before if before[n] != after[n]}
    assert changed == {}, f"P-variables changed without an assignment: {changed}"
    assert _framing_vars(control) == framing


def test_10000_random_packets_over_tcp_and_udp(emulator, control):
    run_fuzz(emulator, control, 10_000, seed=1)


@pytest.mark.slow
@pytest.mark.parametrize("seed", range(2, 7))
def test_more_random_packets_over_tcp_and_udp(emulator, control, seed):
    run_fuzz(emulator, control, 50_000, seed=seed)
