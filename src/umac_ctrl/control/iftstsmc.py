"""IFTSTSMC: FTSTSMC with an RBF estimate f̂ of the drift, paper eqs. (17), (18), section 3.2."""

from __future__ import annotations

import math
import struct
from collections.abc import Mapping
from typing import Any, ClassVar

import numpy as np

from umac_ctrl.compiled import law_kernels
from umac_ctrl.control import gains as g
from umac_ctrl.control.elementwise import ARRAY, EXACT, Ops, sign
from umac_ctrl.control.ftstsmc import W_LAW_DOC, W_LAWS
from umac_ctrl.control.model import DynamicsModel
from umac_ctrl.control.rbf import RbfJoints, default_centres
from umac_ctrl.control.supertwist import TwistingController, fixed_time_surface, super_twisting


def iftstsmc_joint(e, de, ddq, k1, k2, k3, k4, alpha, beta, eps, rate, uniform: bool,
                   paper: bool, ops: Ops) -> tuple:
    """(v + w − f̂, s, a_eq, ẇ, dt·(Ŵ̇ coefficient)) of one joint (floats) or many (arrays).

    The states enter v last (v = returned − w + f̂), so that a whole sequence of steps can be
    taken at once once they are known.
    """
    s, a_eq = fixed_time_surface(e, de, alpha, beta, eps, ops)
    half, three_half, wdot = super_twisting(s, k2, k4, uniform, ops)
    x = -ddq + a_eq + k1 * half + k3 * three_half
    return x, s, a_eq, wdot, rate * (s * abs(s)) if paper else rate * s


def iftstsmc_floats(e: list[float], de: list[float], ddq: list[float], w: list[float],
                    fhat: list[float], rows: list[tuple], dt: float, uniform: bool,
                    paper: bool) -> tuple[list[float], ...]:
    """:func:`iftstsmc_joint` on floats for every joint, written out flat for the control loop
    (half the cost of its calls through ``SCALAR``), bit for bit the same operations in the same
    order: (v, s, a_eq, w after the step, dt·(Ŵ̇ coefficient)), each a list of n floats."""
    copysign, sqrt = math.copysign, math.sqrt
    v, s_k, a_k, w_next, coef = [], [], [], [], []
    for ei, dei, ddi, wi, fi, (k1, k2, k3, k4, alpha, beta, eps, rate) in zip(
            e, de, ddq, w, fhat, rows, strict=True):
        ae = abs(ei)
        s = dei + copysign(ae ** alpha, ei) + copysign(ae ** beta, ei)
        # max(ae, eps) as the builtin picks it (the first argument unless eps is larger)
        a_eq = (alpha * (eps if eps > ae else ae) ** (alpha - 1.0) * dei
                + beta * ae ** (beta - 1.0) * dei)
        a = abs(s)
        r = sqrt(a)
        half = copysign(r, s)
        three_half = copysign(a * r, s)
        wdot = (-k2 * sign(s) - k4 * (s * a) if uniform
                else -k2 * half - k4 * three_half)
        v.append(-ddi + a_eq + k1 * half + k3 * three_half - wi + fi)
        s_k.append(s)
        a_k.append(a_eq)
        w_next.append(wi + dt * wdot)
        coef.append(rate * (s * a) if paper else rate * s)
    return v, s_k, a_k, w_next, coef


