"""Integrating the plant ahead of its ticks (``Emulator.step_ahead``) changes when the work is
done, never what a tick computes: a run that steps ahead at random moments, with host commands
and knocks between the ticks, equals one that never does, bit for bit."""

from __future__ import annotations

import time

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st
from test_servo_tick import _plant_state

from hil_sim.emulator import Emulator

# Host actions between ticks: each changes (or not) the inputs the steps ahead assumed.
_ACTIONS = [
    "#1O2.5#2O-1#3O0.5#4O2.5#5O-1#6O0.5",  # the cycle line's outputs
    "#1O2.6#2O-1#3O0.5#4O2.5#5O-1#6O0.4",
    "#3K",  # a brake engages
    "#3O0.5",  # and releases
    "#2J/",  # a closed loop: its output is the PID's, nothing is stepped ahead
    "#2O-1",
    "P1000=P1000+1",  # changes nothing the plant sees
]
_STEP = st.one_of(
    st.tuples(st.just("ticks"), st.integers(0, 5)),
    st.tuples(st.just("ahead"), st.integers(0, 4)),
    st.tuples(st.just("line"), st.sampled_from(_ACTIONS)),
    st.tuples(st.just("push"), st.floats(-50.0, 50.0)),
    st.tuples(st.just("offset"), st.floats(-1e-4, 1e-4)),
)


def _twins(cfg) -> tuple[Emulator, Emulator]:
    emus = Emulator(cfg.machine, cfg.plant, realtime=False, seed=3), Emulator(
        cfg.machine, cfg.plant, realtime=False, seed=3)
    for e in emus:
        e.command("I3=2 I6=1")
        e.command(_ACTIONS[0])
        e.advance_ticks(1)  # the brakes release at the tick after #nO
    return emus


@settings(max_examples=40)
@given(st.lists(_STEP, min_size=1, max_size=30))
def test_stepping_ahead_changes_no_bit(cfg, steps):
    ahead, plain = _twins(cfg)
    for kind, arg in steps:
        if kind == "ahead":
            ahead.step_ahead(arg)  # only the first emulator ever steps ahead
            continue
        for e in (ahead, plain):
            if kind == "ticks":
                e.advance_ticks(arg)
            elif kind == "line":
                e.command(arg)
            elif kind == "push":
                e.push(1, arg)
            else:
                e.offset(4, arg)
        assert _plant_state(ahead) == _plant_state(plain)
    ahead.advance_ticks(3)
    plain.advance_ticks(3)
    assert _plant_state(ahead) == _plant_state(plain)


def test_the_ticks_take_the_steps_made_ahead(cfg):
    emu, ref = _twins(cfg)
    wired = emu.core.wired
    calls = []
    step = wired.sim.step
    wired.sim.step = lambda h, u: (calls.append(h), step(h, u))  # type: ignore[method-assign]
    emu.step_ahead(3)
    assert len(calls) == 3 and len(wired._ahead) == 3
    emu.advance_ticks(3)
    ref.advance_ticks(3)
    assert len(calls) == 3, "a tick integrated again what had been stepped ahead"
    assert not wired._ahead and _plant_state(emu) == _plant_state(ref)
    # New outputs from the host: the next ticks' inputs differ, so they integrate afresh.
    emu.step_ahead(2)
    for e in (emu, ref):
        e.command(_ACTIONS[1])
        e.advance_ticks(2)
    assert len(calls) == 7 and _plant_state(emu) == _plant_state(ref)


def test_nothing_is_stepped_ahead_in_closed_loop_or_with_every_brake_on(cfg):
    emu, _ = _twins(cfg)
    emu.command("#1J/")
    emu.step_ahead(2)
    assert not emu.core.wired._ahead  # the PID's output depends on the tick
    emu.command("^K")
    emu.step_ahead(2)
    assert not emu.core.wired._ahead  # a braked tick does not integrate at all


def test_a_failing_step_ahead_is_left_to_the_tick(cfg):
    emu, _ = _twins(cfg)
    wired = emu.core.wired
    before = _plant_state(emu)

    def broken(h, u):
        wired.sim.x = [float("nan")] * 12  # half-way through, then it fails
        raise FloatingPointError("diverged")

    step, wired.sim.step = wired.sim.step, broken
    emu.step_ahead(2)  # must not raise: a real-time server calls it between requests
    assert _plant_state(emu) == before and not wired._ahead
    wired.sim.step = step


def test_ticks_due_before_counts_the_clock_s_deadlines(cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    assert emu.ticks_due_before(time.monotonic() + 1.0) == 0  # no clock yet
    emu.start(thread=False)
    try:
        c = emu._clock
        assert c is not None
        period, done = c.period, c.done
        # Half-way between deadlines (at a deadline itself, rounding decides either way):
        # before t0 + (done + 2.5) periods fall the deadlines of ticks done+1 and done+2.
        assert emu.ticks_due_before(c.t0 + (done + 2.5) * period) == 2
        assert emu.ticks_due_before(c.t0 + (done + 3.5) * period) == 3
        assert emu.ticks_due_before(c.t0 + (done + 0.5) * period) == 0
    finally:
        emu.stop()


@pytest.mark.parametrize("ticks", [0, -1])
def test_no_ticks_ahead_is_a_no_op(cfg, ticks):
    emu, _ = _twins(cfg)
    emu.step_ahead(ticks)
    assert not emu.core.wired._ahead
