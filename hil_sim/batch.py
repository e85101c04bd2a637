"""Many independent runs of the true plant stepped at once with numpy (Monte Carlo).

Every state item, input and varied coefficient is an array over runs; the equations are the
very same side kernel, ``make_accel`` and ``coupling`` code as the single-run plant,
instantiated with numpy ufuncs. numpy's cost here is per call, not per element, so the state
is kept side-major — arrays of 2R, the left side's runs then the right side's — and each
equation evaluates both sides in one call.
Per run the load varies by ±``load_spread`` (uniform), friction by a factor in
``friction_range`` (log-uniform, so ×0.5 and ×2 are equally likely) and the disturbance sines
get random phases — all drawn from one generator seeded once. With ``asymmetry_spread`` S > 0
each run also gets sides of its own around ``plant.asymmetry`` (uniform, from a generator
derived from the same seed, so the draws above stay as they are): the left side's share of the
car body 1 + 2·offset/rod_length ± S (the right's is 2 minus it), each side's friction and
drive gain × (1 ± S), and each side's disturbance phase ± S·π.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil_sim.disturbance import Disturbance
from hil_sim.plant import (
    Coefficients,
    SideFactors,
    coefficients,
    coupling,
    friction_rate,
    make_accel,
    side_streams,
)
from umac_ctrl.mechanism import (
    N_JOINTS,
    NominalModel,
    SideParams,
    by_run,
    by_side,
    lower_intersection,
    side_terms_array,
)


def _sigmoid(u: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(u, -60.0, 60.0)))


def _decay(u: np.ndarray) -> np.ndarray:
    return np.where(u >= 0.0, np.exp(-np.maximum(u, 0.0)), 0.0)


_accel = make_accel(np.sqrt, np.tanh, _sigmoid, _decay)


def _pair(left: Any, right: Any, runs: int) -> np.ndarray:
    """[left runs, right runs] as one array of 2R (either may be a float)."""
    out = np.empty(2 * runs)
    out[:runs] = left
    out[runs:] = right
    return out


def _swap(x: np.ndarray, runs: int) -> np.ndarray:
    """A side-major array with its two halves exchanged: each run's other side."""
    return np.concatenate((x[runs:], x[:runs]))


def _stack_field(left: Any, right: Any, runs: int) -> Any:
    if not isinstance(left, np.ndarray) and not isinstance(right, np.ndarray) and left == right:
        return left  # a constant stays a float
    return _pair(left, right, runs)


def _stack_sides(first: Any, second: Any, runs: int) -> Any:
    """One side's parameters (``SideParams``, ``DriveTrain``) for arrays of 2·runs:
    ``first``'s runs, then ``second``'s."""
    return type(first)(**{f.name: _stack_field(getattr(first, f.name), getattr(second, f.name),
                                               runs) for f in dataclasses.fields(first) if f.init})


_PER_SIDE = ("left", "right", "left_drive", "right_drive")


def stacked(c: Coefficients, runs: int) -> Coefficients:
    """``c`` for arrays of 2R: ``left`` and ``left_drive`` hold both sides' parameters (as do
    ``right`` and ``right_drive``), run arrays are doubled."""
    side = _stack_sides(c.left, c.right, runs)
    drive = _stack_sides(c.left_drive, c.right_drive, runs)
    shared = {f.name: _stack_field(getattr(c, f.name), getattr(c, f.name), runs)
              for f in dataclasses.fields(c) if f.name not in _PER_SIDE}
    return Coefficients(left=side, right=side, left_drive=drive, right_drive=drive, **shared)


def stacked_rhs(both: Coefficients, t: float, x: Sequence, tau: Sequence, t_in: np.ndarray,
                dist: Sequence, s: Sequence | None = None) -> list:
    """ẋ of R runs in the side-major layout (6 arrays of 2R; see ``BatchPlant``).

    ``both`` = stacked(c); ``tau`` (from ``BatchPlant.inputs``) and ``dist`` are side-major
    too (3 arrays of 2R each);
    ``s`` is the side kernel's output at x if already known.
    """
    runs = len(x[0]) // 2
    p = both.left
    if s is None:
        s = side_terms_array(p, *x)
    point = s[9:13]
    th = (x[2] / p.ratio, x[5] / p.ratio)
    fx, fz, torque = coupling(both, point, [_swap(v, runs) for v in point], th,
                              [_swap(v, runs) for v in th])
    return [*x[3:], *_accel(both, p, both.left_drive, s, x[3:], tau, dist, fx, fz, torque, t,
                            t_in, 0)]


