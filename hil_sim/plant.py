"""The emulated mechanism: the true plant of docs/PLANT.md, both sides, as ẋ = f(t, x, τ).

State x = [q(6), q̇(6)] in joint units (m, rad), τ the joint forces/torques (N, N·m). On top of
the rigid-body dynamics of ``umac_ctrl.mechanism`` (with the model error applied) come the
left/right coupling spring-dampers, friction, the external disturbance and the bath; κ
(``plant.uncertainty_scale``) multiplies friction, disturbance and bath. ``plant.asymmetry``
makes the sides differ (car body off centre, mismatched friction and drive gains, disturbances
out of phase); its defaults leave them identical, bit for bit the symmetric plant.

The force model is written once (``make_accel``, ``coupling``) over plain arithmetic; ``make_rhs``
composes it for floats here, and ``hil_sim.batch`` for arrays of runs.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from hil_sim.disturbance import Disturbance
from umac_ctrl.compiled import kernels
from umac_ctrl.mechanism import (
    N_JOINTS,
    NominalModel,
    SideParams,
    lower_intersection,
    side_kernel_values,
    side_terms,
    solve_sym3,
)


@dataclass(frozen=True, slots=True)
class DriveTrain:
    """One side's joint friction (κ applied) and drive gain; floats or arrays of runs.

    ``gain`` is the force the side's drive trains deliver per unit of commanded force (an
    amplifier gain mismatch); it applies to the input, so it acts in every mode of the plant.
    """

    fv_slider: float
    fc_slider: float
    fv_wheel: float
    fc_wheel: float
    gain: float


@dataclass(frozen=True, slots=True)
class SideFactors:
    """Per-side factors of the true plant as (left, right) pairs of floats or run arrays."""

    load_share: tuple[Any, Any]  # each side's share of the car body, 1 for a centred one
    friction: tuple[Any, Any]
    gain: tuple[Any, Any]

    @classmethod
    def from_config(cls, asym: Any) -> SideFactors:
        """The factors of ``plant.asymmetry``: the lever rule for the centre-of-mass offset."""
        shift = 2.0 * asym.com_offset / asym.rod_length
        return cls((1.0 + shift, 1.0 - shift), tuple(asym.friction_scale), tuple(asym.drive_gain))


@dataclass(frozen=True, slots=True)
class Coefficients:
    """Everything the force model needs, κ already applied; fields are floats or run arrays."""

    left: SideParams
    right: SideParams
    left_drive: DriveTrain
    right_drive: DriveTrain
    k_lin: float
    c_lin: float
    k_rot: float
    c_rot: float
    vs_slider: float
    vs_wheel: float
    surface_z: float
    width: float
    buoyancy: float
    drag: float  # ½·ρ·A, times κ
    slam: float
    slam_tau: float
    rot_quad: float
    rot_lin: float


def true_side_params(
    machine: Any, plant: Any, load_factor: Any = 1.0, load_share: Any = 1.0
) -> SideParams:
    """One side's true inertial parameters: the nominal ones with ``plant.model_error`` applied."""
    me = plant.model_error
    return SideParams.from_config(
        machine.geometry,
        machine.masses,
        load=(1.0 + me.load) * load_factor,
        link1=1.0 + me.link1,
        link2=1.0 + me.link2,
        inertia=1.0 + me.inertia,
        load_share=load_share,
    )


