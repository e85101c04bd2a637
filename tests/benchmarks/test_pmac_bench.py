"""PMAC client figures: the cycle's encode+decode, and the exchange over loopback TCP/UDP
against a trivial echo peer compared with a bare socket round trip of the same bytes. The peer
and the reply are umac_ctrl.bench's, so `umac-ctrl bench` and this file measure the same thing.

    python -m pytest tests/benchmarks/test_pmac_bench.py -m benchmark --benchmark-enable -q -s
"""

from __future__ import annotations

import socket

import numpy as np
import pytest

from umac_ctrl.bench import CYCLE_HEARTBEAT, CYCLE_REPLY, MOTORS, EchoPeer, median_us
from umac_ctrl.pmac import CycleExchange, Pmac, open_transport
from umac_ctrl.pmac.codec import ReplyAssembler, encode_getresponse

pytestmark = pytest.mark.benchmark
N = 3000


def test_cycle_encode_decode(benchmark):
    xch = CycleExchange(MOTORS, 1000, 1001)
    asm = ReplyAssembler()
    pct = np.array([12.5, -3.25, 0.0, 99.9, -100.0, 1e-3])

    def cycle():
        xch.encode(pct, CYCLE_HEARTBEAT).encode("ascii")
        asm.reset(xch.expect_lines)
        asm.feed(CYCLE_REPLY)
        return xch.decode(asm.finish("cycle").lines, CYCLE_HEARTBEAT)

    reading = benchmark(cycle)
    assert reading.echo == CYCLE_HEARTBEAT
    median = benchmark.stats.stats.median * 1e6
    print(f"\ncycle encode+decode median {median:.1f} us")
    assert median <= 20.0


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_exchange_vs_bare_socket(kind, benchmark):
    peer = EchoPeer(kind)
    try:
        xch = CycleExchange(MOTORS, 1000, 1001)
        pct = np.zeros(6)
        packet = encode_getresponse(xch.encode(pct, CYCLE_HEARTBEAT).encode())
        if kind == "tcp":
            bare = socket.create_connection(("127.0.0.1", peer.port))
            bare.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        else:
            bare = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
            bare.connect(("127.0.0.1", peer.port))

        def bare_round_trip():
            bare.send(packet)
            got = 0
            while got < len(CYCLE_REPLY):
                got += len(bare.recv(4096))

        try:
            with Pmac(open_transport(f"{kind}://127.0.0.1:{peer.port}", timeout_s=1.0)) as pmac:
                bare_us = median_us(bare_round_trip, N)
                ours_us = median_us(lambda: pmac.exchange(xch, pct, CYCLE_HEARTBEAT), N)
                calls = [0]

                def counted():
                    calls[0] += 1
                    pmac.exchange(xch, pct, CYCLE_HEARTBEAT)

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
