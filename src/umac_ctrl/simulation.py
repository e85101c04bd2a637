"""In-process closed-loop runs: a controller on the emulated plant, no PMAC, no sockets.

The controller runs at dt = 1 / loop.rate_hz on the exact plant state (ideal model), or, with
``hardware_model``, on encoder counts sampled at the servo clock with outputs through the
amplifiers (DAC quantisation, saturation at ±100 %; an output takes effect at the next servo
tick). The plant starts at q_d(0) + trajectory.initial_error, q̇_d(0). ``simulate_batch``
runs R Monte Carlo variations of the plant at once (``hil_sim.batch``) under R copies of the
controller stepped together (``umac_ctrl.control.batch``).

This module composes hil_sim with the control core, so only ``umac-ctrl simulate`` and tests
import it.
"""

from __future__ import annotations

import itertools
import math
import multiprocessing as mp
import os
from collections.abc import Callable
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hil_sim.batch import BatchPlant
from hil_sim.drives import Amplifiers, Encoders
from hil_sim.integrators import PLANT_METHOD
from hil_sim.plant import Plant
from hil_sim.plant_sim import PlantSim
from umac_ctrl.config import controller_kwargs
from umac_ctrl.control import make_controller
from umac_ctrl.control.batch import BatchController
from umac_ctrl.control.metrics import tracking_metrics
from umac_ctrl.mechanism import KinematicsError
from umac_ctrl.trajectory import Trajectory, trajectory_from_config

#: A run whose |e| exceeds this multiple of safety.following_error_limit has diverged.
DIVERGENCE_FACTOR = 100.0

Progress = Callable[[float], None]


@dataclass
class SimulationResult:
    """One closed-loop run: the recorded signals, the metrics and how it ended."""

    controller: str
    t: np.ndarray  # (K,)
    q: np.ndarray  # (K, n) as the controller saw it
    e: np.ndarray  # (K, n) q − q_d
    u: np.ndarray  # (K, n) controller output, unsaturated
    metrics: list[dict]
    diverged: bool = False
    reason: str | None = None
    saturation: np.ndarray = field(default_factory=lambda: np.zeros(0))  # fraction |u| > limit
    rod_peak: tuple[float, float] | None = None  # largest |force| N, |torque| N·m in the rod


def _steps(duration: float, dt: float) -> int:
    """Control instants in [0, duration] (both ends included)."""
    if not duration >= 0.0:
        raise ValueError(f"duration must be >= 0 s, got {duration!r}")
    return round(duration / dt) + 1


def _setup(cfg: Any, name: str, traj: Trajectory) -> tuple[float, np.ndarray, np.ndarray, Any]:
    dt = 1.0 / cfg.loop.rate_hz
    qd, dqd, _ = traj.sample(0.0)
    q0 = qd + np.asarray(cfg.trajectory.initial_error, dtype=float)
    return dt, q0, dqd, controller_kwargs(cfg, name)


def _limits(cfg: Any) -> tuple[np.ndarray, np.ndarray]:
    scale = np.array([j.output_scale for j in cfg.machine.joints], dtype=float)
    bound = DIVERGENCE_FACTOR * np.asarray(cfg.safety.following_error_limit, dtype=float)
    return scale, bound


def _metrics(cfg: Any, t: np.ndarray, e: np.ndarray) -> list[dict]:
    tr = cfg.trajectory
    names = [j.name for j in cfg.machine.joints]
    return tracking_metrics(t, e, names, tr.t_ss, tr.tank_window, tr.convergence_threshold)