def coefficients(
    machine: Any,
    plant: Any,
    *,
    load_factor: Any = 1.0,
    friction_factor: Any = 1.0,
    sides: SideFactors | None = None,
) -> Coefficients:
    """The force-model coefficients of ``plant`` (factors are for Monte Carlo variation).

    ``sides`` defaults to the factors of ``plant.asymmetry``.
    """
    sides = SideFactors.from_config(plant.asymmetry) if sides is None else sides
    k = float(plant.uncertainty_scale)
    fr, co, bath = plant.friction, plant.coupling, plant.bath
    kf = k * friction_factor

    def drive(friction: Any, gain: Any) -> DriveTrain:
        # Scaled after κ and the run's factor, so a scale of exactly 1 changes no bit.
        return DriveTrain(
            fv_slider=float(fr.slider_viscous) * kf * friction,
            fc_slider=float(fr.slider_coulomb) * kf * friction,
            fv_wheel=float(fr.wheel_viscous) * kf * friction,
            fc_wheel=float(fr.wheel_coulomb) * kf * friction,
            gain=gain,
        )

    left, right = (true_side_params(machine, plant, load_factor, share)
                   for share in sides.load_share)
    return Coefficients(
        left=left,
        right=right,
        left_drive=drive(sides.friction[0], sides.gain[0]),
        right_drive=drive(sides.friction[1], sides.gain[1]),
        k_lin=float(co.k_lin),
        c_lin=float(co.c_lin),
        k_rot=float(co.k_rot),
        c_rot=float(co.c_rot),
        vs_slider=float(fr.slider_vs),
        vs_wheel=float(fr.wheel_vs),
        surface_z=float(bath.surface_z),
        width=float(bath.width),
        buoyancy=float(bath.buoyancy) * k,
        drag=0.5 * float(bath.density) * float(bath.drag_area) * k,
        slam=float(bath.slam) * k,
        slam_tau=float(bath.slam_tau),
        rot_quad=float(bath.rot_drag_quad) * k,
        rot_lin=float(bath.rot_drag_lin) * k,
    )


def make_accel(sqrt: Callable, tanh: Callable, sigmoid: Callable, decay: Callable) -> Callable:
    """One side's q̈ as ``accel(c, p, d, s, dq, tau, dist, fx, fz, torque, t, t_in, k)``.

    ``p`` and ``d`` are the side's parameters and drive train, ``s`` its kernel output, ``k``
    the index of its first joint in ``dq``, ``tau`` and ``dist``; (fx, fz, torque) is what the
    connecting rod applies to this side. ``decay(u)`` is e^(−u) for u ≥ 0 and 0 before,
    ``sigmoid`` the logistic function.
    """

    def accel(c, p, d, s, dq, tau, dist, fx, fz, torque, t, t_in, k):
        (m11, m12, m13, m22, m23, m33, b1, b2, b3, _, z, vx, vz, a11, a12, a21, a22) = s
        r = p.ratio
        # The bath acts at P: buoyancy and entry slam push up, quadratic drag opposes Ṗ.
        sig = sigmoid((c.surface_z - z) / c.width)
        drag = sig * c.drag * sqrt(vx * vx + vz * vz)
        fx = fx - drag * vx
        fz = fz + sig * c.buoyancy + c.slam * decay((t - t_in) / c.slam_tau) - drag * vz
        thd = dq[k + 2] / r
        torque = torque - sig * (c.rot_quad * abs(thd) * thd + c.rot_lin * thd)
        v1, v2, vp = dq[k], dq[k + 1], dq[k + 2]
        f1 = (
            tau[k]
            + dist[k]
            - b1
            + a11 * fx
            + a21 * fz
            - d.fv_slider * v1
            - d.fc_slider * tanh(v1 / c.vs_slider)
        )
        f2 = (
            tau[k + 1]
            + dist[k + 1]
            - b2
            + a12 * fx
            + a22 * fz
            - d.fv_slider * v2
            - d.fc_slider * tanh(v2 / c.vs_slider)
        )
        f3 = (
            tau[k + 2]
            + dist[k + 2]
            - b3
            + torque / r
            - d.fv_wheel * vp
            - d.fc_wheel * tanh(vp / c.vs_wheel)
        )
        return solve_sym3(m11, m12, m13, m22, m23, m33, f1, f2, f3)

    return accel


