"""Geometry and rigid-body dynamics of the hybrid mechanism (docs/PLANT.md "Rigid-body dynamics").

One side has joints q = [q1, q2, φ]: two sliders on vertical lead screws at x = 0 and
x = spacing, q measured downward (m), and the turning wheel φ (rad) with body angle
θ = φ / wheel_ratio. Links 1 and 2 meet at P, the lower intersection of their circles.
The nominal machine has two identical sides (the true plant may not: hil_sim.plant); joint
order is [left q1, q2, φ, right q1, q2, φ].

The dynamics kernel is written once with plain arithmetic and is instantiated twice: with
``math`` functions for scalar floats (the nominal model and the emulated plant, where plain
Python beats numpy on 3×3 problems) and with numpy ufuncs for the batched Monte Carlo plant,
where every argument is an array of runs.
"""

from __future__ import annotations

import math
import struct
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from umac_ctrl.compiled import kernels
from umac_ctrl.libm import libm_cos, libm_sin

N_SIDE = 3
N_JOINTS = 6


class KinematicsError(ValueError):
    """The joint positions admit no pose: the two link circles do not intersect."""


def inverse_kinematics(
    x_p: float, z_p: float, theta: float, geometry: Any
) -> tuple[float, float, float]:
    """Joint positions (q1, q2, φ) of one side for point P = (x_p, z_p) and body angle θ."""
    r1 = geometry.link1**2 - x_p**2
    r2 = geometry.link2**2 - (x_p - geometry.slider_spacing) ** 2
    if r1 < 0.0 or r2 < 0.0:
        raise KinematicsError(f"P = ({x_p:.4g}, {z_p:.4g}) is out of reach of the links")
    return -(z_p + math.sqrt(r1)), -(z_p + math.sqrt(r2)), geometry.wheel_ratio * theta


def inverse_kinematics_rates(
    x: tuple[float, float, float],
    z: tuple[float, float, float],
    theta: tuple[float, float, float],
    geometry: Any,
) -> tuple[tuple[float, float, float], ...]:
    """Joint positions, velocities and accelerations of one side from those of P and θ.

    ``x``, ``z``, ``theta`` are (value, first, second time derivative). Returns
    ((q1, q̇1, q̈1), (q2, q̇2, q̈2), (φ, φ̇, φ̈)), differentiated exactly (chain rule).
    """
    out = []
    for link, x0 in ((geometry.link1, 0.0), (geometry.link2, geometry.slider_spacing)):
        u, du, ddu = x[0] - x0, x[1], x[2]
        r2 = link * link - u * u
        if r2 <= 0.0:
            raise KinematicsError(f"P at x = {x[0]:.4g} is out of reach of the links")
        # q = −(z + r) with r = √(l² − u²): r·ṙ = −u·u̇ and ṙ² + r·r̈ = −u̇² − u·ü.
        r = math.sqrt(r2)
        dr = -u * du / r
        ddr = -(du * du + u * ddu + dr * dr) / r
        out.append((-(z[0] + r), -(z[1] + dr), -(z[2] + ddr)))
    k = geometry.wheel_ratio
    out.append((k * theta[0], k * theta[1], k * theta[2]))
    return tuple(out)


def forward_kinematics(
    q1: float, q2: float, phi: float, geometry: Any
) -> tuple[float, float, float]:
    """Point P = (x_p, z_p) and body angle θ of one side from its joint positions."""
    x, z = lower_intersection(
        q1, q2, geometry.link1, geometry.link2, geometry.slider_spacing, math.sqrt
    )
    return x, z, phi / geometry.wheel_ratio


def lower_intersection(q1, q2, l1, l2, spacing, sqrt):
    """P: the lower intersection of circles l1 about (0, −q1) and l2 about (spacing, −q2)."""
    dz = q1 - q2  # A2 − A1 = (spacing, dz)
    d2 = spacing * spacing + dz * dz
    a = (l1 * l1 - l2 * l2 + d2) / (2.0 * d2)  # foot of P on A1A2, as a fraction of |A1A2|
    h2 = l1 * l1 / d2 - a * a  # (distance of P from A1A2 / |A1A2|)²
    try:
        h = sqrt(h2)
    except ValueError:
        raise KinematicsError(f"sliders at q = ({q1:.4g}, {q2:.4g}) admit no pose") from None
    # (dz, −spacing) is the normal of A1A2 pointing down, so this is the lower intersection.
    return a * spacing + h * dz, a * dz - h * spacing - q1


