"""The emulator beside its host on one CPU (``umac-ctrl emulator --cpu``) does its work only
while the host waits for it: it never integrates ahead, which on its own CPU it does after each
reply. A real server with its I/O thread running, a real UDP client sending a 1-kHz cycle."""

from __future__ import annotations

import socket
import time

import pytest
from emu_bytes import address, getresponse

from hil_sim.emulator import Emulator
from hil_sim.servers import EmulatorServer


def _step_aheads(cfg, *, beside_host: bool, requests: int = 30) -> int:
    """How often the server set out to integrate ahead while serving a 1-kHz cycle."""
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    server = EmulatorServer(emu, udp=("127.0.0.1", 0), beside_host=beside_host)
    emu.command("I3=2 I6=1 #1O1#2O1#3O0.5#4O1#5O1#6O0.5")
    calls = []
    step_ahead = server._step_ahead

    def counted() -> None:
        calls.append(None)
        step_ahead()

    server._step_ahead = counted
    endpoints = server.start()
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
            client.connect(address(endpoints["udp"]))
            client.settimeout(2.0)
            for _ in range(requests):
                client.send(getresponse("P1000"))
                client.recv(2048)
                time.sleep(0.001)
    finally:
        server.stop()
    return len(calls)


@pytest.mark.parametrize(("beside_host", "expected"), [(False, 30), (True, 0)])
def test_it_integrates_ahead_after_each_request_only_on_a_cpu_of_its_own(cfg, beside_host,
                                                                           expected):
    assert _step_aheads(cfg, beside_host=beside_host) == expected