def simulate_run(
    cfg: Any,
    controller: str | None = None,
    *,
    duration: float | None = None,
    seed: int | None = None,
    hardware_model: bool = False,
    substeps: int = 1,
    method: str = PLANT_METHOD,
    rod_load: bool = False,
    progress: Progress | None = None,
) -> SimulationResult:
    """Run ``controller`` (default cfg.controller.name) on the plant of ``cfg``.

    ``substeps`` integrates the ideal-model plant at dt / substeps (for step-halving checks);
    the hardware model always integrates once per servo tick. ``rod_load`` records the peak
    force and torque in the connecting rod, sampled at the control instants (it costs one
    more evaluation of the side kernels per instant).
    """
    name = controller or cfg.controller.name
    traj = trajectory_from_config(cfg)
    duration = traj.duration if duration is None else duration
    dt, q0, dq0, gains = _setup(cfg, name, traj)
    plant = Plant(cfg.machine, cfg.plant, seed)
    ctrl = make_controller(name, cfg.n_joints, plant.nominal_model(), dt, **gains)
    sim = PlantSim(plant, q0, dq0, method=method)
    scale, bound = _limits(cfg)
    steps = _steps(duration, dt)
    n = cfg.n_joints
    t_log, q_log, e_log, u_log = (
        np.empty(steps),
        np.empty((steps, n)),
        np.empty((steps, n)),
        np.empty((steps, n)),
    )
    qd, dqd, ddqd = np.empty(n), np.empty(n), np.empty(n)
    read = _HardwareLoop(cfg, sim) if hardware_model else None
    rod = [0.0, 0.0] if rod_load else None
    reason = None
    k = 0
    try:
        for k in range(steps):
            t = k * dt
            traj.sample_into(t, qd, dqd, ddqd)
            if read is None:
                q, dq = sim.q, sim.dq
            else:
                q, dq = read.measure(t)
            e = q - qd
            t_log[k], q_log[k], e_log[k] = t, q, e
            if not (np.abs(e) < bound).all():
                reason = (
                    f"|e| beyond {DIVERGENCE_FACTOR:g}× the following-error limit at t = {t:.3f} s"
                )
                break
            if rod is not None:
                rod[:] = map(max, rod, plant.rod_load(sim.x))
            u = ctrl.step(t, q, dq, qd, dqd, ddqd)
            u_log[k] = u
            if read is None:
                for _ in range(substeps):
                    sim.step(dt / substeps, u)
            else:
                read.command(u)
            if progress is not None and k % 500 == 0:
                progress(k / steps)
    except (KinematicsError, ValueError, FloatingPointError) as exc:
        # NonFiniteInput and the amplifiers' refusal of NaN are ValueErrors too.
        reason = f"{type(exc).__name__} at t = {k * dt:.3f} s: {exc}"
    kept = k if reason is not None else steps
    u_kept = u_log[:kept]
    result = SimulationResult(
        controller=name,
        t=t_log[:kept],
        q=q_log[:kept],
        e=e_log[:kept],
        u=u_kept,
        metrics=[] if reason else _metrics(cfg, t_log, e_log),
        diverged=reason is not None,
        reason=reason,
        saturation=np.mean(np.abs(u_kept) > scale, axis=0) if kept else np.zeros(n),
        rod_peak=None if rod is None else (rod[0], rod[1]),
    )
    if progress is not None:
        progress(1.0)
    return result


class _HardwareLoop:
    """Encoders sampled and outputs applied on servo ticks between control instants."""

    def __init__(self, cfg: Any, sim: PlantSim) -> None:
        self.sim = sim
        self.tick = 1.0 / cfg.plant.servo_hz
        self.encoders = Encoders(cfg.machine, cfg.plant)
        self.amps = Amplifiers(cfg.machine, cfg.plant)
        self.host_cpu = np.array([j.counts_per_unit for j in cfg.machine.joints], dtype=float)
        self.applied = np.zeros(cfg.n_joints)
        self.pending: np.ndarray | None = None
        self.ticks = 0

    def measure(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """Run the servo ticks up to time t; q, q̇ from the last tick's encoder reading."""
        sim, enc = self.sim, self.encoders
        while self.ticks * self.tick <= t:
            enc.sample(sim.q)
            if self.pending is not None:
                self.applied, self.pending = self.pending, None
            sim.step(self.tick, self.applied)
            self.ticks += 1
        return enc.position / self.host_cpu, enc.velocity * (1.0 / self.tick) / self.host_cpu

    def command(self, u: np.ndarray) -> None:
        """The output for the next servo tick, through the DAC."""
        self.pending = self.amps.tau_from_percent(100.0 * u / self.amps.output_scale)


@dataclass
class BatchResult:
    """R Monte Carlo runs of one controller: per-run RMSE and which runs diverged."""

    controller: str
    rmse: np.ndarray  # (R, n), NaN for diverged runs
    diverged: np.ndarray  # (R,) bool


#: A Monte Carlo study runs in parts of at most this many runs, each part in its own process
#: when there are cores for it. numpy's cost on arrays of tens of runs is per call, not per
#: element, so a part of 128 runs steps almost as fast as one of 32: split only big studies.
#: The parts depend on the run count only, never on the machine, so a seed gives the same
#: numbers on any machine (runs in one part share its steps split at bath-entry instants).
MAX_PART = 128


def study_parts(runs: int) -> list[slice]:
    """The runs of each part of a ``runs``-run Monte Carlo study."""
    count = max(1, math.ceil(runs / MAX_PART))
    edges = [round(i * runs / count) for i in range(count + 1)]
    return [slice(a, b) for a, b in itertools.pairwise(edges)]


def simulate_batch(
    cfg: Any,
    controller: str | None = None,
    *,
    runs: int,
    duration: float | None = None,
    seed: int | None = None,
    asymmetry_spread: float = 0.0,
    progress: Progress | None = None,
    workers: int | None = None,
) -> BatchResult:
    """``runs`` variations of the plant (load ±40 %, friction ×0.5–2, disturbance phases;
    with ``asymmetry_spread`` also differences between the sides, ``hil_sim.batch``).

    The parts of :func:`study_parts` run on up to ``workers`` processes (default: one per
    core); this process takes the first part and reports its progress.
    """
    name = controller or cfg.controller.name
    parts = study_parts(runs)
    workers = min(len(parts), os.cpu_count() or 1) if workers is None else max(1, workers)
    if workers == 1:
        results = [
            _simulate_part(cfg, name, runs, part, duration, seed, asymmetry_spread,
                           None if progress is None else _scaled(progress, i, len(parts)))
            for i, part in enumerate(parts)
        ]
    else:
        context = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else None)
        with ProcessPoolExecutor(max_workers=workers - 1, mp_context=context) as pool:
            rest = [pool.submit(_simulate_part, cfg, name, runs, part, duration, seed,
                                asymmetry_spread, None)
                    for part in parts[1:]]
            results = [_simulate_part(cfg, name, runs, parts[0], duration, seed,
                                      asymmetry_spread, progress)]
            results += [future.result() for future in rest]
    rmse = np.concatenate([r[0] for r in results])
    alive = np.concatenate([r[1] for r in results])
    rmse[~alive] = math.nan
    return BatchResult(controller=name, rmse=rmse, diverged=~alive)