#: A field computed from the others in ``__post_init__``: not an argument, not compared.
_DERIVED: dict[str, Any] = {"init": False, "repr": False, "compare": False}


@dataclass(frozen=True, slots=True)
class SideParams:
    """Inertial parameters of one side; fields may be floats or (for batches) arrays of runs.

    The fields after ``gravity`` are derived from the others once, here, so that the dynamics
    kernel spends no operations on parameters alone (on arrays of runs each costs a numpy call).
    """

    link1: float
    link2: float
    spacing: float
    ratio: float
    m_joint: float  # slider + reflected screw/rotor mass on q1 and q2 (inertia only)
    m_slider: float  # the slider's own weight-bearing mass
    m_link1: float
    m_link2: float
    m_point: float  # carrier + load, both move with P
    m_load: float
    load_com: float
    load_inertia: float
    wheel_inertia: float
    gravity: float
    # Each link's COM is the midpoint of its slider and P, so it carries a quarter of the
    # link's mass in the quadratic forms of J_P.
    quarter1: Any = field(**_DERIVED)
    quarter2: Any = field(**_DERIVED)
    half1: Any = field(**_DERIVED)  # quarter1 + quarter1 (a doubling is exact)
    half2: Any = field(**_DERIVED)
    rod1: Any = field(**_DERIVED)  # the links' inertias about their centres (uniform rods)
    rod2: Any = field(**_DERIVED)
    inv_l1sq: Any = field(**_DERIVED)
    inv_l2sq: Any = field(**_DERIVED)
    m_at_p: Any = field(**_DERIVED)  # everything J_P·q̇ moves: point masses + both quarters
    m_diag1: Any = field(**_DERIVED)  # the constant parts of M11 and M22
    m_diag2: Any = field(**_DERIVED)
    m_wheel: Any = field(**_DERIVED)  # M33
    load_moment: Any = field(**_DERIVED)  # m_load · load_com
    load_moment_r: Any = field(**_DERIVED)  # the same per wheel radian (÷ ratio)
    weight_p: Any = field(**_DERIVED)  # g·(what hangs on P's height)
    weight1: Any = field(**_DERIVED)  # g·(what slider 1's height lifts at any pose)
    weight2: Any = field(**_DERIVED)

    def __post_init__(self) -> None:
        derived = {
            "quarter1": 0.25 * self.m_link1,
            "quarter2": 0.25 * self.m_link2,
            "half1": 0.25 * self.m_link1 + 0.25 * self.m_link1,
            "half2": 0.25 * self.m_link2 + 0.25 * self.m_link2,
            "rod1": self.m_link1 * self.link1 * self.link1 / 12.0,
            "rod2": self.m_link2 * self.link2 * self.link2 / 12.0,
            "inv_l1sq": 1.0 / (self.link1 * self.link1),
            "inv_l2sq": 1.0 / (self.link2 * self.link2),
            "m_at_p": self.m_point + 0.25 * (self.m_link1 + self.m_link2),
            "m_diag1": self.m_joint + 0.25 * self.m_link1,
            "m_diag2": self.m_joint + 0.25 * self.m_link2,
            "m_wheel": self.wheel_inertia
            + (self.m_load * self.load_com * self.load_com + self.load_inertia)
            / (self.ratio * self.ratio),
            "load_moment": self.m_load * self.load_com,
            "load_moment_r": self.m_load * self.load_com / self.ratio,
            "weight_p": self.gravity * (self.m_point + 0.5 * (self.m_link1 + self.m_link2)),
            "weight1": self.gravity * (0.5 * self.m_link1 + self.m_slider),
            "weight2": self.gravity * (0.5 * self.m_link2 + self.m_slider),
        }
        for name, value in derived.items():
            object.__setattr__(self, name, value)

    @classmethod
    def from_config(
        cls,
        geometry: Any,
        masses: Any,
        *,
        load: Any = 1.0,
        link1: Any = 1.0,
        link2: Any = 1.0,
        inertia: Any = 1.0,
        load_share: Any = 1.0,
    ) -> SideParams:
        """Parameters from ``machine.geometry`` / ``machine.masses``, with optional mass factors.

        ``load_share`` scales this side's half of the car body, its mass and its inertia alike
        (a car body whose centre of mass is off the middle of the rod).
        """
        m_load = masses.load * load * load_share
        return cls(
            link1=geometry.link1,
            link2=geometry.link2,
            spacing=geometry.slider_spacing,
            ratio=geometry.wheel_ratio,
            m_joint=masses.slider + masses.reflected,
            m_slider=masses.slider,
            m_link1=masses.link1 * link1,
            m_link2=masses.link2 * link2,
            m_point=masses.carrier + m_load,
            m_load=m_load,
            load_com=masses.load_com,
            load_inertia=masses.load_inertia * inertia * load_share,
            wheel_inertia=masses.wheel_inertia * inertia,
            gravity=masses.gravity,
        )


