"""Reference trajectories q_d(t), q̇_d(t), q̈_d(t) for the joints.

Two kinds: the 26-s electro-coating cycle of docs/PLANT.md "The electro-coating cycle" (quintic
smoothstep segments of P and θ, mapped to the joints by the exact inverse kinematics and its
derivatives) and a CSV file of joint positions interpolated by a natural cubic spline. Before t = 0
and after the end, a trajectory holds its end positions at rest. ``sample_into`` fills caller-owned
arrays and allocates nothing, so the control loop can call it every cycle.
"""

from __future__ import annotations

import bisect
import csv
import math
from pathlib import Path
from typing import Any

import numpy as np

from umac_ctrl.errors import UsageError
from umac_ctrl.mechanism import N_JOINTS, inverse_kinematics_rates


class TrajectoryError(UsageError):
    """A trajectory that cannot be built: names the file and line where it can."""


class Trajectory:
    """A reference for ``n_joints`` joints over [0, ``duration``] seconds."""

    duration: float
    n_joints: int

    def sample_into(self, t: float, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray) -> None:
        """Write q_d(t), q̇_d(t), q̈_d(t) into the given (n,) arrays."""
        raise NotImplementedError

    def sample(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """q_d(t), q̇_d(t), q̈_d(t) as new (n,) arrays."""
        out = (np.empty(self.n_joints), np.empty(self.n_joints), np.empty(self.n_joints))
        self.sample_into(t, *out)
        return out


# --------------------------------------------------------------------- the electro-coating cycle

X_TOP, Z_TOP, Z_TANK = 0.0725, -0.70, -1.00
X_SWAY = 0.05  # lateral bow of P during entry and exit
T_ENTRY, T_TANK, T_EXIT, T_REST, T_END = 1.0, 7.0, 19.0, 25.0, 26.0
DIP_Z, DIP_THETA, DIP_HZ = 0.02, 0.05, 0.25  # the in-tank motion against air pockets


def smoothstep(u: float) -> tuple[float, float, float]:
    """The quintic smoothstep S(u) = 10u³ − 15u⁴ + 6u⁵ and its first two derivatives."""
    u2 = u * u
    return (
        u2 * u * (10.0 + u * (-15.0 + 6.0 * u)),
        30.0 * u2 * (1.0 - u) ** 2,
        60.0 * u * (1.0 - u) * (1.0 - 2.0 * u),
    )


def _ramp(t: float, t0: float, t1: float) -> tuple[float, float, float]:
    """S over [t0, t1] as a function of t, with its time derivatives."""
    span = t1 - t0
    s, ds, dds = smoothstep((t - t0) / span)
    return s, ds / span, dds / (span * span)


def cycle_pose(t: float) -> tuple[tuple[float, float, float], ...]:
    """(x_P, z_P, θ) of the cycle at time t, each as (value, first, second derivative)."""
    rest = (0.0, 0.0, 0.0)
    if t <= T_ENTRY:
        return (X_TOP, 0.0, 0.0), (Z_TOP, 0.0, 0.0), rest
    if t >= T_REST:
        return (X_TOP, 0.0, 0.0), (Z_TOP, 0.0, 0.0), (2.0 * math.pi, 0.0, 0.0)
    if T_TANK <= t <= T_EXIT:
        w = 2.0 * math.pi * DIP_HZ
        a = w * (t - T_TANK)
        c = (0.5 * (1.0 - math.cos(a)), 0.5 * w * math.sin(a), 0.5 * w * w * math.cos(a))
        return (
            (X_TOP, 0.0, 0.0),
            (Z_TANK + DIP_Z * c[0], DIP_Z * c[1], DIP_Z * c[2]),
            (math.pi + DIP_THETA * c[0], DIP_THETA * c[1], DIP_THETA * c[2]),
        )
    entering = t < T_TANK
    s, ds, dds = _ramp(t, T_ENTRY, T_TANK) if entering else _ramp(t, T_EXIT, T_REST)
    sign = 1.0 if entering else -1.0  # the exit bows P the other way
    z0, dz = (Z_TOP, Z_TANK - Z_TOP) if entering else (Z_TANK, Z_TOP - Z_TANK)
    th0 = 0.0 if entering else math.pi
    sw, cw = math.sin(math.pi * s), math.cos(math.pi * s)
    a = sign * X_SWAY * math.pi
    x = (X_TOP + sign * X_SWAY * sw, a * cw * ds, a * (cw * dds - math.pi * sw * ds * ds))
    return x, (z0 + dz * s, dz * ds, dz * dds), (th0 + math.pi * s, math.pi * ds, math.pi * dds)


class CycleTrajectory(Trajectory):
    """The 26-s electro-coating cycle of docs/PLANT.md, the same on both sides (6 joints)."""

    n_joints = N_JOINTS
    duration = T_END

    def __init__(self, geometry: Any) -> None:
        self.geometry = geometry

    def sample_into(self, t: float, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray) -> None:
        """Write the joint references at time t (both sides identical)."""
        joints = inverse_kinematics_rates(*cycle_pose(t), self.geometry)
        for i, (q, dq, ddq) in enumerate(joints):
            q_d[i] = q_d[i + 3] = q
            dq_d[i] = dq_d[i + 3] = dq
            ddq_d[i] = ddq_d[i + 3] = ddq


def electrocoating_cycle(geometry: Any) -> Trajectory:
    """The electro-coating cycle for ``machine.geometry``."""
    return CycleTrajectory(geometry)


# ------------------------------------------------------------------------ CSV + cubic spline


def natural_cubic_spline(t: np.ndarray, y: np.ndarray) -> np.ndarray:
    """Second derivatives at the knots of the natural cubic spline through (t, y[:, j])."""
    n = len(t)
    m = np.zeros_like(y)
    if n < 3:
        return m
    h = np.diff(t)
    slope = np.diff(y, axis=0) / h[:, None]
    rhs = 6.0 * (slope[1:] - slope[:-1])
    diag = 2.0 * (h[:-1] + h[1:])
    # Thomas algorithm on the symmetric tridiagonal system with off-diagonals h[1:-1].
    c = np.zeros(n - 2)
    d = np.zeros_like(rhs)
    c[0], d[0] = h[1] / diag[0], rhs[0] / diag[0]
    for i in range(1, n - 2):
        den = diag[i] - h[i] * c[i - 1]
        c[i] = h[i + 1] / den
        d[i] = (rhs[i] - h[i] * d[i - 1]) / den
    m[n - 2] = d[-1]
    for i in range(n - 4, -1, -1):
        m[i + 1] = d[i] - c[i] * m[i + 2]
    return m


class SplineTrajectory(Trajectory):
    """Joint positions at knots, interpolated by a natural cubic spline (C² in time)."""

    def __init__(self, t: np.ndarray, y: np.ndarray) -> None:
        t = np.asarray(t, dtype=float)
        y = np.asarray(y, dtype=float)
        self.n_joints = y.shape[1]
        self.duration = float(t[-1])
        m = natural_cubic_spline(t, y)
        h = np.diff(t)[:, None]
        # Per segment: y = c0 + c1·u + c2·u² + c3·u³ with u = t − t_i.
        c1 = np.diff(y, axis=0) / h - h * (2.0 * m[:-1] + m[1:]) / 6.0
        c3 = np.diff(m, axis=0) / (6.0 * h)
        self._knots = t.tolist()
        # An array, not nested lists: a 30-min CSV at 200 Hz would take ~420 MB as Python
        # floats; one segment's row becomes floats when it is sampled (about a µs).
        self._coef = np.stack([y[:-1], c1, 0.5 * m[:-1], c3], axis=2)
        self._first = y[0].tolist()
        self._last = y[-1].tolist()

    def sample_into(self, t: float, q_d: np.ndarray, dq_d: np.ndarray, ddq_d: np.ndarray) -> None:
        """Write the spline's value and derivatives at t; held at rest outside the knots."""
        knots = self._knots
        if t <= knots[0] or t >= knots[-1]:
            hold = self._first if t <= knots[0] else self._last
            for j in range(self.n_joints):
                q_d[j], dq_d[j], ddq_d[j] = hold[j], 0.0, 0.0
            return
        i = bisect.bisect_right(knots, t) - 1
        u = t - knots[i]
        for j, (c0, c1, c2, c3) in enumerate(self._coef[i].tolist()):
            q_d[j] = c0 + u * (c1 + u * (c2 + u * c3))
            dq_d[j] = c1 + u * (2.0 * c2 + 3.0 * u * c3)
            ddq_d[j] = 2.0 * c2 + 6.0 * u * c3


def _parse_row(fields: list[str], where: str, width: int) -> list[float] | None:
    """The row's numbers, or None if it is not numeric at all (a header)."""
    try:
        values = [float(f) for f in fields]
    except ValueError:
        return None
    if len(values) != width:
        raise TrajectoryError(
            f"{where}: expected {width} columns (time + one per joint), got {len(values)}"
        )
    if not all(math.isfinite(v) for v in values):
        raise TrajectoryError(f"{where}: non-finite value")
    return values


def load_csv(path: str | Path, n_joints: int) -> Trajectory:
    """A spline trajectory from a CSV file: time (s, from 0, strictly increasing) + n columns.

    An optional header line is skipped; blank lines and lines starting with ``#`` are ignored.
    """
    path = Path(path)
    width = n_joints + 1
    try:
        with path.open(newline="") as fh:
            lines = list(enumerate(csv.reader(fh), start=1))
    except OSError as exc:
        raise TrajectoryError(f"{path}: cannot read trajectory: {exc.strerror}") from None
    rows: list[list[float]] = []
    for lineno, fields in lines:
        if not fields or not "".join(fields).strip() or fields[0].lstrip().startswith("#"):
            continue
        where = f"{path}:{lineno}"
        values = _parse_row(fields, where, width)
        if values is None:
            if rows:
                raise TrajectoryError(f"{where}: expected numbers, got {','.join(fields)!r}")
            continue  # the header
        if not rows and values[0] != 0.0:
            raise TrajectoryError(f"{where}: time must start at 0, got {values[0]}")
        if rows and values[0] <= rows[-1][0]:
            raise TrajectoryError(
                f"{where}: time must increase strictly, got {values[0]} after {rows[-1][0]}"
            )
        rows.append(values)
    if len(rows) < 2:
        raise TrajectoryError(f"{path}: expected at least 2 data rows, got {len(rows)}")
    data = np.array(rows)
    return SplineTrajectory(data[:, 0], data[:, 1:])


def trajectory_from_config(cfg: Any) -> Trajectory:
    """The trajectory that ``cfg.trajectory`` selects, for ``cfg.n_joints`` joints."""
    kind = cfg.trajectory.kind
    if kind == "csv":
        return load_csv(cfg.trajectory.csv_path, cfg.n_joints)
    if cfg.n_joints != N_JOINTS:
        raise TrajectoryError(
            f"the electrocoating cycle drives {N_JOINTS} joints, the config has {cfg.n_joints}"
        )
    return electrocoating_cycle(cfg.machine.geometry)
