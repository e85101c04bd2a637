"""The nominal-model interface the controllers use, and the identity model for tests."""

from __future__ import annotations

from typing import Protocol

import numpy as np


class DynamicsModel(Protocol):
    """Nominal rigid-body model: M̂(q) and bias(q, q̇) = Ĉ(q, q̇)q̇ + Ĝ(q)."""

    def mass(self, q: np.ndarray) -> np.ndarray:
        """The (n, n) inertia matrix M̂(q)."""
        ...

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """The (n,) bias vector Ĉ(q, q̇)q̇ + Ĝ(q)."""
        ...


class IdentityModel:
    """M̂ = I, bias = 0: with it τ = −v, i.e. the plant is a unit double integrator per joint."""

    def __init__(self, n: int) -> None:
        if not isinstance(n, int) or isinstance(n, bool) or n < 1:
            raise ValueError(f"IdentityModel: n must be a positive int, got {n!r}")
        self.n = n
        # Shared read-only arrays: callers may not write into what a model returns.
        self._mass = np.eye(n)
        self._mass.setflags(write=False)
        self._bias = np.zeros(n)
        self._bias.setflags(write=False)

    def mass(self, q: np.ndarray) -> np.ndarray:
        """The identity matrix (read-only)."""
        return self._mass

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Zeros (read-only)."""
        return self._bias

    def mass_times(self, q: list[float], dq: list[float],
                   v: list[float]) -> tuple[list[float], np.ndarray]:
        """(v, zeros): M̂·v and the bias on the step's path."""
        return v, self._bias

    def batch_mass_times(self, q: np.ndarray, dq: np.ndarray, v: np.ndarray,
                         exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(v, zeros) for arrays of many states (exact in any case)."""
        return v, np.zeros_like(v)
