"""Many independent runs of the true plant stepped at once with numpy (Monte Carlo).

Every state item, input and varied coefficient is an array over R runs; the equations are the
very same ``make_side_kernel`` / ``make_rhs`` code as the single-run plant, instantiated with
numpy ufuncs. Per run the load varies by ±``load_spread`` (uniform), friction by a factor in
``friction_range`` (log-uniform, so ×0.5 and ×2 are equally likely) and the disturbance sines
get random phases — all drawn from one generator seeded once.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from hil_sim.disturbance import Disturbance
from hil_sim.plant import coefficients, friction_rate, make_rhs
from umac_ctrl.mechanism import N_JOINTS, NominalModel, lower_intersection, make_side_kernel


def _sigmoid(u: np.ndarray) -> np.ndarray:
    return 1.0 / (1.0 + np.exp(-np.clip(u, -60.0, 60.0)))


def _decay(u: np.ndarray) -> np.ndarray:
    return np.where(u >= 0.0, np.exp(-np.maximum(u, 0.0)), 0.0)


_rhs = make_rhs(make_side_kernel(np.sqrt, np.sin, np.cos), np.sqrt, np.tanh, _sigmoid, _decay)


class BatchPlant:
    """R runs of the true plant with per-run load, friction and disturbance phases.

    Same interface as ``hil_sim.plant.Plant`` (``derivative_list``, ``observe``, ``stiffness``)
    with arrays of shape (R,) in place of floats; step it with ``hil_sim.simulation.PlantSim``.
    A run whose state leaves the workspace turns NaN without disturbing the others.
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
    ) -> None:
        if runs < 1:
            raise ValueError("runs must be at least 1")
        self.machine = machine
        self.runs = int(runs)
        self.seed = int(plant.seed if seed is None else seed)
        self.rng = np.random.default_rng(self.seed)
        self.kappa = float(plant.uncertainty_scale)
        self.load_factor = self.rng.uniform(1.0 - load_spread, 1.0 + load_spread, runs)
        lo, hi = (math.log(f) for f in friction_range)
        self.friction_factor = np.exp(self.rng.uniform(lo, hi, runs))
        self.coeffs = coefficients(
            machine, plant, load_factor=self.load_factor, friction_factor=self.friction_factor
        )
        self.disturbance = Disturbance(plant.disturbance, self.kappa, self.rng, runs=runs)
        self.t_in = [np.full(runs, math.inf), np.full(runs, math.inf)]

    def nominal_model(self) -> NominalModel:
        """The controllers' model (the same for every run)."""
        return NominalModel(self.machine.geometry, self.machine.masses)

    def derivative_list(self, t: float, x: Sequence[np.ndarray], tau: Sequence) -> list:
        """ẋ as a list of 12 arrays of shape (R,)."""
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            return _rhs(self.coeffs, t, x, tau, self.t_in, self.disturbance.values(t))

    def observe(self, t0: float, x0: Sequence, t1: float, x1: Sequence) -> float | None:
        """Record each run's bath entry time per side (first downward crossing).

        Returns the earliest new entry time of any run, or None (see ``Plant.observe``).
        """
        c, new = self.coeffs, None
        with np.errstate(invalid="ignore"):
            for side, (k, p) in enumerate(((0, c.left), (3, c.right))):
                z0 = lower_intersection(x0[k], x0[k + 1], p.link1, p.link2, p.spacing, np.sqrt)[1]
                z1 = lower_intersection(x1[k], x1[k + 1], p.link1, p.link2, p.spacing, np.sqrt)[1]
                hit = np.isinf(self.t_in[side]) & (z0 >= c.surface_z) & (z1 < c.surface_z)
                if hit.any():
                    frac = (z0[hit] - c.surface_z) / (z0[hit] - z1[hit])
                    self.t_in[side][hit] = t0 + (t1 - t0) * frac
                    first = float(np.min(self.t_in[side][hit]))
                    new = first if new is None else min(new, first)
        return new

    def stiffness(self) -> float:
        """The fastest friction decay rate of the stiffest run, 1/s."""
        return friction_rate(self.coeffs)
