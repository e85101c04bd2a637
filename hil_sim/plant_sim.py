"""Stepping a plant in time with the input held constant over each step (zero-order hold)."""

from __future__ import annotations

from collections.abc import Sequence
from typing import Any

import numpy as np

from hil_sim.integrators import METHODS, substeps


class PlantSim:
    """A plant's state advanced by a fixed-step method; ``step(h, tau)`` holds τ for h seconds.

    Works for ``hil_sim.plant.Plant`` (q, dq have shape (6,)) and for
    ``hil_sim.batch.BatchPlant`` (q, dq and τ have shape (R, 6)); the plant decides how its
    state ``x``, a list of floats or arrays, is laid out (``initial_state``, ``positions``,
    ``velocities``, ``inputs``). ``method`` is a name in ``hil_sim.integrators.METHODS`` (rk4,
    midpoint). A step too long for the plant's stiffest friction mode (``plant.stiffness()``)
    is split into equal substeps, so that large κ stays stable at any caller's period.
    """

    def __init__(
        self, plant: Any, q0: Sequence, dq0: Sequence, t0: float = 0.0, method: str = "rk4"
    ) -> None:
        n = plant.n_joints
        if np.shape(q0)[-1:] != (n,) or np.shape(dq0)[-1:] != (n,):
            raise ValueError(f"q0 and dq0 need {n} values each")
        if method not in METHODS:
            raise ValueError(f"unknown method {method!r}, expected one of {', '.join(METHODS)}")
        self.plant = plant
        self.t = float(t0)
        self.x: list = plant.initial_state(q0, dq0)
        self._method = METHODS[method].step
        self.max_step = METHODS[method].max_step(plant.stiffness())

    @property
    def q(self) -> np.ndarray:
        """Joint positions, shape (6,) or (R, 6) (a copy)."""
        return self.plant.positions(self.x)

    @property
    def dq(self) -> np.ndarray:
        """Joint velocities, shape (6,) or (R, 6) (a copy)."""
        return self.plant.velocities(self.x)

    def step(self, h: float, tau: Sequence) -> None:
        """Advance by h seconds with joint forces τ held constant."""
        plant, advance = self.plant, self._method
        u = plant.inputs(tau)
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