class Iftstsmc(TwistingController):
    """v = f̂ − q̈_d + a_eq + k1·sig^½(s) + k3·sig^{3/2}(s) − w; τ = −M̂·v (or bias − M̂·v).

    Ŵ̇_i = γ·s_i·h_i − σ·γ·Ŵ_i (adapt "gradient") or Γ·sig²(s_i)·h_i with Γ = 3(k2 + k1²)
    (adapt "paper"), then projection onto ‖Ŵ_i‖ ≤ W_max.
    """

    name = "iftstsmc"
    PARAMS: ClassVar[dict[str, g.Param]] = {
        "k1": g.vector(3.00, "positive", "super-twisting gain k1"),
        "k2": g.vector(2.30, "positive", "super-twisting gain k2"),
        "k3": g.vector(56.69, "positive", "super-twisting gain k3"),
        "k4": g.vector(229.54, "positive", "super-twisting gain k4"),
        "alpha": g.vector(0.52, "unit", "surface exponent α"),
        "beta": g.vector(1.01, "above_one", "surface exponent β"),
        "eps": g.vector(1e-4, "positive", "floor ε of |e| (joint units)"),
        "w_law": g.choice("paper", W_LAWS, W_LAW_DOC),
        "use_bias": g.flag(False, "τ = bias − M̂·v (true: the RBF learns D) or −M̂·v (false: f + D)"),
        "adapt": g.choice("gradient", ("gradient", "paper"), "weight update law"),
        "gamma": g.vector(500.0, "positive", "adaptation gain γ (unused with adapt paper)"),
        "leakage": g.vector(0.0, "nonnegative", "σ-modification σ (gradient only)"),
        "w_max": g.vector(1e4, "positive", "projection bound on ‖Ŵ_i‖"),
        "centres": g.matrix(tuple(map(tuple, default_centres().tolist())),
                            g.rows_of(2, "a centre [z_q, z_v]"),
                            "node centres in the scaled input space"),
        "width": g.vector(1.0, "positive", "Gaussian width b"),
        "q_center": g.vector(0.0, "finite", "input scaling: centre of q (joint units)"),
        "q_span": g.vector(1.0, "positive", "input scaling: half-range of q (joint units)"),
        "v_span": g.vector(1.0, "positive", "input scaling: range of q̇ (joint units/s)"),
        "w0": g.matrix(None, g.joint_rows("centres", "weights (one per RBF centre)"),
                       "initial weights Ŵ₀ (null: zeros)"),
    }

    def __init__(self, n: int, model: DynamicsModel, dt: float, gains: Mapping[str, Any]) -> None:
        super().__init__(n, model, dt, gains)
        p = self._g
        centres = (default_centres() if p["centres"] is None
                   else g.as_matrix(self.name, "centres", p["centres"], (None, 2)))
        m = centres.shape[0]
        w0 = (np.zeros((self.n, m)) if p["w0"] is None
              else g.as_matrix(self.name, "w0", p["w0"], (self.n, m)))
        self._w_max = np.array(p["w_max"])
        over = np.flatnonzero(np.linalg.norm(w0, axis=1) > self._w_max)
        if over.size:
            raise ValueError(f"{self.name}: parameter 'w0' row {int(over[0])} has norm above "
                             f"w_max {self._w_max[over[0]]}")
        self._w_max_floats = self._w_max.tolist()
        self.gains["centres"] = centres.tolist()
        self.gains["w0"] = w0.tolist()
        self.uses_bias = p["use_bias"]
        self._uniform = p["w_law"] == "uniform"
        self._paper_adapt = p["adapt"] == "paper"
        self._rbf = RbfJoints(centres, np.array(p["width"]), np.array(p["q_center"]),
                                np.array(p["q_span"]), np.array(p["v_span"]), w0)
        leak = self.dt * (np.array(p["leakage"]) * np.array(p["gamma"]))
        self._leak = leak if leak.any() and not self._paper_adapt else None
        self._leak_floats = None if self._leak is None else self._leak.tolist()
        # dt·(adaptation gain) per joint: γ, or Γ = 3(k2 + k1²) for the paper's law.
        rate = ([self.dt * (3.0 * (k2 + k1 * k1)) for k1, k2 in zip(p["k1"], p["k2"], strict=True)]
                if self._paper_adapt else [self.dt * x for x in p["gamma"]])
        self._set_rows(list(zip(p["k1"], p["k2"], p["k3"], p["k4"], p["alpha"], p["beta"],
                                p["eps"], rate, strict=True)))
        self._packed_rows = struct.pack(f"{8 * self.n}d", *(x for r in self._rows for x in r))
        self._wnorm = self._rbf.norms()
        self._kernel = law_kernels  # None: the Python floats (the reference) every step

    def _law(self, q, dq, e, de, ddq):
        dt, uniform, paper, rbf = self.dt, self._uniform, self._paper_adapt, self._rbf
        out = None if self._kernel is None else self._kernel.step(
            q, dq, e, de, ddq, self._w, rbf.weight_lists, self._packed_rows,
            rbf.packed_centres, rbf.packed_joints, dt, uniform, paper, self._leak_floats,
            self._w_max_floats)
        if out is None:  # no compiler at install, or a value for which Python raises
            fhat = rbf.activate(q, dq)
            v, s_k, a_k, w_next, coef = iftstsmc_floats(e, de, ddq, self._w, fhat, self._rows,
                                                        dt, uniform, paper)
            wnorm = None
        else:  # the same three parts in one call, bit for bit
            v, s_k, a_k, w_next, fhat, weights, wnorm = out
        self.terms.fhat[:] = fhat
        self.terms.wnorm[:] = self._wnorm
        self._advance(s_k, a_k, w_next)
        if wnorm is None:
            self._wnorm = rbf.adapt(coef, self._leak_floats, self._w_max_floats)
        else:
            rbf.take_weights(weights)
            self._wnorm = wnorm
        return v

    def batch_state(self, runs: int) -> dict[str, Any]:
        """{"cols": the tiled constants, "w": zeros (runs, n), "rbf": networks with Ŵ₀ in
        every run}."""
        return {**super().batch_state(runs), "rbf": self._rbf.for_runs(runs)}

    def batch_law(self, state, q, dq, e, de, ddq):
        rbf = state["rbf"]
        x, _, _, wdot, coef = iftstsmc_joint(e, de, ddq, *state["cols"], self._uniform,
                                             self._paper_adapt, ARRAY)
        v = x - state["w"] + rbf.activate(q, dq)
        state["w"] = state["w"] + self.dt * wdot
        rbf.adapt(coef, self._leak, self._w_max)
        return v

    def _sequence_law(self, q, dq, e, de, ddq):
        if self._leak is not None:
            return None  # leakage makes each Ŵ step depend on Ŵ itself: no running sum
        x, s, a_eq, wdot, coef = iftstsmc_joint(e, de, ddq, *self._cols, self._uniform,
                                                self._paper_adapt, EXACT)
        found = self._rbf.sequence(q, dq, coef, self._w_max)
        if found is None:
            return None
        fhat, wnorm = found
        w = self._w_sequence(wdot)
        return x - w + fhat, {"s": s, "a_eq": a_eq, "w": w, "fhat": fhat, "wnorm": wnorm}

    def reset(self) -> None:
        """w = 0, Ŵ = Ŵ₀ and zero terms."""
        super().reset()
        self._rbf.reset()
        self._wnorm = self._rbf.norms()

    def state(self) -> dict[str, np.ndarray]:
        """{"w": (n,), "weights": (n, m)}."""
        return {"w": np.array(self._w), "weights": self._rbf.weights}

    def load_state(self, snap: Mapping[str, np.ndarray]) -> None:
        """Restore {"w": (n,), "weights": (n, m)}."""
        self._expect_keys(snap, ("w", "weights"))
        weights = self._state_array(snap, "weights", self._rbf.weights.shape)
        w = self._state_array(snap, "w", (self.n,))
        self._w = w.tolist()
        self._rbf.set_weights(weights)
        self._wnorm = self._rbf.norms()
