"""Motion programs of one coordinate system: segments in axis units, sampled every servo tick.

Supported (enough for PVT and LINEAR downloads): ``LINEAR``, ``RAPID``, ``PVT{ms}``
(``SPLINE`` is run as PVT with the velocities left at zero), ``INC``/``ABS``, ``TA``, ``TS``,
``TM``, ``F``, ``DWELL``/``DELAY``, axis moves ``X{pos}`` and PVT moves ``X{pos}:{vel}``.

Simplifications, on purpose: a LINEAR move starts and ends at rest (trapezoid with TA ramps,
no blending into the next move; TS is accepted and ignored); RAPID is a LINEAR move at Ixx16;
a PVT segment is the cubic Hermite of its end positions and velocities, like the PMAC's.
Velocities are in axis units per Isx90 ms (default 1000: per second). Time runs with the
coordinate system's feed override (``%``); a hold (``H``) stops it.
"""

from __future__ import annotations

from collections.abc import Generator
from dataclasses import dataclass
from typing import Any

from hil_sim.plc import AXES, Program
from hil_sim.state import ControllerState, CoordSystem

# Most statements a program may run in one servo cycle without reaching a move: a program
# that loops without moving is paused there (a PMAC would time out similarly).
MAX_FETCH_PER_TICK = 64


@dataclass
class Segment:
    """One move or dwell: per-axis cubic p(τ) = a + bτ + cτ² + dτ³ over ``duration`` ms."""

    duration: float
    coeffs: dict[str, tuple[float, float, float, float]]
    trapezoid: tuple[float, float] | None = None  # (ramp ms, total ms) for LINEAR moves

    def sample(self, axis: str, t: float) -> tuple[float, float, float]:
        """Position, velocity (/ms) and acceleration (/ms²) of ``axis`` at ``t`` ms."""
        a, b, c, d = self.coeffs[axis]
        if self.trapezoid is not None:
            # Linear moves: p = a + b·s(t) with s the normalised trapezoid 0 → 1.
            s, ds, dds = _trapezoid(t, *self.trapezoid)
            return a + b * s, b * ds, b * dds
        return a + t * (b + t * (c + t * d)), b + t * (2 * c + 3 * d * t), 2 * c + 6 * d * t


def _trapezoid(t: float, ramp: float, total: float) -> tuple[float, float, float]:
    vmax = 1.0 / (total - ramp)
    acc = vmax / ramp
    if t <= 0.0:
        return 0.0, 0.0, 0.0
    if t < ramp:
        return 0.5 * acc * t * t, acc * t, acc
    if t < total - ramp:
        return 0.5 * vmax * ramp + vmax * (t - ramp), vmax, 0.0
    if t < total:
        r = total - t
        return 1.0 - 0.5 * acc * r * r, acc * r, -acc
    return 1.0, 0.0, 0.0