def coupling(c: Coefficients, p: Sequence, p_other: Sequence, th: Sequence,
             th_other: Sequence) -> tuple:
    """(fx, fz, torque) the connecting rod applies to one side, the other side pulling.

    Spring-dampers between the two P points, given as (x, z, ẋ, ż) of each side, and between
    the two body angles, given as (θ, θ̇) with θ = φ/r. Swapping the sides negates all three
    exactly, so one call may serve both sides at once.
    """
    fx = -c.k_lin * (p[0] - p_other[0]) - c.c_lin * (p[2] - p_other[2])
    fz = -c.k_lin * (p[1] - p_other[1]) - c.c_lin * (p[3] - p_other[3])
    torque = -c.k_rot * (th[0] - th_other[0]) - c.c_rot * (th[1] - th_other[1])
    return fx, fz, torque


def rod_forces(c: Coefficients, q: Sequence, dq: Sequence, sl: Sequence, sr: Sequence) -> tuple:
    """(fx, fz, torque) the connecting rod applies to the left side (the right gets the
    negatives) at joint positions q, velocities q̇ and the two sides' kernel outputs."""
    rl, rr = c.left.ratio, c.right.ratio
    return coupling(c, sl[9:13], sr[9:13], (q[2] / rl, dq[2] / rl), (q[5] / rr, dq[5] / rr))


def make_rhs(
    side: Callable, sqrt: Callable, tanh: Callable, sigmoid: Callable, decay: Callable
) -> Callable:
    """The plant's ẋ as ``rhs(c, t, x, tau, t_in, dist) -> list`` of 12 floats or arrays.

    ``tau`` are the forces the drives deliver (``Plant.inputs``: the drive gain applied),
    ``t_in`` holds each side's bath entry time (inf before entry), ``dist`` the six disturbance
    forces; see :func:`make_accel` for the functions.
    """
    accel = make_accel(sqrt, tanh, sigmoid, decay)

    def rhs(c: Coefficients, t, x, tau, t_in, dist) -> list:
        q, dq = x[:6], x[6:]
        sl = side(c.left, q[0], q[1], q[2], dq[0], dq[1], dq[2])
        sr = side(c.right, q[3], q[4], q[5], dq[3], dq[4], dq[5])
        fx, fz, torque = rod_forces(c, q, dq, sl, sr)
        al = accel(c, c.left, c.left_drive, sl, dq, tau, dist, fx, fz, torque, t, t_in[0], 0)
        ar = accel(c, c.right, c.right_drive, sr, dq, tau, dist, -fx, -fz, -torque, t, t_in[1],
                   3)
        return [*dq, *al, *ar]

    return rhs


def _sigmoid(u: float) -> float:
    # Clamped so that a diverging state gives 0/1 instead of an OverflowError.
    return 1.0 / (1.0 + math.exp(-max(-60.0, min(60.0, u))))


def _decay(u: float) -> float:
    return math.exp(-u) if u >= 0.0 else 0.0


_rhs = make_rhs(side_terms, math.sqrt, math.tanh, _sigmoid, _decay)

# What the compiled kernel (src/umac_ctrl/_dynamics.c, struct Params) reads after the two
# sides (umac_ctrl.mechanism.side_kernel_values), in its order.
_DRIVE_FIELDS = ("fv_slider", "fc_slider", "fv_wheel", "fc_wheel")
_COEFF_FIELDS = ("k_lin", "c_lin", "k_rot", "c_rot", "vs_slider", "vs_wheel", "surface_z",
                 "width", "buoyancy", "drag", "slam", "slam_tau", "rot_quad", "rot_lin")


def kernel_params(c: Coefficients) -> bytes:
    """The coefficients of one plant (floats, not run arrays) as the compiled kernel takes
    them."""
    values = side_kernel_values(c.left) + side_kernel_values(c.right)
    values += [getattr(drive, f) for drive in (c.left_drive, c.right_drive) for f in _DRIVE_FIELDS]
    values += [getattr(c, f) for f in _COEFF_FIELDS]
    return struct.pack(f"{len(values)}d", *values)


