"""What every control law shares: input checks, the output stage τ = bias − M̂·v, terms, state.

A law subclasses :class:`Controller` and implements ``_law`` (per-joint v from the errors,
advancing its own state after using it) plus its state accessors. The hot path converts the
(n,) inputs to Python floats once, because per-joint scalar math is far cheaper than numpy
on arrays this small; numpy is used for the (n, n) product M̂·v only. Each law writes its
per-joint formula once (see ``elementwise``) and also steps it on arrays of many runs
(``_batch_state`` / ``_batch_law``), which :class:`~umac_ctrl.control.batch.BatchController`
uses for Monte Carlo.

A model may offer ``mass_bias(q, dq) -> (M̂, bias)``: the step then takes both from one
evaluation of the geometry instead of two.
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from typing import Any, ClassVar

import numpy as np

from umac_ctrl.control.gains import Param, resolve
from umac_ctrl.control.model import DynamicsModel


class NonFiniteInput(ValueError):
    """A controller input (q, q̇ or a reference) is NaN or infinite."""


@dataclass
class Terms:
    """The last step's internal terms, one value per joint, overwritten in place by each step.

    They are the values that produced the returned τ: s_k, w_k, f̂_k, a_eq,k and ‖Ŵ_k‖
    (state before the step's update). Terms a law does not have stay zero.
    """

    n: int
    s: np.ndarray = field(init=False)
    w: np.ndarray = field(init=False)
    fhat: np.ndarray = field(init=False)
    a_eq: np.ndarray = field(init=False)
    wnorm: np.ndarray = field(init=False)

    def __post_init__(self) -> None:
        for name in ("s", "w", "fhat", "a_eq", "wnorm"):
            setattr(self, name, np.zeros(self.n))

    def clear(self) -> None:
        """Zero every term."""
        for arr in (self.s, self.w, self.fhat, self.a_eq, self.wnorm):
            arr.fill(0.0)


class Controller(ABC):
    """Base of the control laws; build them with :func:`umac_ctrl.control.make_controller`."""

    name: ClassVar[str]
    PARAMS: ClassVar[Mapping[str, Param]]
    #: False only for IFTSTSMC without bias, whose network replaces the model's drift.
    _use_bias: bool = True

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        if not isinstance(n, int | np.integer) or isinstance(n, bool) or n < 1:
            raise ValueError(f"{self.name}: n_joints must be a positive int, got {n!r}")
        if isinstance(dt, bool) or not isinstance(dt, int | float | np.number) \
                or not math.isfinite(dt) or dt <= 0.0:
            raise ValueError(f"{self.name}: dt must be a finite number > 0, got {dt!r}")
        if not (callable(getattr(model, "mass", None)) and callable(getattr(model, "bias", None))):
            raise ValueError(f"{self.name}: model must have mass(q) and bias(q, dq)")
        self.n = int(n)
        self.dt = float(dt)
        self._model = model
        self._shape = (self.n,)
        self._g, self.gains = resolve(self.name, self.PARAMS, gains, self.n)
        self.terms = Terms(self.n)
        self._v = np.zeros(self.n)
        self._mass_bias = getattr(model, "mass_bias", None) or _separately(model)
        self._rows: list[tuple] = []
        self._cols: tuple[np.ndarray, ...] = ()

    def _set_rows(self, rows: list[tuple]) -> None:
        """The per-joint constants of the formula: one tuple per joint for the scalar path,
        and the same values as one (n,) array per constant for the batched one."""
        self._rows = rows
        self._cols = tuple(np.array(c) for c in zip(*rows, strict=True))

    def step(self, t: float, q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray,
             dq_ref: np.ndarray, ddq_ref: np.ndarray) -> np.ndarray:
        """One control period: τ_k (a new (n,) array, unsaturated) from the state before the step.

        Raises NonFiniteInput for NaN/inf in any input and ValueError for a wrong shape.
        """
        q, dq = self._vec(q, "q"), self._vec(dq, "dq")
        ql, dql = q.tolist(), dq.tolist()
        e = [a - b for a, b in zip(ql, self._vec(q_ref, "q_ref").tolist(), strict=True)]
        de = [a - b for a, b in zip(dql, self._vec(dq_ref, "dq_ref").tolist(), strict=True)]
        ddq = self._vec(ddq_ref, "ddq_ref").tolist()
        # Any NaN/inf among the inputs makes this sum non-finite; only then look closer.
        if not math.isfinite(sum(e) + sum(de) + sum(ddq)):
            _check_finite(q=q, dq=dq, q_ref=q_ref, dq_ref=dq_ref, ddq_ref=ddq_ref)
        self._v[:] = self._law(q, dq, e, de, ddq)
        mass, bias = self._mass_bias(q, dq)
        mv = mass.dot(self._v)
        if self._use_bias:
            return bias - mv
        np.negative(mv, out=mv)
        return mv

    def _vec(self, x: Any, name: str) -> np.ndarray:
        if type(x) is np.ndarray and x.shape == self._shape:
            return x
        arr = np.asarray(x, dtype=float)
        if arr.shape != self._shape:
            raise ValueError(f"{self.name}: {name} must have shape {self._shape}, got {arr.shape}")
        return arr

    @abstractmethod
    def _law(self, q: np.ndarray, dq: np.ndarray, e: list[float], de: list[float],
             ddq: list[float]) -> list[float]:
        """v per joint (τ = bias − M̂·v) from q, q̇ and the errors e, ė and q̈_d as floats.

        Uses the state as it was before the step, fills ``terms``, then advances the state.
        """

    def _batch_state(self, runs: int) -> dict[str, Any]:
        """The initial state of ``runs`` copies of this law as arrays (none if memoryless)."""
        return {}

    @abstractmethod
    def _batch_law(self, state: dict[str, Any], q: np.ndarray, dq: np.ndarray, e: np.ndarray,
                   de: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """``_law`` for (runs, n) arrays: v of every run; advances ``state`` (no terms)."""

    def reset(self) -> None:
        """Back to the initial state (w = 0, Ŵ = Ŵ₀) with zero terms."""
        self.terms.clear()

    def state(self) -> dict[str, np.ndarray]:
        """Copies of the internal state (empty for memoryless laws)."""
        return {}

    def load_state(self, snap: Mapping[str, np.ndarray]) -> None:
        """Restore a :meth:`state` snapshot; the following steps then repeat exactly."""
        self._expect_keys(snap, ())

    def _expect_keys(self, snap: Mapping[str, Any], keys: tuple[str, ...]) -> None:
        if set(snap) != set(keys):
            raise ValueError(f"{self.name}: state needs keys {sorted(keys)}, got {sorted(snap)}")

    def _state_array(self, snap: Mapping[str, Any], key: str, shape: tuple[int, ...]) -> np.ndarray:
        arr = np.array(snap[key], dtype=float)
        if arr.shape != shape or not np.isfinite(arr).all():
            raise ValueError(f"{self.name}: state {key!r} must be finite with shape {shape}, "
                             f"got shape {arr.shape}")
        return arr

    def __repr__(self) -> str:
        return f"<{type(self).__name__} {self.name} n={self.n} dt={self.dt}>"


def _separately(model: DynamicsModel):
    def mass_bias(q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return model.mass(q), model.bias(q, dq)

    return mass_bias


def _check_finite(**arrays: np.ndarray) -> None:
    for name, arr in arrays.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise NonFiniteInput(f"non-finite controller input {name}[{i}] = {arr[i]}")
