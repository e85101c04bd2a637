"""The CPU wake-up latency the loop asks of the kernel's PM QoS (``/dev/cpu_dma_latency``).

An idle CPU enters the deepest idle state whose exit latency the request allows. In a VM that
state halts the virtual CPU, and its host must then schedule it again before the guest's timer
or packet is seen. On the 2-core KVM VMs of this project that wait is counted as steal: a
1-kHz loopback ping-pong lost 17 % of CPU 1's time to it, and a 20-s dry-run missed 3-19 % of
its cycles. With 0 µs requested the idle CPUs poll instead, and the same runs lost under 1 %
and missed 0.2-0.4 % (docs/benchmarks.md, 2026-12-21). Hardware PCs gain the same way from
shallow C-states (their exit latency is tens to hundreds of µs).

The request holds while its file stays open, and the kernel drops it when the process ends,
however it ends: nothing outlives the run.
"""

from __future__ import annotations

import os
import struct
from pathlib import Path

DEVICE = Path("/dev/cpu_dma_latency")


class LatencyRequest:
    """An open PM QoS request of ``latency_us`` (raises OSError if the device refuses it)."""

    def __init__(self, latency_us: int, device: Path = DEVICE) -> None:
        fd = os.open(device, os.O_WRONLY | os.O_CLOEXEC)
        try:
            os.write(fd, struct.pack("=i", latency_us))  # the binary form: a native s32
        except OSError:
            os.close(fd)
            raise
        self._fd: int | None = fd

    def release(self) -> None:
        """Withdraw the request; safe to call twice."""
        if self._fd is not None:
            fd, self._fd = self._fd, None
            os.close(fd)


def current_us(device: Path = DEVICE) -> int:
    """The latency every request together now allows (reading the device gives it)."""
    with open(device, "rb") as f:
        return struct.unpack("=i", f.read(4))[0]
