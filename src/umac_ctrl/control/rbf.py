"""Gaussian RBF networks, one per joint, evaluated for all joints at once.

numpy pays here (unlike the per-joint sliding-mode math): the n×m layer is a handful of
whole-array operations on preallocated buffers instead of n·m scalar exponentials. The same
code serves a batch of independent runs (inputs (runs, n)) and a recorded sequence of states.
The layer is stored centre-major, (m, …, n): broadcasting along a short last axis costs numpy
several times what whole contiguous arrays do, and the sum over centres is then a sum of
m whole arrays in order, the same for one state, a batch or a sequence.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np


def default_centres(m: int = 5) -> np.ndarray:
    """(m, 2) centres (ξ, ξ) with ξ evenly spaced on [−1, 1]."""
    xi = np.linspace(-1.0, 1.0, m)
    return np.column_stack([xi, xi])


def _add_rows(terms: np.ndarray) -> np.ndarray:
    """Σ_j terms[j] for rows of more than one element: numpy's inner loop then runs along
    the row, so the rows are added whole, in order j = 0, 1, …"""
    return np.add.reduce(terms, axis=0)


def _add_in_order(terms: np.ndarray) -> np.ndarray:
    """Σ_j terms[j] in order j = 0, 1, … for rows of one element, where np.add.reduce would
    make the centre axis its inner loop and sum it pairwise from eight centres on."""
    total = terms[0].copy()
    for row in terms[1:]:
        total += row
    return total


class RbfNetworks:
    """h_ij = exp(−‖z_i − c_j‖² / (2b²)), z_i = [(q_i − q̄_i)/Δq_i, q̇_i/v̄_i]; f̂_i = Ŵ_iᵀh_i.

    ``w0`` has shape (n, m) for one run; :meth:`for_runs` gives the same networks for a batch.
    ``weights`` shows Ŵ as (…, n, m) (a writable view of the centre-major store).
    """

    def __init__(self, centres: np.ndarray, width: np.ndarray, q_center: np.ndarray,
                 q_span: np.ndarray, v_span: np.ndarray, w0: np.ndarray) -> None:
        self._spec = (centres, width, q_center, q_span, v_span)
        self._w0 = np.moveaxis(w0, -1, 0).copy()  # (m, …, n), never a view of the caller's
        self._w = self._w0.copy()
        self._allocate(self._w.shape)

    def for_runs(self, runs: int) -> RbfNetworks:
        """Networks for ``runs`` independent runs, each starting from this one's Ŵ₀."""
        w0 = np.moveaxis(self._w0, 0, -1)
        return RbfNetworks(*self._spec, np.broadcast_to(w0, (runs, *w0.shape)))

    @property
    def weights(self) -> np.ndarray:
        """Ŵ of shape (…, n, m): a view, so assigning into it sets the weights."""
        return np.moveaxis(self._w, 0, -1)

    def _allocate(self, shape: tuple[int, ...]) -> None:
        """The work buffers and tiled constants for a centre-major layer of ``shape``."""
        centres, width, q_center, q_span, v_span = self._spec
        m, lead = shape[0], shape[1:]
        column = (m,) + (1,) * (len(lead))
        self._c0 = centres[:, 0].reshape(column)
        self._c1 = centres[:, 1].reshape(column)
        # Tiled to full shape: same-shape ufuncs cost a fraction of broadcasting ones here.
        self._neg_two_b2 = np.ascontiguousarray(np.broadcast_to(-2.0 * width * width, shape))
        self._q_center, self._q_span, self._v_span = (
            np.ascontiguousarray(np.broadcast_to(v, lead)) for v in (q_center, q_span, v_span))
        self.h = np.zeros(shape)
        # The sum over centres must be in order for a step to match a sequence bit for bit.
        self._sum_centres = _add_rows if math.prod(lead) > 1 else _add_in_order
        self._z0, self._z1 = np.zeros(lead), np.zeros(lead)
        self._d = np.zeros(shape)
        self._tmp = np.zeros(shape)

    def activate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Fill ``h`` for the state (q, q̇) and return f̂ per joint (a new array)."""
        z0, z1, d, tmp, h = self._z0, self._z1, self._d, self._tmp, self.h
        np.subtract(q, self._q_center, out=z0)
        np.divide(z0, self._q_span, out=z0)
        np.divide(dq, self._v_span, out=z1)
        np.subtract(z0, self._c0, out=d)
        np.multiply(d, d, out=d)
        np.subtract(z1, self._c1, out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        np.add(d, tmp, out=d)
        np.divide(d, self._neg_two_b2, out=d)
        np.exp(d, out=h)
        np.multiply(self._w, h, out=tmp)
        return self._sum_centres(tmp)

    def sequence(self, q: np.ndarray, dq: np.ndarray, coef: np.ndarray,
                 w_max: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """f̂ and ‖Ŵ‖ (each (K, n)) at each of K successive activate/adapt steps without
        leakage, bit for bit as those steps give them; the weights stay as they are.

        ``coef`` (K, n) holds each step's coefficients. None if a step's projection would act.
        """
        run = copy.copy(self)
        m, n = self._w.shape
        run._allocate((m, len(q), n))
        run._w = np.zeros((m, len(q), n))  # activate multiplies by it: no garbage, no NaN
        run.activate(q, dq)  # fills run.h, the very ufunc sequence of each step
        # Ŵ before each step: Ŵ₀, then the running sum of the steps' increments, in order.
        run._w[:, 0] = self._w
        np.multiply(run.h[:, :-1], coef[:-1], out=run._w[:, 1:])
        np.add.accumulate(run._w, axis=1, out=run._w)
        # Sums over the centres, row after row, as the steps take them.
        fhat = run._sum_centres(run._w * run.h)
        norms = np.sqrt(run._sum_centres(run._w * run._w))
        if (norms[1:] > w_max).any():
            return None
        return fhat, norms

    def norms(self) -> np.ndarray:
        """‖Ŵ_i‖ per joint (a new array)."""
        return np.sqrt(self._sum_centres(self._w * self._w))

    def adapt(self, coef: Any, leak: np.ndarray | None, w_max: np.ndarray) -> np.ndarray:
        """Forward-Euler update with the ``h`` of the last :meth:`activate`, then projection.

        Ŵ_i ← Ŵ_i + coef_i·h_i − leak_i·Ŵ_i, where the caller has folded dt into both:
        coef_i = dt·(rate·s_i term), leak_i = dt·σ·γ (None when there is no leakage). If
        ‖Ŵ_i‖ > W_max,i, Ŵ_i is scaled back onto the sphere. Returns the new ‖Ŵ_i‖.
        """
        step = self._tmp
        np.multiply(self.h, coef, out=step)
        if leak is not None:
            step -= leak * self._w
        self._w += step
        norms = self.norms()
        over = norms > w_max
        if over.any():
            scale = np.where(over, w_max / np.where(over, norms, 1.0), 1.0)
            self._w *= scale
            norms = np.where(over, w_max, norms)
        return norms

    def reset(self) -> None:
        """Ŵ = Ŵ₀."""
        self._w[:] = self._w0
