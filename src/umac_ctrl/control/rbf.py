"""Gaussian RBF networks, one per joint, evaluated for all joints at once.

numpy pays here (unlike the per-joint sliding-mode math): the n×m layer is a handful of
whole-array operations on preallocated buffers instead of n·m scalar exponentials. The same
code serves a batch of independent runs: weights of shape (runs, n, m), inputs (runs, n).
"""

from __future__ import annotations

import copy
from typing import Any

import numpy as np


def default_centres(m: int = 5) -> np.ndarray:
    """(m, 2) centres (ξ, ξ) with ξ evenly spaced on [−1, 1]."""
    xi = np.linspace(-1.0, 1.0, m)
    return np.column_stack([xi, xi])


class RbfNetworks:
    """h_ij = exp(−‖z_i − c_j‖² / (2b²)), z_i = [(q_i − q̄_i)/Δq_i, q̇_i/v̄_i]; f̂_i = Ŵ_iᵀh_i.

    ``w0`` has shape (n, m) for one run, or (runs, n, m) for a batch.
    """

    def __init__(self, centres: np.ndarray, width: np.ndarray, q_center: np.ndarray,
                 q_span: np.ndarray, v_span: np.ndarray, w0: np.ndarray) -> None:
        m = w0.shape[-1]
        self._c0 = np.ascontiguousarray(centres[:, 0])
        self._c1 = np.ascontiguousarray(centres[:, 1])
        # Pre-tiled to (n, m): same-shape ufuncs cost about half of broadcasting ones here.
        self._neg_two_b2 = np.repeat((-2.0 * width * width)[:, None], m, axis=1)
        self._ones = np.ones(m)
        self._q_center, self._q_span, self._v_span = q_center, q_span, v_span
        self.w0 = w0.copy()
        self.weights = w0.copy()
        self._allocate(w0.shape)

    def _allocate(self, shape: tuple[int, ...]) -> None:
        """The work buffers for weights of ``shape``."""
        self.h = np.zeros(shape)
        self._z0, self._z1 = np.zeros(shape[:-1]), np.zeros(shape[:-1])
        self._z0_col, self._z1_col = self._z0[..., None], self._z1[..., None]  # broadcast views
        self._d = np.zeros(shape)
        self._tmp = np.zeros(shape)
        self._coef = np.zeros((*shape[:-1], 1))

    def activate(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Fill ``h`` for the state (q, q̇) and return f̂ per joint (a new array)."""
        z0, z1, d, tmp, h = self._z0, self._z1, self._d, self._tmp, self.h
        np.subtract(q, self._q_center, out=z0)
        np.divide(z0, self._q_span, out=z0)
        np.divide(dq, self._v_span, out=z1)
        np.subtract(self._z0_col, self._c0, out=d)
        np.multiply(d, d, out=d)
        np.subtract(self._z1_col, self._c1, out=tmp)
        np.multiply(tmp, tmp, out=tmp)
        np.add(d, tmp, out=d)
        np.divide(d, self._neg_two_b2, out=d)
        np.exp(d, out=h)
        np.multiply(self.weights, h, out=tmp)
        return tmp.dot(self._ones)

    def sequence(self, q: np.ndarray, dq: np.ndarray, coef: np.ndarray,
                 w_max: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """f̂ and ‖Ŵ‖ (each (K, n)) at each of K successive activate/adapt steps without
        leakage, bit for bit as those steps give them; the weights stay as they are.

        ``coef`` (K, n) holds each step's coefficients. None if a step's projection would act.
        """
        run = copy.copy(self)
        shaped = (len(q), *self.weights.shape)
        run._allocate(shaped)
        run.weights = np.empty(shaped)
        run.activate(q, dq)  # fills run.h, the very ufunc sequence of each step
        # Ŵ before each step: Ŵ₀, then the running sum of the steps' increments, in order.
        run.weights[0] = self.weights
        np.multiply(run.h[:-1], coef[:-1, :, None], out=run.weights[1:])
        np.add.accumulate(run.weights, axis=0, out=run.weights)
        products, squares = run.weights * run.h, run.weights * run.weights
        ones = self._ones
        # Row by row: the same (n, m)·(m,) products the steps take, so the same sums.
        fhat = np.array([p.dot(ones) for p in products])
        norms = np.sqrt([s.dot(ones) for s in squares])
        if (norms[1:] > w_max).any():
            return None
        return fhat, norms

    def norms(self) -> np.ndarray:
        """‖Ŵ_i‖ per joint (a new array)."""
        return np.sqrt((self.weights * self.weights).dot(self._ones))

    def adapt(self, coef: Any, leak: np.ndarray | None, w_max: np.ndarray) -> np.ndarray:
        """Forward-Euler update with the ``h`` of the last :meth:`activate`, then projection.

        Ŵ_i ← Ŵ_i + coef_i·h_i − leak_i·Ŵ_i, where the caller has folded dt into both:
        coef_i = dt·(rate·s_i term), leak_i = dt·σ·γ (None when there is no leakage). If
        ‖Ŵ_i‖ > W_max,i, Ŵ_i is scaled back onto the sphere. Returns the new ‖Ŵ_i‖.
        """
        step = self._tmp
        self._coef[..., 0] = coef
        np.multiply(self.h, self._coef, out=step)
        if leak is not None:
            step -= leak * self.weights
        self.weights += step
        norms = self.norms()
        over = norms > w_max
        if over.any():
            scale = np.where(over, w_max / np.where(over, norms, 1.0), 1.0)
            self.weights *= scale[..., None]
            norms = np.where(over, w_max, norms)
        return norms

    def reset(self) -> None:
        """Ŵ = Ŵ₀."""
        self.weights[:] = self.w0
