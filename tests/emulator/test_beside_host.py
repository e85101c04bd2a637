"""The emulator beside its host on one CPU (``umac-ctrl emulator --cpu``) keeps out of the
host's turns: it never integrates ahead right after a reply, as on its own CPU it does (a real
server with its I/O thread running, a real UDP client sending a 1-kHz cycle), but once the host
has computed, runs the ticks due before its next request can come and integrates the plant of
the rest (in virtual time); and its servo ticks wait while the host computes and while it spins
up to its next request."""

from __future__ import annotations

import math
import socket
import time

import pytest
from emu_bytes import address, getresponse

from hil_sim.emulator import Emulator
from hil_sim.rhythm import POLL_TAIL_S
from hil_sim.servers import (
    AHEAD_MARGIN_S,
    HOST_COMPUTE_S,
    HOST_SPIN_S,
    RUN_AHEAD_MARGIN_S,
    RUN_AHEAD_MAX_S,
    EmulatorServer,
)


def _step_aheads(cfg, *, beside_host: bool, requests: int = 30) -> tuple[int, int]:
    """While the server serves a 1-kHz cycle: how often it set out to integrate ahead after a
    reply, and how often it integrated any ticks ahead at all."""
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    server = EmulatorServer(emu, udp=("127.0.0.1", 0), beside_host=beside_host)
    emu.command("I3=2 I6=1 #1O1#2O1#3O0.5#4O1#5O1#6O0.5")
    after_reply, integrated = [], []
    step_ahead, emu_step_ahead = server._step_ahead, emu.step_ahead

    def counted() -> None:
        after_reply.append(None)
        step_ahead()

    def counted_ticks(ticks: int) -> None:
        integrated.append(ticks)
        emu_step_ahead(ticks)

    server._step_ahead = counted
    emu.step_ahead = counted_ticks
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
    return len(after_reply), len(integrated)


def test_on_a_cpu_of_its_own_it_integrates_ahead_after_each_request(cfg):
    after_reply, integrated = _step_aheads(cfg, beside_host=False)
    assert after_reply == 30
    assert integrated > 0


def test_beside_its_host_it_never_integrates_ahead_after_a_reply(cfg):
    # Whether a tick falls due in the short span before a request that it integrates ahead
    # depends on where the real clock puts the ticks: that is checked in virtual time below.
    after_reply, _integrated = _step_aheads(cfg, beside_host=True)
    assert after_reply == 0


@pytest.fixture
def beside(cfg):
    """Makes servers beside their host whose last request came at t and was answered at once;
    the rhythm expects the next one at t + period_s. Returns (server, t); closes them after."""
    made = []

    def make(period_s: float = 1e-3) -> tuple[EmulatorServer, float]:
        server = EmulatorServer(Emulator(cfg.machine, cfg.plant, realtime=True), control=None,
                                beside_host=True)
        made.append(server)
        t = 100.0
        server._rhythm.arrived(t - period_s)
        server._rhythm.arrived(t)
        server._served_at = t
        return server, t

    yield make
    for server in made:
        server._close_all()


def test_beside_its_host_ticks_wait_while_the_host_computes_and_before_its_next_request(beside):
    server, t = beside()
    end_compute, due = t + HOST_COMPUTE_S, t + 1e-3
    assert server._host_turn_end(t + 1e-6) == end_compute
    assert server._host_turn_end(end_compute) is None  # the host sleeps: ticks run on time
    assert server._host_turn_end(due - HOST_SPIN_S - 1e-6) is None
    assert server._host_turn_end(due - HOST_SPIN_S) == due + POLL_TAIL_S
    assert server._host_turn_end(due + POLL_TAIL_S + 1e-6) is None  # no request came: no rhythm


def test_without_a_rhythm_or_on_a_cpu_of_its_own_ticks_never_wait(beside):
    server, t = beside(period_s=1.0)  # a gap over MAX_PERIOD_S: not a control cycle
    assert server._host_turn_end(t + 1e-6) is None
    server, t = beside()
    server.beside_host = False
    assert server._host_turn_end(t + 1e-6) is None


