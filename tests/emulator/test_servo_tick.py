"""The servo tick's shortcuts against what they stand for (hil_sim.servo.WiredPlant): with
every brake on, holding the mechanism gives what integrating it and discarding the result
gives; the amplifier forces on floats are the numpy ones bit for bit."""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from hil_sim.emulator import Emulator, quiescent


def _pair(cfg):
    fast = Emulator(cfg.machine, cfg.plant, realtime=False, seed=5)
    ref = Emulator(cfg.machine, cfg.plant, realtime=False, seed=5)
    ref.core.wired.step = ref.core.wired._integrate  # the full step, every tick
    return fast, ref


def _plant_state(emu: Emulator) -> tuple:
    w = emu.core.wired
    motors = [(m.actual, m.velocity, m.output_pct) for m in emu.core.state.motors.values()]
    return (list(w.sim.x), w.sim.t, list(w.plant.t_in), w.encoders.position.tolist(),
            w.encoders.velocity.tolist(), motors, list(w.brake_at))


def test_a_braked_tick_equals_the_integrated_one(cfg):
    fast, ref = _pair(cfg)
    for emu in (fast, ref):
        emu.push(0, 500.0)  # a force on a braked joint changes nothing
    for lines, ticks in ((["I3=2"], 2000), (["#1O0 #4O3"], 300), (["#1K #4K"], 2000),
                         (["#2O-2"], 150), (["^K"], 3000)):  # fmt: skip
        for line in lines:
            assert fast.command(line) == ref.command(line)
        fast.advance_ticks(ticks)
        ref.advance_ticks(ticks)
        assert _plant_state(fast) == _plant_state(ref)
    assert fast.core.wired.sim.t > 0.0 and math.isinf(fast.core.wired.plant.t_in[0])


def test_quiescent_means_killed_and_nothing_running(emu):
    assert quiescent(emu.core)
    emu.command("#7J/")  # an unwired motor, still a servo loop
    assert not quiescent(emu.core)
    emu.command("#7K OPEN PLC 4 CLEAR")
    emu.command("P1=P1+1")
    emu.command("CLOSE")
    assert quiescent(emu.core)
    emu.command("ENABLE PLC 4")
    assert not quiescent(emu.core)


_CODE = st.integers(-32767, 32767)
_PCT = st.one_of(st.floats(-150.0, 150.0), _CODE.map(lambda c: c / 327.67),
                 _CODE.map(lambda c: (c + 0.5) / 327.67),  # halfway between two codes
                 st.sampled_from([0.0, -0.0, 100.0, -100.0, 1e-9, -1e-9]))


@pytest.fixture(scope="module")
def wired(cfg):
    return Emulator(cfg.machine, cfg.plant, realtime=False).core.wired


def _numpy_forces(amps, pct) -> list[float]:
    """The amplifier model written with numpy: limit, quantise (half to even), scale."""
    codes = np.round(np.clip(np.array(pct, dtype=float), -100.0, 100.0) * (amps.codes / 100.0))
    return (codes * (amps.output_scale / amps.codes)).tolist()


@given(st.lists(_PCT, min_size=6, max_size=6), st.lists(_PCT, min_size=6, max_size=6))
def test_forces_are_the_amplifier_model(wired, pct, other):
    want, want_other = _numpy_forces(wired.amps, pct), _numpy_forces(wired.amps, other)
    # Fresh, again (the kept last answer), after other outputs, again: the model bit for bit.
    answers = [wired.amps.forces(pct), wired.amps.forces(pct), wired.amps.forces(other),
               wired.amps.forces(pct), wired.amps.forces(pct)]
    for got, model in zip(answers, [want, want, want_other, want, want], strict=True):
        assert got == model and np.signbit(got).tolist() == np.signbit(model).tolist()


def test_a_kept_answer_is_not_shared(wired):
    first = wired.amps.forces([1.0] * 6)
    first[0] = 123.0  # a caller changing its list cannot change the next answer
    assert wired.amps.forces([1.0] * 6)[0] != 123.0


def test_forces_refuse_what_the_amplifiers_refuse(wired):
    for bad in (math.nan, math.inf):
        with pytest.raises(ValueError, match="non-finite"):
            wired.amps.tau_from_percent([0.0] * 5 + [bad])
        with pytest.raises(ValueError, match="non-finite"):
            wired.amps.forces([0.0] * 5 + [bad])



def test_the_kept_answer_keeps_the_sign_of_zero(wired):
    # -0.0 == 0.0, so a kept answer for +0.0 would be taken for -0.0 if compared by value.
    plus, minus = [0.0] * 5 + [1.0], [-0.0] * 5 + [1.0]
    assert not any(np.signbit(wired.amps.forces(plus)))
    assert np.signbit(wired.amps.forces(minus)).tolist() == [True] * 5 + [False]
