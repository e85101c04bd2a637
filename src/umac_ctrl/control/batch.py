"""One control law stepped for many independent runs at once, on (runs, n) arrays (Monte Carlo).

The law's own per-joint formula runs on whole arrays (``Ops`` = ``ARRAY``), so the batch obeys
the very equations of the single-run controller; numpy's pow and exp may round the last bit
differently from libm's, so a batched run agrees with a single run to rounding, not bitwise.
The batch checks no inputs and publishes no terms: a run that goes non-finite just yields
non-finite outputs, which the caller tests for.
"""

from __future__ import annotations

from typing import Any, Protocol

import numpy as np

from umac_ctrl.control.base import Controller


class BatchDynamicsModel(Protocol):
    """A nominal model that evaluates many states at once."""

    def batch_mass_times(self, q: np.ndarray, dq: np.ndarray,
                         v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M̂(q)·v, bias(q, q̇)) per run, each (runs, n), for arrays of shape (runs, n)."""
        ...


class BatchController:
    """``runs`` copies of ``law`` (built by ``make_controller``), each with its own state.

    ``model`` evaluates the law's nominal model for all runs; ``step`` returns τ of shape
    (runs, n), as each copy's ``Controller.step`` would.
    """

    def __init__(self, law: Controller, runs: int, model: BatchDynamicsModel) -> None:
        if isinstance(runs, bool) or not isinstance(runs, int) or runs < 1:
            raise ValueError(f"runs must be a positive int, got {runs!r}")
        self.law = law
        self.runs = runs
        self._model = model
        self._state: dict[str, Any] = law.batch_state(runs)

    @property
    def name(self) -> str:
        """The law's name."""
        return self.law.name

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray,
             dq_ref: np.ndarray, ddq_ref: np.ndarray, terms: Any = None) -> np.ndarray:
        """τ_k of every run; q, q̇ of shape (runs, n), references (n,) or (runs, n).

        ``terms``, if given, are the model's kernel terms at (q, q̇), evaluated by the caller
        (``hil_sim.batch.BatchPlant.model_terms`` does so along with the plant's own); the
        model must then have ``terms_times(terms, v)``, as ``NominalModel`` has.
        """
        v = self.law.batch_law(self._state, q, dq, q - q_ref, dq - dq_ref, ddq_ref)
        mv, bias = (self._model.batch_mass_times(q, dq, v) if terms is None
                    else self._model.terms_times(terms, v))
        return bias - mv if self.law.uses_bias else -mv