class BatchPlant:
    """R runs of the true plant with per-run load, friction and disturbance phases (and,
    with ``asymmetry_spread``, per-run differences between the sides).

    Same interface as ``hil_sim.plant.Plant`` (``derivative_list``, ``observe``, ``stiffness``,
    the state layout methods) with arrays of runs in place of floats; step it with
    ``hil_sim.plant_sim.PlantSim``. The state is side-major: six arrays of 2R, [q1, q2, φ,
    q̇1, q̇2, φ̇] of the left side's runs followed by the right side's, so that one array
    operation serves both sides (numpy's cost here is per call, not per element).
    A run whose state leaves the workspace turns NaN without disturbing the others.
    ``rows`` keeps only those of the ``runs`` drawn, with the very parameters they have in the
    whole batch (to split a study over processes).
    """

    n_joints = N_JOINTS

    def __init__(
        self,
        machine: Any,
        plant: Any,
        runs: int,
        seed: int | None = None,
        *,
        load_spread: float = 0.4,
        friction_range: tuple[float, float] = (0.5, 2.0),
        asymmetry_spread: float = 0.0,
        rows: slice | None = None,
    ) -> None:
        if runs < 1:
            raise ValueError("runs must be at least 1")
        if not 0.0 <= asymmetry_spread < 1.0:
            raise ValueError(f"asymmetry_spread must be in [0, 1), got {asymmetry_spread!r}")
        rows = slice(None) if rows is None else rows
        self.machine = machine
        self.runs = len(range(runs)[rows])
        if self.runs < 1:
            raise ValueError(f"rows {rows} select none of {runs} runs")
        self.seed = int(plant.seed if seed is None else seed)
        self.rng = np.random.default_rng(self.seed)
        self.kappa = float(plant.uncertainty_scale)
        # Every draw is made for all runs, so that a run's parameters do not depend on rows.
        self.load_factor = self.rng.uniform(1.0 - load_spread, 1.0 + load_spread, runs)[rows]
        lo, hi = (math.log(f) for f in friction_range)
        self.friction_factor = np.exp(self.rng.uniform(lo, hi, runs))[rows]
        streams = side_streams(self.seed)
        asym = plant.asymmetry
        phase: tuple[Any, Any] = asym.disturbance_phase
        self.sides = SideFactors.from_config(asym)
        if asymmetry_spread > 0.0:
            phase, self.sides = _drawn_sides(self.sides, phase, asymmetry_spread, streams[2],
                                             runs, rows)
        self.coeffs = coefficients(
            machine, plant, load_factor=self.load_factor, friction_factor=self.friction_factor,
            sides=self.sides,
        )
        self.disturbance = Disturbance(
            plant.disturbance, self.kappa, self.rng, runs=runs, side_phase=phase,
            side_rngs=streams[:2] if asym.noise_streams == "per_side" else None,
        ).select(rows)
        self.t_in = np.full(2 * self.runs, math.inf)  # bath entry per side and run
        self._last_x: Sequence | None = None
        self._last_z = np.empty(0)

    @property
    def coeffs(self) -> Coefficients:
        """The force-model coefficients, arrays over runs where they vary."""
        return self._coeffs

    @coeffs.setter
    def coeffs(self, c: Coefficients) -> None:
        self._coeffs = c
        self._both = stacked(c, self.runs)
        # What model_terms stacked and evaluated with the old coefficients is void.
        self._twin: tuple[SideParams, SideParams] | None = None  # (model's, stacked with ours)
        self._known: tuple[Sequence, tuple] | None = None  # (x, our kernel's output at x)

    def nominal_model(self) -> NominalModel:
        """The controllers' model (the same for every run)."""
        return NominalModel(self.machine.geometry, self.machine.masses)

    def model_terms(self, x: Sequence, params: SideParams) -> tuple:
        """The side kernel of a model with ``params`` at state x, side-major (2R per item).

        It is evaluated in the same array call as this plant's own kernel at x (numpy's cost
        here is per call, so twice the elements cost little more than once); the next
        derivative at this very x (the same list, unchanged in between: ``PlantSim`` makes a
        new list every step) takes the plant's half instead of evaluating it again. The
        stacked parameters are kept for as long as ``params`` is the same object.
        """
        if self._twin is None or self._twin[0] is not params:
            self._twin = (params, _stack_sides(self._both.left, params, 2 * self.runs))
        n = 2 * self.runs
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            s = side_terms_array(self._twin[1], *(np.concatenate((v, v)) for v in x))
        # Every item is an array: the load varies per run, so even M33 differs between halves.
        self._known = (x, tuple(v[:n] for v in s))
        return tuple(v[n:] for v in s)

    def initial_state(self, q0: Sequence, dq0: Sequence) -> list:
        """The state of every run at q0, q̇0 (each (6,) or (R, 6))."""
        shape = (self.runs, self.n_joints)
        q, dq = (by_side(np.broadcast_to(np.asarray(v, dtype=float), shape)) for v in (q0, dq0))
        return [row.copy() for row in (*q, *dq)]

    def positions(self, x: Sequence) -> np.ndarray:
        """q of every run, shape (R, 6)."""
        return by_run(x[:3], self.runs)

    def velocities(self, x: Sequence) -> np.ndarray:
        """q̇ of every run, shape (R, 6)."""
        return by_run(x[3:], self.runs)

    def inputs(self, tau: Any) -> list:
        """The forces the drives deliver for commanded τ of shape (R, 6) (the drive gain
        applied), in the side-major layout of ``derivative_list``."""
        return list(by_side(np.asarray(tau, dtype=float)) * self._both.left_drive.gain)

    def derivative_list(self, t: float, x: Sequence[np.ndarray], tau: Sequence) -> list:
        """ẋ as a list of 6 side-major arrays of 2R (``tau`` from :meth:`inputs`)."""
        runs = self.runs
        d = self.disturbance.values(t)
        dist = [_pair(d[i], d[i + 3], runs) for i in range(3)]
        known, self._known = self._known, None  # good for this one state, this once
        s = known[1] if known is not None and known[0] is x else None
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return stacked_rhs(self._both, t, x, tau, self.t_in, dist, s)

    def observe(self, t0: float, x0: Sequence, t1: float, x1: Sequence) -> float | None:
        """Record each run's bath entry time per side (first downward crossing).

        Returns the earliest new entry time of any run, or None (see ``Plant.observe``).
        """
        surface = self.coeffs.surface_z
        z0 = self._last_z if x0 is self._last_x else self._heights(x0)
        z1 = self._heights(x1)
        self._last_x, self._last_z = x1, z1  # the next step starts where this one ended
        with np.errstate(invalid="ignore"):
            hit = np.isinf(self.t_in) & (z0 >= surface) & (z1 < surface)
            if not hit.any():
                return None
            frac = (z0[hit] - surface) / (z0[hit] - z1[hit])
            self.t_in[hit] = t0 + (t1 - t0) * frac
            return float(np.min(self.t_in[hit]))

    def _heights(self, x: Sequence) -> np.ndarray:
        """z of P for both sides' runs (2R: left, then right)."""
        p = self._both.left
        with np.errstate(invalid="ignore"):
            return lower_intersection(x[0], x[1], p.link1, p.link2, p.spacing, np.sqrt)[1]

    def stiffness(self) -> float:
        """The fastest friction decay rate of the stiffest run, 1/s."""
        return friction_rate(self.coeffs)


def _drawn_sides(base: SideFactors, phase: tuple[Any, Any], spread: float,
                 rng: np.random.Generator, runs: int, rows: slice
                 ) -> tuple[tuple[np.ndarray, np.ndarray], SideFactors]:
    """Per-run side phases (all ``runs``: the disturbance selects ``rows`` itself) and side
    factors (of ``rows``) drawn ±``spread`` around ``base`` and ``phase``."""
    u = spread * rng.uniform(-1.0, 1.0, (7, runs))
    shift = base.load_share[0] - 1.0 + u[0][rows]
    if not np.all(np.abs(shift) < 1.0):
        raise ValueError("asymmetry_spread moves the whole car body onto one side in some runs; "
                         "lower it or plant.asymmetry.com_offset")
    (fl, fr), (gl, gr) = base.friction, base.gain
    sides = SideFactors(
        load_share=(1.0 + shift, 1.0 - shift),
        friction=(fl * (1.0 + u[1][rows]), fr * (1.0 + u[2][rows])),
        gain=(gl * (1.0 + u[3][rows]), gr * (1.0 + u[4][rows])),
    )
    return (phase[0] + math.pi * u[5], phase[1] + math.pi * u[6]), sides
