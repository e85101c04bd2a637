"""Gaussian RBF networks, one per joint: on floats for one run, on arrays for many.

:class:`RbfJoints` is the controller's own networks, stepped once a cycle: n·m = 30 scalar
exponentials and products on Python floats cost less than the two dozen numpy calls the same
layer takes on arrays this small (each call costs about a microsecond), and it is what the
loop runs. :class:`RbfNetworks` evaluates the same layer on arrays, for a batch of
independent runs (inputs (runs, n)) and for a recorded sequence of states. It stores the layer
centre-major, (m, …, n): broadcasting along a short last axis costs numpy several times what
whole contiguous arrays do, and the sum over centres is then a sum of m whole arrays in order.

Both take the same IEEE operations in the same order (sums over the centres in order
j = 0, 1, …), so a sequence with libm's exp (``exact``) is bit for bit what the float steps
give; a batch uses numpy's exp, which may round the last bit differently.
"""

from __future__ import annotations

import copy
import math
import struct
from functools import reduce
from itertools import repeat
from operator import add, mul
from typing import Any

import numpy as np

from umac_ctrl.libm import libm_exp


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

    ``w0`` has shape (…, n, m): (n, m) for one state, (runs, n, m) for a batch. ``exact``
    takes libm's exp (as :class:`RbfJoints` does) instead of numpy's, at some cost.
    """

    def __init__(self, centres: np.ndarray, width: np.ndarray, q_center: np.ndarray,
                 q_span: np.ndarray, v_span: np.ndarray, w0: np.ndarray, *,
                 exact: bool = False) -> None:
        self._spec = (centres, width, q_center, q_span, v_span)
        self._exact = exact
        self._w = np.moveaxis(w0, -1, 0).copy()  # (m, …, n), never a view of the caller's
        self._allocate(self._w.shape)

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
        if self._exact:
            h[...] = libm_exp(d)
        else:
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


class RbfJoints:
    """The networks of one run on Python floats (see the module doc).

    ``w0`` has shape (n, m); each step calls :meth:`activate` and then :meth:`adapt`, with the
    meanings of :class:`RbfNetworks`' methods, on lists of n floats. :meth:`sequence` and
    :meth:`for_runs` hand the same networks to :class:`RbfNetworks`.
    """

    def __init__(self, centres: np.ndarray, width: np.ndarray, q_center: np.ndarray,
                 q_span: np.ndarray, v_span: np.ndarray, w0: np.ndarray) -> None:
        self._spec = (centres, width, q_center, q_span, v_span)
        self._w0 = np.array(w0, dtype=float)
        n, m = self._w0.shape
        self._centres = [(float(c0), float(c1)) for c0, c1 in centres]
        # Per joint: q̄, Δq, v̄ and −2b², the last formed as RbfNetworks forms it.
        self._joints = list(zip(*(np.broadcast_to(x, (n,)).tolist()
                                  for x in (q_center, q_span, v_span, -2.0 * width * width)),
                                strict=True))
        self._w = self._w0.tolist()  # Ŵ, joint-major: n lists of m floats
        self._h = [[0.0] * m for _ in range(n)]
        # The constants as the compiled step reads them (umac_ctrl._iftstsmc), packed once.
        self.packed_centres = struct.pack(f"{2 * m}d", *(c for pair in self._centres
                                                           for c in pair))
        self.packed_joints = struct.pack(f"{4 * n}d", *(x for j in self._joints for x in j))

    @property
    def weights(self) -> np.ndarray:
        """Ŵ as a new (n, m) array."""
        return np.array(self._w)

    @property
    def weight_lists(self) -> list[list[float]]:
        """Ŵ itself, n lists of m floats (not a copy): what the compiled step reads."""
        return self._w

    def take_weights(self, lists: list[list[float]]) -> None:
        """Ŵ = ``lists`` (n lists of m floats), as the compiled step returns them."""
        self._w = lists

    def set_weights(self, weights: np.ndarray) -> None:
        """Ŵ = ``weights`` (n, m)."""
        self._w = np.array(weights, dtype=float).reshape(self._w0.shape).tolist()

    def activate(self, q: list[float], dq: list[float]) -> list[float]:
        """Fill the layer h for the state (q, q̇) and return f̂ per joint."""
        exp, centres, fhat, layer = math.exp, self._centres, [], []
        for qi, dqi, (qc, qs, vs, neg_two_b2), w in zip(q, dq, self._joints, self._w,
                                                         strict=True):
            z0 = (qi - qc) / qs
            z1 = dqi / vs
            h = []
            for c0, c1 in centres:  # a plain loop: cheaper than a comprehension's frame
                d0 = z0 - c0
                d1 = z1 - c1
                h.append(exp((d0 * d0 + d1 * d1) / neg_two_b2))
            layer.append(h)
            # reduce adds in order from the first term, as numpy's sum over centres does
            # (sum() starts from 0, and from Python 3.12 on compensates its rounding).
            fhat.append(reduce(add, map(mul, w, h)))
        self._h = layer
        return fhat

    def adapt(self, coef: list[float], leak: list[float] | None,
              w_max: list[float]) -> list[float]:
        """:meth:`RbfNetworks.adapt` on floats: the Euler step with the last layer, the
        projection, and the new ‖Ŵ_i‖ per joint."""
        sqrt, weights, norms = math.sqrt, [], []
        for i, (w, h, c) in enumerate(zip(self._w, self._h, coef, strict=True)):
            if leak is None:
                w = list(map(add, w, map(mul, h, repeat(c))))
            else:
                li = leak[i]
                w = [wj + (hj * c - li * wj) for wj, hj in zip(w, h, strict=True)]
            norm = sqrt(reduce(add, map(mul, w, w)))
            if norm > w_max[i]:
                scale = w_max[i] / norm
                w = [x * scale for x in w]
                norm = w_max[i]
            weights.append(w)
            norms.append(norm)
        self._w = weights
        return norms

    def norms(self) -> list[float]:
        """‖Ŵ_i‖ per joint."""
        return [math.sqrt(reduce(add, map(mul, w, w))) for w in self._w]

    def sequence(self, q: np.ndarray, dq: np.ndarray, coef: np.ndarray,
                 w_max: np.ndarray) -> tuple[np.ndarray, np.ndarray] | None:
        """:meth:`RbfNetworks.sequence` from the current weights, with libm's exp: bit for
        bit what the steps give."""
        return RbfNetworks(*self._spec, self.weights, exact=True).sequence(q, dq, coef, w_max)

    def for_runs(self, runs: int) -> RbfNetworks:
        """Networks for ``runs`` independent runs on arrays, each starting from Ŵ₀."""
        return RbfNetworks(*self._spec, np.broadcast_to(self._w0, (runs, *self._w0.shape)))

    def reset(self) -> None:
        """Ŵ = Ŵ₀."""
        self._w = self._w0.tolist()
