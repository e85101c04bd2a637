"""PMAC client figures: the cycle's encode+decode, and the exchange over loopback TCP/UDP
against a trivial echo peer compared with a bare socket round trip of the same bytes.

    python -m pytest tests/benchmarks/test_pmac_bench.py -m benchmark --benchmark-enable -q -s
"""

from __future__ import annotations

import select
import socket
import statistics
import threading
import time

import numpy as np
import pytest

from umac_ctrl.pmac import CycleExchange, Pmac, open_transport
from umac_ctrl.pmac.codec import ReplyAssembler

pytestmark = pytest.mark.benchmark
MOTORS = [1, 2, 3, 4, 5, 6]
REPLY = ("".join(f"{123456789.125 * m:.3f}\r" for m in MOTORS)
         + "".join(f"{-12.3456 * m:.4f}\r" for m in MOTORS) + "4242\r\x06").encode()
N = 3000


def test_cycle_encode_decode(benchmark):
    xch = CycleExchange(MOTORS, 1000, 1001)
    asm = ReplyAssembler()
    pct = np.array([12.5, -3.25, 0.0, 99.9, -100.0, 1e-3])

    def cycle():
        xch.encode(pct, 4242).encode("ascii")
        asm.reset(xch.expect_lines)
        asm.feed(REPLY)
        return xch.decode(asm.finish("cycle").lines)

    reading = benchmark(cycle)
    assert reading.echo == 4242
    median_us = benchmark.stats.stats.median * 1e6
    print(f"\ncycle encode+decode median {median_us:.1f} us")
    assert median_us <= 20.0


class _EchoPeer:
    """Answers every request with the fixed cycle reply (UDP datagram or TCP segment)."""

    def __init__(self, kind: str) -> None:
        self.kind, self.stop = kind, threading.Event()
        if kind == "tcp":
            self.sock = socket.create_server(("127.0.0.1", 0))
        else:
            self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self) -> None:
        conns: list[socket.socket] = []
        try:
            while not self.stop.is_set():
                ready, _, _ = select.select([self.sock, *conns], [], [], 0.05)
                for s in ready:
                    if self.kind == "udp":
                        _, addr = s.recvfrom(4096)
                        s.sendto(REPLY, addr)
                    elif s is self.sock:
                        c, _ = s.accept()
                        c.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
                        conns.append(c)
                    elif s.recv(4096):
                        s.sendall(REPLY)
                    else:
                        conns.remove(s)
                        s.close()
        finally:
            for c in conns:
                c.close()
            self.sock.close()

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)


def _median_us(fn) -> float:
    for _ in range(200):
        fn()
    times = []
    for _ in range(N):
        t0 = time.perf_counter_ns()
        fn()
        times.append(time.perf_counter_ns() - t0)
    return statistics.median(times) / 1000.0


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_exchange_vs_bare_socket(kind, benchmark):
    peer = _EchoPeer(kind)
    try:
        xch = CycleExchange(MOTORS, 1000, 1001)
        pct = np.zeros(6)
        request = xch.encode(pct, 1).encode()
        packet = bytes([0x40, 0xBF, 0, 0]) + len(request).to_bytes(2, "big") + request
        if kind == "tcp":
            bare = socket.create_connection(("127.0.0.1", peer.port))
            bare.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        else:
            bare = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            bare.connect(("127.0.0.1", peer.port))

        def bare_round_trip():
            bare.send(packet)
            got = b""
            while len(got) < len(REPLY):
                got += bare.recv(4096)

        try:
            with Pmac(open_transport(f"{kind}://127.0.0.1:{peer.port}", timeout_s=1.0)) as pmac:
                bare_us = _median_us(bare_round_trip)
                ours_us = _median_us(lambda: pmac.exchange(xch, pct, 1))
                calls = [0]

                def counted():
                    calls[0] += 1
                    pmac.exchange(xch, pct, 1)

                before = pmac.transport.counters.requests
                benchmark(counted)
                assert pmac.transport.counters.requests - before == calls[0]  # one per cycle
        finally:
            bare.close()
    finally:
        peer.close()
    benchmark.extra_info.update(bare_us=bare_us, exchange_us=ours_us)
    print(f"\n{kind}: bare round trip median {bare_us:.1f} us, exchange {ours_us:.1f} us, "
          f"ratio {ours_us / bare_us:.2f}")
    assert ours_us <= 2.0 * bare_us
