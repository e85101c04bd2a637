"""What every control law shares: input checks, the output stage τ = bias − M̂·v, terms, state.

A law subclasses :class:`Controller` and implements ``_law`` (per-joint v from the errors,
advancing its own state after using it) plus its state accessors. The hot path converts the
(n,) inputs to Python floats once, because per-joint scalar math is far cheaper than numpy
on arrays this small (the loop calls :meth:`Controller.step_floats` with the floats it
holds). Each law writes its per-joint formula once (see ``elementwise``) and
evaluates it three ways: per joint on floats (``_law``, the step), on arrays of many runs
(``batch_state`` / ``batch_law``, which :class:`~umac_ctrl.control.batch.BatchController`
uses for Monte Carlo), and on a whole recorded sequence of inputs at once, bit for bit as
the steps would (``_sequence_law``, for :meth:`Controller.sequence` and so for replay).

A model may offer ``mass_times(q, dq, v) -> (M̂·v, bias)`` on floats: the step then takes
both from one evaluation of the geometry; and ``batch_mass_times(q, dq, v, exact=...)`` on
arrays of shape (K, n), which ``sequence`` needs (with ``exact=True``, bit for bit what
``mass_times`` gives row by row).
"""

from __future__ import annotations

import math
from abc import ABC, abstractmethod
from collections.abc import Mapping
from dataclasses import dataclass, field
from operator import neg, sub
from typing import Any, ClassVar

import numpy as np

from umac_ctrl.control.gains import Param, resolve
from umac_ctrl.control.model import DynamicsModel


class NonFiniteInput(ValueError):
    """A controller input (q, q̇ or a reference) is NaN or infinite."""


TERM_NAMES = ("s", "w", "fhat", "a_eq", "wnorm")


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
        for name in TERM_NAMES:
            setattr(self, name, np.zeros(self.n))

    def clear(self) -> None:
        """Zero every term."""
        for arr in (self.s, self.w, self.fhat, self.a_eq, self.wnorm):
            arr.fill(0.0)