def _scaled(progress: Progress, index: int, count: int) -> Progress:
    return lambda fraction: progress((index + fraction) / count)


def _simulate_part(cfg: Any, name: str, runs: int, rows: slice, duration: float | None,
                   seed: int | None, asymmetry_spread: float,
                   progress: Progress | None) -> tuple[np.ndarray, np.ndarray]:
    """RMSE (r, n) and which runs stayed alive (r,) for runs ``rows`` of the study."""
    traj = trajectory_from_config(cfg)
    duration = traj.duration if duration is None else duration
    dt, q0, dq0, gains = _setup(cfg, name, traj)
    plant = BatchPlant(cfg.machine, cfg.plant, runs, seed, asymmetry_spread=asymmetry_spread,
                       rows=rows)
    model = plant.nominal_model()
    ctrl = BatchController(make_controller(name, cfg.n_joints, model, dt, **gains), plant.runs,
                           model)
    sim = PlantSim(plant, q0, dq0, method=PLANT_METHOD)
    _, bound = _limits(cfg)
    n = cfg.n_joints
    qd, dqd, ddqd = np.empty(n), np.empty(n), np.empty(n)
    tally = ErrorTally(plant.runs, n)
    steps = _steps(duration, dt)
    # A diverging run turns NaN/inf without disturbing the others (every operation is per
    # run); the tally finds it at the end.
    with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
        for k in range(steps):
            t = k * dt
            traj.sample_into(t, qd, dqd, ddqd)
            q, dq = sim.q, sim.dq
            tally.add(q - qd)
            # The model's kernel goes along with the plant's at this state: one array call.
            u = ctrl.step(t, q, dq, qd, dqd, ddqd, plant.model_terms(sim.x, model.params))
            sim.step(dt, u)
            if progress is not None and k % 500 == 0:
                progress(k / steps)
    if progress is not None:
        progress(1.0)
    return tally.rmse(steps), tally.survivors(bound, u)


class ErrorTally:
    """Per run and joint: the running sum of e² and the largest |e| (NaN once e was NaN)."""

    def __init__(self, runs: int, n: int) -> None:
        self.squares = np.zeros((runs, n))
        self.worst = np.zeros((runs, n))

    def add(self, e: np.ndarray) -> None:
        """Count one step's errors, shape (runs, n)."""
        self.squares += e * e
        np.maximum(self.worst, np.abs(e), out=self.worst)  # maximum propagates NaN

    def survivors(self, bound: np.ndarray, last_u: np.ndarray) -> np.ndarray:
        """Which runs kept every |e| below ``bound`` (per joint) at every step and ended with
        a finite input ``last_u`` (runs, n) (one no later error could show), shape (runs,)."""
        return np.all(self.worst < bound, axis=1) & np.isfinite(last_u).all(axis=1)

    def rmse(self, steps: int) -> np.ndarray:
        """RMSE per run and joint over ``steps`` steps."""
        return np.sqrt(self.squares / steps)