def compiled_rhs() -> Callable | None:
    """The compiled ``rhs(params, t, x, tau, t_in, dist)``: the list ``_rhs`` gives, bit for
    bit, or None where ``_rhs`` would raise (then run ``_rhs``, which says why); None when the
    package was installed without it."""
    return None if kernels is None else kernels.rhs


def entry_time(c: Coefficients, t0: float, z0: float, t1: float, z1: float) -> float | None:
    """When P crossed the bath surface going down within [t0, t1] (σ > 0.5), else None."""
    if z0 >= c.surface_z > z1:
        return t0 + (t1 - t0) * (z0 - c.surface_z) / (z0 - z1)
    return None


def friction_rate(c: Coefficients) -> float:
    """An upper bound on the fastest decay rate (1/s) that friction gives the joints.

    The smooth Coulomb term has slope F_c/v_s at rest; with the joint's smallest inertia
    (M ⪰ diag(m_joint, m_joint, J_φ)) that bounds λ. An explicit step h needs h·λ inside the
    method's stability region. Coefficients that are arrays give the stiffest run's rate.
    """
    return max(
        max(float(np.max((d.fv_slider + d.fc_slider / c.vs_slider) / p.m_joint)),
            float(np.max((d.fv_wheel + d.fc_wheel / c.vs_wheel) / p.wheel_inertia)))
        for p, d in ((c.left, c.left_drive), (c.right, c.right_drive))
    )


def side_streams(seed: int) -> list[np.random.Generator]:
    """Generators derived from ``seed`` besides the plant's own: the left side's noise, the
    right side's noise and the batch's per-run asymmetry draws, in that order.

    They are children of the seed (numpy's SeedSequence spawning), so none of them moves a
    draw of the plant's own generator or of each other.
    """
    return [np.random.default_rng(child) for child in np.random.SeedSequence(seed).spawn(3)]


def point_z(p: SideParams, q1: float, q2: float) -> float:
    """Height of P for slider positions q1, q2."""
    return lower_intersection(q1, q2, p.link1, p.link2, p.spacing, math.sqrt)[1]