class Controller(ABC):
    """Base of the control laws; build them with :func:`umac_ctrl.control.make_controller`."""

    name: ClassVar[str]
    PARAMS: ClassVar[Mapping[str, Param]]
    #: Whether τ includes the model's bias (False only for IFTSTSMC with use_bias off, whose
    #: network replaces the model's drift); part of the interface BatchController uses.
    uses_bias: bool = True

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
        self._mass_times = getattr(model, "mass_times", None) or _via_mass(model)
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
        return np.array(self.step_floats(
            t, self._vec(q, "q").tolist(), self._vec(dq, "dq").tolist(),
            self._vec(q_ref, "q_ref").tolist(), self._vec(dq_ref, "dq_ref").tolist(),
            self._vec(ddq_ref, "ddq_ref").tolist()))

    def step_floats(self, t: float, q: list[float], dq: list[float], q_ref: list[float],
                    dq_ref: list[float], ddq_ref: list[float]) -> list[float]:
        """:meth:`step` on lists of n floats, τ_k as a list: the control loop's path, which
        holds its values as floats already. Raises NonFiniteInput as ``step`` does; the lists
        must have n values each (not checked here)."""
        e = list(map(sub, q, q_ref))
        de = list(map(sub, dq, dq_ref))
        # Any NaN/inf among the inputs makes this sum non-finite; only then look closer.
        if not math.isfinite(sum(e) + sum(de) + sum(ddq_ref)):
            _check_finite(q=np.array(q), dq=np.array(dq), q_ref=np.array(q_ref),
                          dq_ref=np.array(dq_ref), ddq_ref=np.array(ddq_ref))
        mv, bias = self._mass_times(q, dq, self._law(q, dq, e, de, ddq_ref))
        return list(map(sub, bias, mv)) if self.uses_bias else list(map(neg, mv))

    def sequence(self, q: np.ndarray, dq: np.ndarray, q_ref: np.ndarray, dq_ref: np.ndarray,
                 ddq_ref: np.ndarray) -> dict[str, np.ndarray] | None:
        """What K steps over recorded inputs (arrays of shape (K, n)) would return, at once.

        Starts from the current state and leaves it unchanged. Gives bit for bit the outputs
        of the K calls of :meth:`step`: ``"u"`` and the terms ``"s"``, ``"w"``, ``"fhat"``,
        ``"a_eq"``, ``"wnorm"``, each (K, n). None where there is no exact whole-sequence
        form (leakage or projection in the RBF update, a model without ``batch_mass_times``,
        non-finite inputs, no cycles at all): then step through.
        """
        batch_mass_times = getattr(self._model, "batch_mass_times", None)
        arrays = [np.asarray(a, dtype=float) for a in (q, dq, q_ref, dq_ref, ddq_ref)]
        shape = arrays[0].shape
        if (batch_mass_times is None or len(shape) != 2 or shape[0] == 0 or shape[1] != self.n
                or any(a.shape != shape or not np.isfinite(a).all() for a in arrays)):
            return None
        q, dq, q_ref, dq_ref, ddq_ref = arrays
        found = self._sequence_law(q, dq, q - q_ref, dq - dq_ref, ddq_ref)
        if found is None:
            return None
        v, terms = found
        mv, bias = batch_mass_times(q, dq, v, exact=True)
        zeros = np.zeros(shape)
        out = {name: terms.get(name, zeros) for name in TERM_NAMES}
        out["u"] = bias - mv if self.uses_bias else -mv
        return out

    def _vec(self, x: Any, name: str) -> np.ndarray:
        if type(x) is np.ndarray and x.shape == self._shape:
            return x
        arr = np.asarray(x, dtype=float)
        if arr.shape != self._shape:
            raise ValueError(f"{self.name}: {name} must have shape {self._shape}, got {arr.shape}")
        return arr

    @abstractmethod
    def _law(self, q: list[float], dq: list[float], e: list[float], de: list[float],
             ddq: list[float]) -> list[float]:
        """v per joint (τ = bias − M̂·v) from q, q̇, the errors e, ė and q̈_d, all floats.

        Uses the state as it was before the step, fills ``terms``, then advances the state.
        """

    def batch_state(self, runs: int) -> dict[str, Any]:
        """The initial state of ``runs`` copies of this law as arrays, with "cols": the
        per-joint constants tiled to (runs, n) (numpy broadcasts along a short last axis
        at several times the cost of same-shape operations)."""
        return {"cols": tuple(np.tile(c, (runs, 1)) for c in self._cols)}

    @abstractmethod
    def batch_law(self, state: dict[str, Any], q: np.ndarray, dq: np.ndarray, e: np.ndarray,
                  de: np.ndarray, ddq: np.ndarray) -> np.ndarray:
        """``_law`` for (runs, n) arrays: v of every run; advances ``state`` (no terms)."""

    @abstractmethod
    def _sequence_law(self, q: np.ndarray, dq: np.ndarray, e: np.ndarray, de: np.ndarray,
                      ddq: np.ndarray) -> tuple[np.ndarray, dict[str, np.ndarray]] | None:
        """``_law`` for K successive steps ((K, n) arrays) from the current state, bit for bit:
        (v, the law's terms by name), or None if there is no exact whole-sequence form."""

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


def _via_mass(model: DynamicsModel):
    """``mass_times`` of a model that has only the contract's mass(q) and bias(q, dq)."""

    def mass_times(q: list[float], dq: list[float], v: list[float]):
        qa, dqa = np.array(q), np.array(dq)
        return model.mass(qa).dot(v), model.bias(qa, dqa)

    return mass_times


def _check_finite(**arrays: np.ndarray) -> None:
    for name, arr in arrays.items():
        bad = np.flatnonzero(~np.isfinite(arr))
        if bad.size:
            i = int(bad[0])
            raise NonFiniteInput(f"non-finite controller input {name}[{i}] = {arr[i]}")