SideTerms = tuple  # (m11, m12, m13, m22, m23, m33, b1, b2, b3, x, z, vx, vz, a11, a12, a21, a22)


def make_side_kernel(sqrt: Callable, sin: Callable, cos: Callable) -> Callable[..., SideTerms]:
    """The dynamics of one side as a function of (params, q1, q2, φ, q̇1, q̇2, φ̇).

    Returns the upper triangle of M, bias = C q̇ + G, P, Ṗ and J_P (rows x, z; columns q1, q2):
    ``(m11, m12, m13, m22, m23, m33, b1, b2, b3, x, z, vx, vz, a11, a12, a21, a22)``.
    """

    def side(p: SideParams, q1, q2, phi, dq1, dq2, dphi) -> SideTerms:
        # Written for few operations: on arrays of runs each one is a numpy call. Hence the
        # shared products, and a12 = −a11 (both sliders move P along the same line in x).
        sp = p.spacing
        x, z = lower_intersection(q1, q2, p.link1, p.link2, sp, sqrt)
        # d_i = P − A_i with A1 = (0, −q1), A2 = (sp, −q2); the constraints d_i·d_i = l_i².
        d1x, d1z, d2x, d2z = x, z + q1, x - sp, z + q2
        inv_det = 1.0 / (d1x * d2z - d1z * d2x)
        # J_P = −A⁻¹ diag(d1z, d2z), A = [d1; d2].
        t2 = d2z * inv_det
        a12 = d1z * t2
        a11 = -a12
        a21 = d1z * (d2x * inv_det)
        a22 = -(d1x * t2)
        vx = a11 * (dq1 - dq2)
        vz = a21 * dq1 + a22 * dq2
        # Differentiating d_i·ḋ_i = 0 once more: A P̈ = −diag(dz) q̈ − |ḋ_i|², so J̇_P q̇ = −A⁻¹ n.
        e1z, e2z = vz + dq1, vz + dq2
        vx2 = vx * vx
        n1 = vx2 + e1z * e1z
        n2 = vx2 + e2z * e2z
        bx = (d1z * n2 - d2z * n1) * inv_det
        bz = (d2x * n1 - d1x * n2) * inv_det
        # Link angular velocities ψ̇_i = (d_i × ḋ_i)/l_i²: rows of J_ω and the J̇_ω q̇ terms.
        u1, u2 = d1z * a11, d2z * a11
        il1, il2 = p.inv_l1sq, p.inv_l2sq
        w11 = (d1x * (a21 + 1.0) - u1) * il1
        w12 = (d1x * a22 + u1) * il1
        w21 = (d2x * a21 - u2) * il2
        w22 = (d2x * (a22 + 1.0) + u2) * il2
        g1 = (d1x * bz - d1z * bx) * il1
        g2 = (d2x * bz - d2z * bx) * il2
        iw11, iw12 = p.rod1 * w11, p.rod1 * w12
        iw21, iw22 = p.rod2 * w21, p.rod2 * w22
        th = phi / p.ratio
        c, s = cos(th), sin(th)
        thd = dphi / p.ratio
        # Σ m J_vᵀJ_v over P's masses and the link COMs (J_P/2, minus ½ on their own slider's
        # z entry), expanded so that the ½ appears as the linear terms in a21 and a22.
        a11sq = a11 * a11
        mp, q1_, q2_ = p.m_at_p, p.quarter1, p.quarter2
        m11 = (p.m_diag1 + mp * (a11sq + a21 * a21) - p.half1 * a21
               + iw11 * w11 + iw21 * w21)
        m12 = mp * (a21 * a22 - a11sq) - q1_ * a22 - q2_ * a21 + iw11 * w12 + iw21 * w22
        m22 = (p.m_diag2 + mp * (a11sq + a22 * a22) - p.half2 * a22
               + iw12 * w12 + iw22 * w22)
        a11c, lmr = a11 * c, p.load_moment_r
        m13 = lmr * (a11c + a21 * s)
        m23 = lmr * (a22 * s - a11c)
        # C q̇ = Σ m J_vᵀ(J̇_v q̇) + I J_ωᵀ(J̇_ω q̇); the load adds its centripetal lc·θ̇²(−sin, cos).
        cent = p.load_moment * thd * thd
        hx = mp * bx - cent * s
        hz = mp * bz + cent * c
        a11hx = a11 * hx
        b1 = (a11hx + a21 * hz - q1_ * bz + iw11 * g1 + iw21 * g2
              + p.weight_p * a21 - p.weight1)
        b2 = (a22 * hz - a11hx - q2_ * bz + iw12 * g1 + iw22 * g2
              + p.weight_p * a22 - p.weight2)
        b3 = lmr * (c * bx + s * (bz + p.gravity))
        return (m11, m12, m13, m22, m23, p.m_wheel, b1, b2, b3, x, z, vx, vz, a11, a12, a21,
                a22)

    return side