class _FakeClock:
    """Stands in for the emulator's clock: ticks due at the given times, run ahead or
    integrated ahead as the server asks, each call recorded."""

    def __init__(self, deadlines: list[float]) -> None:
        self.deadlines, self.done, self.ran, self.integrated = deadlines, 0, [], []

    def ticks_due_before(self, t: float) -> int:
        return sum(1 for d in self.deadlines if d < t) - self.done

    def run_ahead(self, until: float) -> int:
        n = self.ticks_due_before(until)
        self.done += n
        self.ran.append((until, n))
        return n

    def step_ahead(self, ticks: int) -> None:
        self.integrated.append(ticks)


def _fake_clock(server: EmulatorServer, deadlines: list[float]) -> _FakeClock:
    fake = _FakeClock(deadlines)
    server.emulator.ticks_due_before = fake.ticks_due_before
    server.emulator.run_ahead = fake.run_ahead
    server.emulator.step_ahead = fake.step_ahead
    return fake


def test_beside_its_host_it_runs_the_ticks_due_before_the_next_request_can_come_once_it_sleeps(
        beside):
    server, t = beside()
    due = t + 1e-3  # a steady host: the earliest the next request can come is when it is due
    # Two to run, one to integrate, and one due too late after the request for either.
    fake = _fake_clock(server, [due - 300e-6, due - 50e-6, due + 20e-6, due + AHEAD_MARGIN_S])
    start = t + HOST_COMPUTE_S  # the host's turn after the reply ends
    assert server._ahead_of_request(start - 1e-6) == start  # wake then
    assert fake.ran == [] and fake.integrated == []
    assert server._ahead_of_request(start) == math.inf
    assert fake.ran == [(due - RUN_AHEAD_MARGIN_S, 2)]
    assert fake.integrated == [1]  # the tick due after the request may come: plant only
    assert server._ahead_of_request(start + 1e-5) == math.inf  # once per request
    assert len(fake.ran) == 1 and fake.integrated == [1]
    server._rhythm.arrived(due)  # the next request, answered at once: the one after is next
    server._served_at = due
    assert server._ahead_of_request(due + 1e-5) == due + HOST_COMPUTE_S


def test_a_slow_host_has_its_ticks_run_at_most_a_millisecond_ahead(beside):
    server, t = beside(period_s=10e-3)  # 100 Hz: 22 ticks between requests
    start = t + HOST_COMPUTE_S
    fake = _fake_clock(server, [start + k * 443e-6 for k in range(1, 23)])
    server._ahead_of_request(start)
    assert fake.ran == [(start + RUN_AHEAD_MAX_S, 2)]  # the two due in its first millisecond


def test_a_request_that_came_late_moves_no_tick_ahead_of_the_earliest_one(beside):
    server, t = beside()
    server._rhythm.arrived(t + 1e-3 + 40e-6)  # 40 µs late: the one after may be on time
    server._served_at = server._rhythm.last
    due, earliest = server._rhythm.expected(t), server._rhythm.earliest(t)
    assert earliest < due - 30e-6
    fake = _fake_clock(server, [earliest - 5e-6, due - 5e-6])  # neither before the margin
    server._ahead_of_request(server._served_at + HOST_COMPUTE_S)
    assert fake.ran == [(earliest - RUN_AHEAD_MARGIN_S, 0)] and fake.integrated == [2]


def test_without_a_rhythm_nothing_is_integrated_ahead_of_a_request(beside):
    server, _t = beside(period_s=1.0)
    server.emulator.step_ahead = lambda ticks: pytest.fail("integrated ahead without a rhythm")
    server.emulator.run_ahead = lambda until: pytest.fail("ran ahead without a rhythm")
    assert server._ahead_of_request(_t + 0.5) == math.inf