class Plant:
    """The true plant: ``derivative(t, x, tau)`` plus the bath-entry event it depends on.

    ``machine`` is cfg.machine, ``plant`` cfg.plant; ``seed`` (default ``plant.seed``) seeds the
    one random generator every random draw comes from (with ``plant.asymmetry.noise_streams:
    per_side``, each side's noise comes from a generator of its own derived from that seed).
    """

    n_joints = N_JOINTS

    def __init__(self, machine: Any, plant: Any, seed: int | None = None) -> None:
        self.machine = machine
        self.config = plant
        self.seed = int(plant.seed if seed is None else seed)
        self.rng = np.random.default_rng(self.seed)
        self.kappa = float(plant.uncertainty_scale)
        self.coeffs = coefficients(machine, plant)
        asym = plant.asymmetry
        self.disturbance = Disturbance(
            plant.disturbance, self.kappa, self.rng, side_phase=asym.disturbance_phase,
            side_rngs=side_streams(self.seed)[:2] if asym.noise_streams == "per_side" else None,
        )
        self.t_in = [math.inf, math.inf]
        self._heights: list[tuple | None] = [None, None]  # see _height
        # Two thirds of a servo tick were this right-hand side in Python (docs/benchmarks.md).
        self._compiled = compiled_rhs()

    @property
    def coeffs(self) -> Coefficients:
        """The force-model coefficients (replaceable, e.g. by one run's of a batch)."""
        return self._coeffs

    @coeffs.setter
    def coeffs(self, c: Coefficients) -> None:
        self._coeffs = c
        self._params = kernel_params(c)  # what the compiled kernel reads of them

    def reset(self) -> None:
        """Forget the bath entry (a new run); the disturbance keeps its seeded draws."""
        self.t_in = [math.inf, math.inf]

    def nominal_model(self) -> NominalModel:
        """The controller's model of this machine (no uncertainty of any kind)."""
        return NominalModel(self.machine.geometry, self.machine.masses)

    def initial_state(self, q0: Sequence[float], dq0: Sequence[float]) -> list[float]:
        """The state x = [q, q̇] as 12 floats (the layout the integrators step)."""
        return [float(v) for v in (*q0, *dq0)]

    def positions(self, x: Sequence[float]) -> np.ndarray:
        """q of state x, shape (6,)."""
        return np.array(x[:N_JOINTS])

    def velocities(self, x: Sequence[float]) -> np.ndarray:
        """q̇ of state x, shape (6,)."""
        return np.array(x[N_JOINTS:])

    def inputs(self, tau: Sequence[float]) -> list[float]:
        """The forces the drives deliver for commanded τ (the drive gain applied), as the
        floats ``derivative_list`` takes."""
        gl, gr = self.coeffs.left_drive.gain, self.coeffs.right_drive.gain
        return [float(v) * g for v, g in zip(tau, (gl, gl, gl, gr, gr, gr), strict=True)]

    def derivative_list(self, t: float, x: Sequence[float], tau: Sequence[float]) -> list[float]:
        """ẋ as a list of 12 floats (the fast path the integrators use)."""
        dist = self.disturbance.values(t)
        if self._compiled is not None:
            dx = self._compiled(self._params, t, x, tau, self.t_in, dist)
            if dx is not None:
                return dx
        return _rhs(self.coeffs, t, x, tau, self.t_in, dist)

    def derivative(self, t: float, x: Sequence[float], tau: Sequence[float]) -> np.ndarray:
        """ẋ = [q̇, q̈] for commanded joint forces τ, shape (12,)."""
        return np.array(self.derivative_list(t, list(x), self.inputs(tau)))

    def rod_load(self, x: Sequence[float]) -> tuple[float, float]:
        """What the connecting rod carries in state x: |(fx, fz)| (N) and |torque| (N·m)."""
        c, q, dq = self.coeffs, x[:N_JOINTS], x[N_JOINTS:]
        sl = side_terms(c.left, q[0], q[1], q[2], dq[0], dq[1], dq[2])
        sr = side_terms(c.right, q[3], q[4], q[5], dq[3], dq[4], dq[5])
        fx, fz, torque = rod_forces(c, q, dq, sl, sr)
        return math.hypot(fx, fz), abs(torque)

    def observe(
        self, t0: float, x0: Sequence[float], t1: float, x1: Sequence[float]
    ) -> float | None:
        """Record a bath entry (per side) that happened during the step t0 → t1.

        Returns the earliest new entry time, so that the integrator can redo the step split
        there (the slam switches on at t_in), or None.
        """
        new = None
        c, t_in = self.coeffs, self.t_in
        for side, k, p in ((0, 0, c.left), (1, 3, c.right)):
            if t_in[side] == math.inf:
                z0 = self._height(side, p, x0[k], x0[k + 1])
                z1 = self._height(side, p, x1[k], x1[k + 1])
                entry = entry_time(c, t0, z0, t1, z1)
                if entry is not None:
                    t_in[side] = entry
                    new = entry if new is None else min(new, entry)
        return new

    def _height(self, side: int, p: SideParams, q1: float, q2: float) -> float:
        """``point_z(p, q1, q2)``, remembered for the last (p, q1, q2) of each side: one step's
        end is the next one's start, so this halves the kinematics ``observe`` runs per step.
        The same objects (``is``), not equal values, so a hit always gives the same bits."""
        last = self._heights[side]
        if last is not None and last[0] is p and last[1] is q1 and last[2] is q2:
            return last[3]
        z = point_z(p, q1, q2)
        self._heights[side] = (p, q1, q2, z)
        return z

    def stiffness(self) -> float:
        """The fastest friction decay rate, 1/s (see ``friction_rate``)."""
        return friction_rate(self.coeffs)
