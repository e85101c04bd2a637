"""Ticks run before their deadlines (``Emulator.run_ahead``): they compute what they would
have at their deadlines, nothing runs twice, and no access sees one before its time — one that
comes earlier waits for the deadline. The clock is real; its start is moved 50 ms into the
future so that no tick falls due while a test sets up, however slow the machine."""

from __future__ import annotations

import time

import pytest
from emu_bytes import getresponse

from hil_sim.emulator import MAX_CATCHUP, Emulator

OUTPUTS = "#1O1#2O1#3O0.5#4O1#5O1#6O0.5"


@pytest.fixture
def clocked(cfg):
    """A real-time emulator with its motors in open loop whose first tick is due in 50 ms."""
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    emu.start(thread=False)
    emu._clock.t0 = time.monotonic() + 0.05
    emu.command(OUTPUTS)
    yield emu
    emu.stop()


def _deadline(emu: Emulator, tick: int) -> float:
    c = emu._clock
    return c.t0 + tick * c.period


def test_ticks_run_ahead_compute_what_they_would_have_at_their_deadlines(cfg, clocked):
    stepped = Emulator(cfg.machine, cfg.plant, realtime=False)
    stepped.command(OUTPUTS)
    assert clocked.run_ahead(_deadline(clocked, 3) + 1e-6) == 3
    stepped.advance_ticks(3)
    assert clocked.core.wired.sim.x == stepped.core.wired.sim.x
    assert clocked.snapshot()["motors"] == stepped.snapshot()["motors"]
    assert clocked.ticks == stepped.ticks == 3


def test_an_access_before_the_last_deadline_waits_for_it(clocked):
    session = clocked.ethernet_session()
    clocked.run_ahead(_deadline(clocked, 2) + 1e-6)
    reply = clocked.handle_on(session, getresponse("I10"), arrived=time.monotonic())
    assert time.monotonic() >= _deadline(clocked, 2)
    assert reply.endswith(b"\x06")
    assert clocked.waits_for_ticks_ahead == 1
    assert clocked.ticks == 2


def test_an_access_after_the_deadline_does_not_wait(clocked):
    clocked.run_ahead(_deadline(clocked, 1) + 1e-6)
    time.sleep(max(0.0, _deadline(clocked, 1) - time.monotonic()))
    clocked.command("I10")
    assert clocked.waits_for_ticks_ahead == 0


def test_no_tick_runs_twice(clocked):
    clocked.run_ahead(_deadline(clocked, 2) + 1e-6)
    assert clocked.sync() == pytest.approx(_deadline(clocked, 3), abs=1e-9)
    assert clocked.run_ahead(_deadline(clocked, 2) + 1e-6) == 0  # already run
    assert clocked.ticks == clocked._clock.done == 2


def test_at_most_max_catchup_ticks_run_ahead_at_once(clocked):
    assert clocked.run_ahead(_deadline(clocked, 3 * MAX_CATCHUP)) == MAX_CATCHUP
    assert clocked.ticks == MAX_CATCHUP


def test_without_a_running_clock_nothing_runs_ahead(cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    assert emu.run_ahead(time.monotonic() + 1.0) == 0
    assert emu.ticks == 0