class ProgramRunner:
    """Runs a compiled motion program on coordinate system ``cs``."""

    def __init__(self, program: Program, cs: CoordSystem, state: ControllerState, env: Any) -> None:
        self.cs = cs
        self.state = state
        self.mode = "LINEAR"
        self.pvt_ms = 0.0
        self.inc = dict.fromkeys(AXES, False)
        self.params = {
            "TA": state.ivar(5000 + 100 * cs.n + 87),
            "TS": state.ivar(5000 + 100 * cs.n + 88),
            "F": state.ivar(5000 + 100 * cs.n + 89),
            "TM": 0.0,
        }
        self.timed = False  # True after TM, False after F: the last one given wins
        self.pos: dict[str, float] = {}
        self.vel: dict[str, float] = {}
        for motor, ad in cs.axes.items():
            m = state.motors[motor]
            self.pos.setdefault(ad.axis, (m.cmd_pos - ad.offset) / ad.scale)
            self.vel.setdefault(ad.axis, 0.0)
        env.MODE, env.INCABS, env.PARAM = self._mode, self._incabs, self._param
        env.MOVE, env.DWELL = self._move, self._dwell
        self.gen: Generator[Any, None, None] | None = program.bind(env)()
        self.segment: Segment | None = None
        self.t = 0.0  # ms into the current segment
        self.quit = False

    # -- statements the compiled program calls
    def _mode(self, name: str, arg: float) -> None:
        self.mode = name
        if name == "PVT":
            self.pvt_ms = float(arg)

    def _incabs(self, inc: bool, axes: str) -> None:
        for a in axes:
            self.inc[a] = inc

    def _param(self, name: str, value: float) -> None:
        self.params[name] = float(value)
        if name in ("TM", "F"):
            self.timed = name == "TM"

    def _move(self, targets: dict[str, float], vels: dict[str, float]) -> Segment:
        ends = {}
        for axis, v in targets.items():
            start = self.pos.get(axis, 0.0)
            ends[axis] = start + v if self.inc[axis] else float(v)
        if self.mode == "PVT":
            return self._pvt(ends, vels)
        return self._linear(ends)

    def _pvt(self, ends: dict[str, float], vels: dict[str, float]) -> Segment:
        T = self.pvt_ms
        if T <= 0.0:
            raise ValueError("PVT segment time must be positive")
        per_ms = 1.0 / self.state.ivar(5000 + 100 * self.cs.n + 90)
        coeffs = {}
        for axis, p0 in self.pos.items():
            p1 = ends.get(axis, p0)
            v0 = self.vel.get(axis, 0.0)
            v1 = vels.get(axis, 0.0) * per_ms
            c = (3 * (p1 - p0) / T - 2 * v0 - v1) / T
            d = (2 * (p0 - p1) / T + v0 + v1) / (T * T)
            coeffs[axis] = (p0, v0, c, d)
            self.pos[axis], self.vel[axis] = p1, v1
        return Segment(T, coeffs)

    def _linear(self, ends: dict[str, float]) -> Segment:
        dist = max((abs(ends.get(a, p) - p) for a, p in self.pos.items()), default=0.0)
        if self.mode == "RAPID":
            speed = min(
                (self.state.ivar(100 * m + 16) / abs(ad.scale) for m, ad in self.cs.axes.items()),
                default=1.0,
            )
            move_ms = dist / speed if speed > 0 else 0.0
        elif self.timed:
            move_ms = self.params["TM"]
        else:
            feed = self.params["F"] / self.state.ivar(5000 + 100 * self.cs.n + 90)
            move_ms = dist / feed if feed > 0 else 0.0
        ramp = max(self.params["TA"], 1.0)
        total = max(move_ms, ramp) + ramp
        coeffs = {a: (p, ends.get(a, p) - p, 0.0, 0.0) for a, p in self.pos.items()}
        for a in self.pos:
            self.pos[a] = ends.get(a, self.pos[a])
            self.vel[a] = 0.0
        return Segment(total, coeffs, (ramp, total))

    def _dwell(self, ms: float) -> Segment:
        for a in self.vel:
            self.vel[a] = 0.0
        return Segment(max(float(ms), 0.0), {a: (p, 0.0, 0.0, 0.0) for a, p in self.pos.items()})

    # -- the servo side
    def tick(self, dt_ms: float) -> bool:
        """Advance by one servo cycle and set the motors' commands; False when finished."""
        cs = self.cs
        self.t += 0.0 if cs.held else dt_ms * cs.feed_pct / 100.0
        fetched = 0
        while self.segment is None or self.t >= self.segment.duration:
            if self.segment is not None:
                self.t -= self.segment.duration
                self._apply(self.segment, self.segment.duration, dt_ms)
                self.segment = None
            if self.gen is None or self.quit or fetched >= MAX_FETCH_PER_TICK:
                break
            fetched += 1
            try:
                seg = next(self.gen)
            except StopIteration:
                self.gen = None
                break
            if seg is None:  # ENDWHILE without a move: continue next cycle
                self.t = 0.0
                break
            self.segment = seg
        if self.segment is None:
            self.t = 0.0
            return self.gen is not None and not self.quit
        self._apply(self.segment, self.t, dt_ms)
        return True

    def _apply(self, seg: Segment, t: float, dt_ms: float) -> None:
        for motor, ad in self.cs.axes.items():
            if ad.axis not in seg.coeffs:
                continue
            p, v, a = seg.sample(ad.axis, t)
            m = self.state.motors[motor]
            m.cmd_pos = ad.scale * p + ad.offset
            m.cmd_vel = ad.scale * v * dt_ms
            m.cmd_acc = ad.scale * a * dt_ms * dt_ms

    def stop(self) -> None:
        """Abort: the motors hold their present commanded positions."""
        self.gen = None
        self.segment = None
        for motor in self.cs.axes:
            m = self.state.motors[motor]
            m.cmd_vel = m.cmd_acc = 0.0
