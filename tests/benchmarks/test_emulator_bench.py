"""Emulator figures: one cycle exchange (6 writes, 12 reads and the echo) through
``handle_request``, and the real-time servo clock under 1000 exchanges/s over UDP.

Run: python -m pytest tests/benchmarks/test_emulator_bench.py -m benchmark --benchmark-enable -q -s
"""

from __future__ import annotations

import os
import socket
import struct
import time

import pytest

from hil_sim.emulator import Emulator
from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.runtime.emulator_process import EmulatorProcess

pytestmark = pytest.mark.benchmark

CYCLE = ("#1O1.2500#2O-0.5000#3O0.0000#4O1.2500#5O-0.5000#6O0.0000 P1000={k} "
         "#1P#2P#3P#4P#5P#6P #1V#2V#3V#4V#5V#6V P1001")  # fmt: skip


def request(k: int) -> bytes:
    data = CYCLE.format(k=k).encode()
    return struct.pack(">BBHHH", 0x40, 0xBF, 0, 0, len(data)) + data


@pytest.fixture(scope="module")
def cfg():
    return load_config(default_config_path())


def test_cycle_exchange_processing(benchmark, cfg, cal):
    emu = Emulator(cfg.machine, cfg.plant, realtime=False)
    packets = [request(k) for k in range(1000)]
    it = iter(range(10**9))

    def one():
        return emu.handle_request(packets[next(it) % 1000])

    reply = benchmark(one)
    assert reply.count(b"\r") == 13 and reply.endswith(b"\x06")
    # bench's target: 100 us on the reference machine
    assert benchmark.stats.stats.median * 1e6 / cal.python_us <= 5.9


def test_servo_tick(benchmark, cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=False)
    emu.command("#1J/#2J/#3J/#4J/#5J/#6J/")
    benchmark(emu.advance_ticks, 1)
    assert benchmark.stats.stats.median < 1.0 / cfg.plant.servo_hz


def test_realtime_clock_under_udp_load(cfg):
    """`umac-ctrl emulator` in its own process, as in use; 1000 cycle exchanges per second."""
    with EmulatorProcess(default_config_path(), tcp=False, udp=True) as emulator:
        host, port = emulator.endpoints["udp"].rsplit(":", 1)
        seconds, rate = 10.0, 1000.0
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
            s.settimeout(0.5)
            s.connect((host, int(port)))
            before = emulator.control({"cmd": "state"})
            rtts, lost = [], 0
            t0 = time.monotonic()
            for k in range(int(seconds * rate)):
                deadline = t0 + k / rate
                if deadline - time.monotonic() > 3e-4:
                    time.sleep(deadline - time.monotonic() - 2e-4)
                while time.monotonic() < deadline:
                    pass
                sent = time.perf_counter()
                s.send(request(k))
                try:
                    s.recv(2048)
                except TimeoutError:
                    lost += 1
                    continue
                rtts.append(time.perf_counter() - sent)
            after = emulator.control({"cmd": "state"})
            wall = time.monotonic() - t0
    ticks = after["ticks"] - before["ticks"]
    missed = after["missed_ticks"] - before["missed_ticks"]
    expected = wall * cfg.plant.servo_hz
    rtts.sort()
    print(f"\nrealtime: {ticks} ticks in {wall:.2f} s (expected {expected:.0f}), missed {missed} "
          f"({100.0 * missed / expected:.2f} %), late wake-ups "
          f"{after['late_wakeups'] - before['late_wakeups']}; {len(rtts)} exchanges, lost {lost}; "
          f"UDP round trip p50 {rtts[len(rtts) // 2] * 1e6:.0f} us, "
          f"p99 {rtts[int(len(rtts) * 0.99)] * 1e6:.0f} us")
    assert ticks + missed == pytest.approx(expected, rel=0.01)


def _cpu_seconds(pid: int) -> float:
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()  # utime, stime: fields 14, 15
    return (int(fields[11]) + int(fields[12])) / os.sysconf("SC_CLK_TCK")


def test_idle_emulator_cpu(cfg):
    """`umac-ctrl emulator` with no client: motors killed, brakes on, its ticks batched."""
    with EmulatorProcess(default_config_path(), tcp=False, udp=True) as emulator:
        pid = emulator.process.pid
        time.sleep(1.0)
        before = emulator.control({"cmd": "state"})
        cpu0, t0 = _cpu_seconds(pid), time.monotonic()
        time.sleep(5.0)
        cpu, wall = _cpu_seconds(pid) - cpu0, time.monotonic() - t0
        after = emulator.control({"cmd": "state"})
    ticks = after["ticks"] - before["ticks"]
    print(f"\nidle emulator: {100 * cpu / wall:.1f} % of a core, {ticks} ticks in {wall:.2f} s")
    assert cpu / wall <= 0.15
    assert ticks == pytest.approx(wall * cfg.plant.servo_hz, rel=0.02)
