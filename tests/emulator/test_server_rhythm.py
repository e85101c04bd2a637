"""What the served emulator does with the host's rhythm (hil_sim.servers): after a reply it
integrates the plant of the ticks due before the next request, and in the window that request
is due it polls rather than sleeps. The server is real (a real-time emulator, a UDP socket);
its I/O thread is not started, so the test calls the two steps itself."""

from __future__ import annotations

import socket
import time

import pytest
from emu_bytes import address, getresponse

from hil_sim import servers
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


def _expect_next_in(server: EmulatorServer, seconds: float, now: float | None = None) -> None:
    """Make the rhythm expect the next request ``seconds`` after ``now`` (default: the real
    clock's now) from a 1-kHz host."""
    period = 1e-3
    due = (time.monotonic() if now is None else now) + seconds
    server._rhythm.arrived(due - 2 * period)
    server._rhythm.arrived(due - period)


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
        assert [kind for _sock, (kind, _conn) in ready] == ["udp"]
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


class _VirtualClock:
    """``time`` for hil_sim.servers whose ``monotonic`` moves 10 µs at each reading: what the
    server decides then depends on its logic, not on how fast this machine runs the test."""

    def __init__(self, t0: float) -> None:
        self.t = t0

    def monotonic(self) -> float:
        self.t += 10e-6
        return self.t


def _wait_calls(server: EmulatorServer, monkeypatch) -> list:
    """The timeouts ``_wait`` selects with, in virtual time, when the next request is due in
    0.5 ms (its window opens in 0.25 ms and lasts 0.55 ms), nothing arrives, and the server
    is to wake in 3 ms."""
    clock = _VirtualClock(100.0)
    monkeypatch.setattr(servers, "time", clock)
    counting = _CountingSelect(lambda timeout: [])  # nothing arrives
    server._sel.select = counting
    _expect_next_in(server, 0.0005, now=clock.t)
    assert server._wait(clock.t + 0.003) == []
    return counting.timeouts


def test_a_server_with_a_cpu_of_its_own_polls_through_the_window(idle_server, monkeypatch):
    server, _emu = idle_server
    timeouts = _wait_calls(server, monkeypatch)
    assert timeouts[0] == pytest.approx(0.00025, abs=1e-4)  # asleep until the window opens
    assert set(timeouts[1:]) == {0.0} and len(timeouts) > 10  # then polling through it


def test_beside_its_host_it_sleeps_through_the_window_in_one_select(idle_server, monkeypatch):
    server, _emu = idle_server
    server.beside_host = True
    timeouts = _wait_calls(server, monkeypatch)
    assert timeouts == [pytest.approx(0.003, abs=1e-4)]