side_terms = make_side_kernel(math.sqrt, math.sin, math.cos)
"""The scalar (float) instantiation of the one-side dynamics kernel."""

side_terms_array = make_side_kernel(np.sqrt, np.sin, np.cos)
"""The numpy instantiation: every argument and result an array of runs."""

side_terms_exact = make_side_kernel(np.sqrt, libm_sin, libm_cos)
"""Arrays with bit for bit the results of ``side_terms`` element by element."""

# What the compiled kernels (src/umac_ctrl/_dynamics.c, struct Side) read, in their order.
_KERNEL_FIELDS = ("link1", "link2", "spacing", "ratio", "gravity", "quarter1", "quarter2",
                  "half1", "half2", "rod1", "rod2", "inv_l1sq", "inv_l2sq", "m_at_p", "m_diag1",
                  "m_diag2", "m_wheel", "load_moment", "load_moment_r", "weight_p", "weight1",
                  "weight2")


def side_kernel_values(p: SideParams) -> list[float]:
    """One side's parameters (floats, not run arrays) in the compiled kernels' order."""
    return [float(getattr(p, f)) for f in _KERNEL_FIELDS]


def compiled_side_terms(p: SideParams) -> Callable[..., SideTerms]:
    """``side_terms`` for the one side ``p``, as ``side(q1, q2, φ, q̇1, q̇2, φ̇)``: the
    compiled kernel where the package has it (bit for bit the same terms), the Python one
    where it has not or where the Python one raises (which then says why)."""
    if kernels is None:
        return lambda *state: side_terms(p, *state)
    compiled, packed = kernels.side, struct.pack(f"{len(_KERNEL_FIELDS)}d", *side_kernel_values(p))

    def side(*state: float) -> SideTerms:
        terms = compiled(packed, *state)
        return side_terms(p, *state) if terms is None else terms

    return side


def solve_sym3(m11, m12, m13, m22, m23, m33, r1, r2, r3):
    """Solve the symmetric positive definite 3×3 system M x = r (floats or arrays of runs).

    Eliminates the third unknown first (the wheel: M33 > 0 is a constant of the side) and
    solves the 2×2 Schur complement by cofactors: 30 operations against 42 for cofactors of
    the whole 3×3, which counts on arrays of runs.
    """
    inv33 = 1.0 / m33
    k1, k2 = m13 * inv33, m23 * inv33
    s11, s12, s22 = m11 - m13 * k1, m12 - m13 * k2, m22 - m23 * k2
    t1, t2 = r1 - k1 * r3, r2 - k2 * r3
    inv = 1.0 / (s11 * s22 - s12 * s12)
    x1 = (s22 * t1 - s12 * t2) * inv
    x2 = (s11 * t2 - s12 * t1) * inv
    return x1, x2, (r3 - m13 * x1 - m23 * x2) * inv33


