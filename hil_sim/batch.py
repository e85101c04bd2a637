"""Many independent runs of the true plant stepped at once with numpy (Monte Carlo).

Every state item, input and varied coefficient is an array over R runs; the equations are the
very same side kernel, ``make_accel`` and ``coupling`` code as the single-run plant,
instantiated with numpy ufuncs. numpy's cost here is per call, not per element, so both sides
go through one kernel call on arrays of 2R (the left side's runs, then the right side's).
Per run the load varies by ±``load_spread`` (uniform), friction by a factor in
``friction_range`` (log-uniform, so ×0.5 and ×2 are equally likely) and the disturbance sines
get random phases — all drawn from one generator seeded once.
"""

from __future__ import annotations

import dataclasses
import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil_sim.disturbance import Disturbance
from hil_sim.plant import Coefficients, coefficients, coupling, friction_rate, make_accel
from umac_ctrl.mechanism import N_JOINTS, NominalModel, lower_intersection, side_terms_array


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


def _stack_field(left: Any, right: Any, runs: int) -> Any:
    if not isinstance(left, np.ndarray) and not isinstance(right, np.ndarray) and left == right:
        return left  # a constant stays a float: cheaper than an array in every operation
    return _pair(left, right, runs)


def stacked(c: Coefficients, runs: int) -> Coefficients:
    """``c`` for arrays of 2R: ``left`` holds both sides' parameters, run arrays are doubled."""
    side = type(c.left)(**{f.name: _stack_field(getattr(c.left, f.name), getattr(c.right, f.name),
                                               runs) for f in dataclasses.fields(c.left) if f.init})
    shared = {f.name: _stack_field(getattr(c, f.name), getattr(c, f.name), runs)
              for f in dataclasses.fields(c) if f.name not in ("left", "right")}
    return Coefficients(left=side, right=side, **shared)


def stacked_rhs(c: Coefficients, both: Coefficients, t: float, x: Sequence, tau: Sequence,
                t_in: Sequence, dist: Sequence) -> list:
    """ẋ of R runs (12 arrays of R) with both sides in one kernel call; ``both`` = stacked(c)."""
    runs = len(x[0])
    cols = [_pair(x[i], x[i + 3], runs) for i in (0, 1, 2, 6, 7, 8)]
    s = side_terms_array(both.left, *cols)
    pl = tuple(v[:runs] for v in s[9:13])
    pr = tuple(v[runs:] for v in s[9:13])
    fx, fz, torque = coupling(c, pl, pr, x[:6], x[6:])
    dq = cols[3:]
    a1, a2, a3 = _accel(
        both, both.left, s, dq,
        [_pair(tau[i], tau[i + 3], runs) for i in range(3)],
        [_pair(dist[i], dist[i + 3], runs) for i in range(3)],
        _pair(fx, -fx, runs), _pair(fz, -fz, runs), _pair(torque, -torque, runs),
        t, _pair(t_in[0], t_in[1], runs), 0,
    )
    return [*x[6:], a1[:runs], a2[:runs], a3[:runs], a1[runs:], a2[runs:], a3[runs:]]



class BatchPlant:
    """R runs of the true plant with per-run load, friction and disturbance phases.

    Same interface as ``hil_sim.plant.Plant`` (``derivative_list``, ``observe``, ``stiffness``)
    with arrays of shape (R,) in place of floats; step it with ``hil_sim.simulation.PlantSim``.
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
        rows: slice | None = None,
    ) -> None:
        if runs < 1:
            raise ValueError("runs must be at least 1")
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
        self.coeffs = coefficients(
            machine, plant, load_factor=self.load_factor, friction_factor=self.friction_factor
        )
        self.disturbance = Disturbance(
            plant.disturbance, self.kappa, self.rng, runs=runs
        ).select(rows)
        self.t_in = [np.full(self.runs, math.inf), np.full(self.runs, math.inf)]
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

    def nominal_model(self) -> NominalModel:
        """The controllers' model (the same for every run)."""
        return NominalModel(self.machine.geometry, self.machine.masses)

    def derivative_list(self, t: float, x: Sequence[np.ndarray], tau: Sequence) -> list:
        """ẋ as a list of 12 arrays of shape (R,)."""
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return stacked_rhs(self._coeffs, self._both, t, x, tau, self.t_in,
                               self.disturbance.values(t))

    def observe(self, t0: float, x0: Sequence, t1: float, x1: Sequence) -> float | None:
        """Record each run's bath entry time per side (first downward crossing).

        Returns the earliest new entry time of any run, or None (see ``Plant.observe``).
        """
        c, new = self.coeffs, None
        z0 = self._last_z if x0 is self._last_x else self._heights(x0)
        z1 = self._heights(x1)
        self._last_x, self._last_z = x1, z1  # the next step starts where this one ended
        with np.errstate(invalid="ignore"):
            for side, z_before, z_after in ((0, z0[: self.runs], z1[: self.runs]),
                                            (1, z0[self.runs :], z1[self.runs :])):
                hit = (np.isinf(self.t_in[side]) & (z_before >= c.surface_z)
                       & (z_after < c.surface_z))
                if hit.any():
                    frac = (z_before[hit] - c.surface_z) / (z_before[hit] - z_after[hit])
                    self.t_in[side][hit] = t0 + (t1 - t0) * frac
                    first = float(np.min(self.t_in[side][hit]))
                    new = first if new is None else min(new, first)
        return new

    def _heights(self, x: Sequence) -> np.ndarray:
        """z of P for both sides' runs (2R: left, then right)."""
        p, runs = self._both.left, self.runs
        with np.errstate(invalid="ignore"):
            return lower_intersection(_pair(x[0], x[3], runs), _pair(x[1], x[4], runs),
                                      p.link1, p.link2, p.spacing, np.sqrt)[1]

    def stiffness(self) -> float:
        """The fastest friction decay rate of the stiffest run, 1/s."""
        return friction_rate(self.coeffs)
