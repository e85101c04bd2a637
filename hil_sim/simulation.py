"""Stepping a plant in time with the input held constant over each step (zero-order hold)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hil_sim.integrators import METHODS, substeps


class PlantSim:
    """A plant's state advanced by a fixed-step method; ``step(h, tau)`` holds τ for h seconds.

    Works for ``hil_sim.plant.Plant`` (state items are floats; q, dq have shape (6,)) and for
    ``hil_sim.batch.BatchPlant`` (items are arrays of R runs; q, dq and τ have shape (R, 6)).
    ``method`` is a name in ``hil_sim.integrators.METHODS`` (rk4, midpoint). A step too long
    for the plant's stiffest friction mode (``plant.stiffness()``) is split into equal
    substeps, so that large κ stays stable at any caller's period.
    """

    def __init__(
        self, plant: Any, q0: Sequence, dq0: Sequence, t0: float = 0.0, method: str = "rk4"
    ) -> None:
        self.plant = plant
        self.t = float(t0)
        n = plant.n_joints
        self._batched = getattr(plant, "runs", None) is not None
        if self._batched:
            shape = (plant.runs, n)
            cols = np.hstack([np.broadcast_to(q0, shape), np.broadcast_to(dq0, shape)]).T
            self.x: list = [c.astype(float) for c in cols]
        else:
            self.x = [float(v) for v in (*q0, *dq0)]
        if len(self.x) != 2 * n:
            raise ValueError(f"q0 and dq0 need {n} values each")
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}")
        self._method = METHODS[method].step
        self.max_step = METHODS[method].max_step(plant.stiffness())

    @property
    def q(self) -> np.ndarray:
        """Joint positions, shape (6,) or (R, 6) (a copy)."""
        return np.array(self.x[: self.plant.n_joints]).T

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, shape (6,) or (R, 6) (a copy)."""
        return np.array(self.x[self.plant.n_joints :]).T

    def step(self, h: float, tau: Sequence) -> None:
        """Advance by h seconds with joint forces τ held constant."""
        u = list(np.asarray(tau, dtype=float).T) if self._batched else [float(v) for v in tau]
        plant, advance = self.plant, self._method
        n = substeps(h, self.max_step)
        dt = h / n

        def f(t: float, x: Sequence) -> list:
            return plant.derivative_list(t, x, u)

        for _ in range(n):
            t0, x0 = self.t, self.x
            t1 = t0 + dt
            x1 = advance(f, t0, x0, dt)
            event = plant.observe(t0, x0, t1, x1)
            if event is not None and t0 < event < t1:
                # A force switched on inside the step (the bath's entry slam): redo the step
                # split at that instant so that the integrator never straddles the jump.
                x1 = advance(f, event, advance(f, t0, x0, event - t0), t1 - event)
            self.x, self.t = x1, t1