class NominalModel:
    """The controller's model M̂(q), bias(q, q̇) = Ĉq̇ + Ĝ of all six joints.

    Two identical sides, no coupling, no friction, no bath, no model error. ``mass_bias`` and
    ``mass_times`` take everything from one evaluation of each side; ``batch_mass_times``
    does so for many states at once.
    """

    n = N_JOINTS

    def __init__(self, geometry: Any, masses: Any) -> None:
        self.params = SideParams.from_config(geometry, masses)
        self._side = compiled_side_terms(self.params)  # the two sides are the same

    def mass(self, q: np.ndarray) -> np.ndarray:
        """M̂(q), shape (6, 6), block diagonal with one 3×3 block per side."""
        # M does not depend on q̇, so this is bitwise the M̂ of mass_bias at any q̇.
        return self.mass_bias(q, _REST)[0]

    def bias(self, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
        """Ĉ(q, q̇)q̇ + Ĝ(q), shape (6,)."""
        return self.mass_bias(q, dq)[1]

    def mass_times(self, q: Sequence[float], dq: Sequence[float],
                   v: Sequence[float]) -> tuple[tuple[float, ...], tuple[float, ...]]:
        """(M̂(q)·v, bias(q, q̇)) as six floats each, for six floats each (the step's path)."""
        side = self._side
        left = side(q[0], q[1], q[2], dq[0], dq[1], dq[2])
        right = side(q[3], q[4], q[5], dq[3], dq[4], dq[5])
        ml, bl = _block_times(left, v[0], v[1], v[2])
        mr, br = _block_times(right, v[3], v[4], v[5])
        return ml + mr, bl + br

    def mass_bias(self, q: np.ndarray, dq: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M̂(q) of shape (6, 6), bias(q, q̇) of shape (6,))."""
        qs = q.tolist() if isinstance(q, np.ndarray) else list(q)
        vs = dq.tolist() if isinstance(dq, np.ndarray) else list(dq)
        side = self._side
        a11, a12, a13, a22, a23, a33, a1, a2, a3 = side(qs[0], qs[1], qs[2], vs[0], vs[1],
                                                        vs[2])[:9]
        b11, b12, b13, b22, b23, b33, b1, b2, b3 = side(qs[3], qs[4], qs[5], vs[3], vs[4],
                                                        vs[5])[:9]
        mass = np.array(
            (
                (a11, a12, a13, 0.0, 0.0, 0.0),
                (a12, a22, a23, 0.0, 0.0, 0.0),
                (a13, a23, a33, 0.0, 0.0, 0.0),
                (0.0, 0.0, 0.0, b11, b12, b13),
                (0.0, 0.0, 0.0, b12, b22, b23),
                (0.0, 0.0, 0.0, b13, b23, b33),
            )
        )
        return mass, np.array((a1, a2, a3, b1, b2, b3))

    def batch_mass_times(self, q: np.ndarray, dq: np.ndarray, v: np.ndarray,
                         exact: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """(M̂(q)·v, bias(q, q̇)) of K states, each of shape (K, 6), for arrays of shape (K, 6).

        Both sides go through one array evaluation of the kernel: the left side's K states
        followed by the right side's. ``exact`` gives bit for bit what :meth:`mass_times`
        gives state by state (libm's sin and cos, at some cost).
        """
        kernel = side_terms_exact if exact else side_terms_array
        return self.terms_times(kernel(self.params, *by_side(q), *by_side(dq)), v)

    def terms_times(self, terms: SideTerms, v: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(M̂·v, bias), each (K, 6), from the kernel's side-major ``terms`` of K states."""
        mv, bias = _block_times(terms, *by_side(v))
        runs = v.shape[0]
        return by_run(mv, runs), by_run(bias, runs)


def _block_times(terms: SideTerms, v1: Any, v2: Any, v3: Any) -> tuple[tuple, tuple]:
    """(M·v, bias) of one side from its kernel terms (floats or arrays alike)."""
    m11, m12, m13, m22, m23, m33, b1, b2, b3 = terms[:9]
    mv = (m11 * v1 + m12 * v2 + m13 * v3, m12 * v1 + m22 * v2 + m23 * v3,
          m13 * v1 + m23 * v2 + m33 * v3)
    return mv, (b1, b2, b3)


def by_side(x: np.ndarray) -> np.ndarray:
    """(R, 6) -> side-major rows [q1, q2, φ] of shape (2R,): the left side's runs, then the
    right's (the layout in which one array call evaluates both sides)."""
    runs = x.shape[0]
    return x.T.reshape(2, 3, runs).transpose(1, 0, 2).reshape(3, 2 * runs)


def by_run(rows: Sequence, runs: int) -> np.ndarray:
    """The inverse of :func:`by_side`."""
    return np.array(rows).reshape(3, 2, runs).transpose(2, 1, 0).reshape(runs, 6)


_REST = (0.0,) * N_JOINTS
