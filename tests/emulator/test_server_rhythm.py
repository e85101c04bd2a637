"""What the served emulator does with the host's rhythm (hil_sim.servers): after a reply it
integrates the plant of the ticks due before the next request, and in the window that request
is due it polls rather than sleeps. The server is real (a real-time emulator, a UDP socket);
its I/O thread is not started, so the test calls the two steps itself."""

from __future__ import annotations

import socket
import time

import pytest
from emu_bytes import address, getresponse

from hil_sim.emulator import Emulator
from hil_sim.rhythm import POLL_TAIL_S
from hil_sim.servers import EmulatorServer


@pytest.fixture
def idle_server(cfg):
    """A server whose clock runs but whose I/O thread does not: the test drives it."""
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    server = EmulatorServer(emu, udp=("127.0.0.1", 0))
    emu.start(thread=False)
    emu.command("I3=2 I6=1 #1O1#2O1#3O0.5#4O1#5O1#6O0.5")
    time.sleep(0.005)
    emu.sync()  # a tick releases the brakes
    yield server, emu
    emu.stop()
    server._close_all()


def _expect_next_in(server: EmulatorServer, seconds: float) -> None:
    """Make the rhythm expect the next request ``seconds`` from now (a 1-kHz host)."""
    period = 1e-3
    server._rhythm.arrived(time.monotonic() + seconds - 2 * period)
    server._rhythm.arrived(time.monotonic() + seconds - period)


def test_after_a_reply_the_ticks_before_the_next_request_are_stepped_ahead(idle_server):
    server, emu = idle_server
    _expect_next_in(server, 0.05)  # 113 ticks away: time for many, even on a slow machine
    server._step_ahead()
    stepped = len(emu.core.wired._ahead)
    assert stepped >= 1
    time.sleep(0.002)
    emu.sync()  # the ticks due by now take their results
    assert len(emu.core.wired._ahead) < stepped


def test_no_rhythm_no_step_ahead(idle_server):
    server, emu = idle_server
    server._step_ahead()
    assert not emu.core.wired._ahead


def test_in_the_window_a_request_is_read_at_once_and_none_ends_at_the_wake(idle_server):
    server, _emu = idle_server
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as client:
        client.connect(address(server.endpoints["udp"]))
        _expect_next_in(server, 0.0)
        client.send(getresponse("I10"))
        ready = server._wait(time.monotonic() + 1.0)
        assert [key.data[0] for key, _events in ready] == ["udp"]
        server._udp.recvfrom(2048)
        # Nothing more comes: polling gives up at the window's tail (or the wake), empty.
        assert server._wait(time.monotonic() + 0.002) == []
        assert server._rhythm.expected(time.monotonic() + POLL_TAIL_S) is None


class _CountingSelect:
    """Wraps a selector's ``select`` to record the timeouts it is called with."""

    def __init__(self, select):
        self.select, self.timeouts = select, []

    def __call__(self, timeout=None):
        self.timeouts.append(timeout)
        return self.select(timeout)


def _wait_calls(server: EmulatorServer) -> list:
    counting = _CountingSelect(server._sel.select)
    server._sel.select = counting
    _expect_next_in(server, 0.0005)  # the window opens now and lasts about a millisecond
    assert server._wait(time.monotonic() + 0.003) == []
    return counting.timeouts


def test_a_server_with_a_cpu_of_its_own_polls_through_the_window(idle_server):
    server, _emu = idle_server
    assert 0.0 in _wait_calls(server)


def test_beside_its_host_it_sleeps_through_the_window_in_one_select(idle_server):
    server, _emu = idle_server
    server.beside_host = True
    timeouts = _wait_calls(server)
    assert len(timeouts) == 1 and timeouts[0] > 0.002
