"""Fixtures of the emulator tests: the packaged config, stepped emulators, served emulators."""

from __future__ import annotations

import socket

import pytest
from emu_bytes import address

from hil_sim.emulator import Emulator
from hil_sim.servers import EmulatorServer
from umac_ctrl.config import default_config_path, load_config


@pytest.fixture(scope="session")
def cfg():
    return load_config(default_config_path())


@pytest.fixture
def emu(cfg):
    """A stepped emulator that answers with ACK framing (I3=2, I6=1), as hosts set it."""
    e = Emulator(cfg.machine, cfg.plant, realtime=False)
    assert e.command("I3=2 I6=1") == b"\x06"
    return e


@pytest.fixture
def served(emu):
    """``emu`` behind TCP, UDP, a pty and the control socket on loopback."""
    server = EmulatorServer(emu, tcp=("127.0.0.1", 0), udp=("127.0.0.1", 0), pty=True)
    server.start()
    yield server
    server.stop()


@pytest.fixture
def tcp(served):
    """A TCP connection to ``served``, for raw bytes."""
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        yield s
