"""The servo tick's plain-float paths against the array formulas they replaced, bit for bit:
encoder counts and filtered velocity (hil_sim.drives.Encoders), the bath-entry check with its
remembered heights (hil_sim.plant.Plant.observe), and what the tick hands the motors."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from hil_sim.drives import Encoders
from hil_sim.emulator import Emulator
from hil_sim.plant import Plant, entry_time, point_z
from umac_ctrl.mechanism import inverse_kinematics


def _hex(values) -> list[str]:
    return [float(v).hex() for v in values]


def _array_counts(q, cpu: np.ndarray) -> np.ndarray:
    """The array formula: floor of q times the scale, as int64."""
    return np.floor(np.asarray(q, dtype=float) * cpu).astype(np.int64)


class _ArrayEncoders:
    """The filtered velocity on an int64 history array, as the encoders computed it."""

    def __init__(self, cpu: np.ndarray, window: int) -> None:
        self.cpu, self.hist, self.primed = cpu, np.zeros((window + 1, len(cpu)), np.int64), False

    def sample(self, q) -> tuple[np.ndarray, np.ndarray]:
        c = _array_counts(q, self.cpu)
        if not self.primed:
            self.hist[:], self.primed = c, True
        self.hist[:-1] = self.hist[1:]
        self.hist[-1] = c
        return c, (self.hist[-1] - self.hist[0]) / (len(self.hist) - 1)


# Joint positions: anywhere in a few metres / hundreds of radians, exact count boundaries
# (k / counts_per_unit, where rounding decides the floor), and signed zeros and tiny values.
_Q = st.one_of(
    st.floats(-5.0, 5.0), st.floats(-300.0, 300.0),
    st.integers(-2**34, 2**34).map(lambda k: k / 419430400.0),
    st.integers(-2**30, 2**30).map(lambda k: k / (2**22 / (2 * math.pi / 20))),
    st.sampled_from([0.0, -0.0, 5e-324, -5e-324, 1e-12, -1e-12]),
)
_POSE = st.lists(_Q, min_size=6, max_size=6)


@settings(max_examples=300, deadline=None)
@given(q=_POSE)
def test_counts_are_the_array_floor(cfg, q):
    enc = Encoders(cfg.machine, cfg.plant)
    want = _array_counts(q, enc.counts_per_unit)
    assert enc.count_list(q) == want.tolist()
    got = enc.counts(np.array(q))
    assert got.dtype == np.int64 and got.tolist() == want.tolist()


@settings(max_examples=150, deadline=None)
@given(window=st.integers(1, 5), poses=st.lists(_POSE, min_size=1, max_size=12))
def test_sampled_position_and_velocity_are_the_array_ones(cfg, window, poses):
    enc = Encoders(cfg.machine, cfg.plant, velocity_window=window)
    ref = _ArrayEncoders(enc.counts_per_unit, window)
    for q in poses:
        enc.sample(q)
        c, v = ref.sample(q)
        assert enc.position_list == c.tolist() and all(type(p) is int for p in enc.position_list)
        assert _hex(enc.velocity_list) == _hex(v)
        assert enc.position.dtype == np.int64 and enc.position.tolist() == c.tolist()
        assert _hex(enc.velocity) == _hex(v)


def _oracle_observe(plant: Plant, t_in: list, t0, x0, t1, x1):
    """Plant.observe without remembered heights: both sides' P heights from scratch."""
    new = None
    for side, (k, p) in enumerate(((0, plant.coeffs.left), (3, plant.coeffs.right))):
        if t_in[side] == math.inf:
            z0, z1 = point_z(p, x0[k], x0[k + 1]), point_z(p, x1[k], x1[k + 1])
            t = entry_time(plant.coeffs, t0, z0, t1, z1)
            if t is not None:
                t_in[side] = t
                new = t if new is None else min(new, t)
    return new


def _state(cfg, zl: float, zr: float, dx: float) -> list[float]:
    g = cfg.machine.geometry
    return [*inverse_kinematics(0.0725 + dx, zl, 0.0, g),
            *inverse_kinematics(0.0725 - dx, zr, 0.0, g), *[0.0] * 6]


# One step of a chain: both sides' P heights around the surface (z = −0.88), a sideways shift,
# and what becomes of the state before the next step: kept (the integrator's own list), copied
# into new float objects of the same values (a redone step), or one joint overwritten (a brake).
_STEP = st.tuples(st.floats(-0.95, -0.80), st.floats(-0.95, -0.80), st.floats(-0.01, 0.01),
                  st.sampled_from(["keep", "copy", "brake"]), st.integers(0, 5))


@settings(max_examples=150, deadline=None)
@given(start=st.tuples(st.floats(-0.90, -0.82), st.floats(-0.90, -0.82)),
       steps=st.lists(_STEP, min_size=1, max_size=15))
def test_observe_with_remembered_heights_is_the_direct_one(cfg, start, steps):
    plant = Plant(cfg.machine, cfg.plant)
    t_in = [math.inf, math.inf]
    x0, t0 = _state(cfg, *start, 0.0), 0.0
    for zl, zr, dx, then, joint in steps:
        x1, t1 = _state(cfg, zl, zr, dx), t0 + 1.0 / 2258.6
        want = _oracle_observe(plant, t_in, t0, x0, t1, x1)
        got = plant.observe(t0, x0, t1, x1)
        assert (got is None) == (want is None) and (got is None or got.hex() == want.hex())
        assert _hex(plant.t_in) == _hex(t_in)
        if then == "copy":
            x1 = [float.fromhex(v.hex()) for v in x1]
        elif then == "brake":
            x1[joint] = x0[joint]
        x0, t0 = x1, t1
    plant.reset()
    assert plant.t_in == [math.inf, math.inf]


_COMMAND = st.sampled_from(["#{n}J/", "#{n}J+", "#{n}J-", "#{n}J=", "#{n}K", "#{n}O{pct}",
                            "#{n}O-{pct}", "#{n}J^{counts}"])


@settings(max_examples=25, deadline=None)
@given(commands=st.lists(st.tuples(_COMMAND, st.integers(1, 6), st.integers(0, 60),
                                   st.integers(-20000, 20000), st.integers(1, 40)),
                         min_size=1, max_size=6))
def test_the_tick_hands_the_motors_the_array_counts_and_velocity(cfg, commands):
    """After every tick, each wired motor's actual position and velocity are the array
    formula's counts and window-2 velocity of the joint positions the tick ended with."""
    emu = Emulator(cfg.machine, cfg.plant, realtime=False)
    w = emu.core.wired
    ref = _ArrayEncoders(w.encoders.counts_per_unit, 2)
    ref.sample(w.sim.x[:6])
    for text, n, pct, counts, ticks in commands:
        emu.command(text.format(n=n, pct=pct, counts=counts))
        for _ in range(ticks):
            emu.advance_ticks(1)
            c, v = ref.sample(w.sim.x[:6])
            motors = [emu.core.state.motors[m] for m in w.motors]
            assert _hex(m.actual for m in motors) == _hex(c)
            assert _hex(m.velocity for m in motors) == _hex(v)
