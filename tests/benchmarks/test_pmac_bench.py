"""PMAC client figures: the cycle's encode+decode, and the exchange over loopback TCP/UDP
against a trivial echo peer compared with a bare socket round trip of the same bytes. The peer
and the reply are umac_ctrl.bench's, so `umac-ctrl bench` and this file measure the same thing.

    python -m pytest tests/benchmarks/test_pmac_bench.py -m benchmark --benchmark-enable -q -s
"""

from __future__ import annotations

import numpy as np
import pytest

from umac_ctrl.bench import CYCLE_HEARTBEAT, CYCLE_REPLY, MOTORS, exchange_vs_bare
from umac_ctrl.pmac import CycleExchange
from umac_ctrl.pmac.codec import ReplyAssembler

pytestmark = pytest.mark.benchmark


def test_cycle_encode_decode(benchmark, cal):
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
    print(f"\ncycle encode+decode median {median:.1f} us = {median / cal.python_us:.2f} cal")
    assert median / cal.python_us <= 1.2  # bench's target: 20 us on the reference machine


@pytest.mark.parametrize("kind", ["tcp", "udp"])
def test_exchange_vs_bare_socket(kind):
    result = exchange_vs_bare(kind)(False)
    print(f"\n{kind}: ratio {result.value:.2f} ({result.detail})")
    assert result.passed, result.detail
