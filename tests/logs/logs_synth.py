"""Synthetic runs for the log tests: a real controller closing the loop on a simple plant.

The plant is one unit mass per joint (q̈ = u + d(t)) integrated by semi-implicit Euler, and
the controller is built by ``make_controller`` with ``IdentityModel``; every row is filled the
way the loop fills it and committed through a real ``RunLogger``.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from umac_ctrl.control import IdentityModel, make_controller
from umac_ctrl.control.metrics import tracking_metrics
from umac_ctrl.logs import CloseResult, RunLogger
from umac_ctrl.logs.meta import run_metadata

N = 6
NAMES = [f"joint_{i}" for i in range(N)]
DT = 1e-3
U_MAX = 40.0


def reference(t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    w = 1.0 + 0.2 * np.arange(N)
    return 0.1 * np.sin(w * t), 0.1 * w * np.cos(w * t), -0.1 * w * w * np.sin(w * t)


def start_logger(path: Path, controller, **kwargs) -> RunLogger:
    return RunLogger.start(
        path, n_joints=N, joint_names=NAMES,
        metadata=run_metadata(controller, model="identity"),
        attachments={"watchdog.pmc": b"OPEN PLC 1 CLEAR\nCLOSE\n"}, **kwargs)


def fill_and_commit(logger: RunLogger, k: int, ctrl, q: np.ndarray, dq: np.ndarray) -> np.ndarray:
    """One closed-loop cycle: step the controller on (q, dq), log the row, return u_sat."""
    lay = logger.layout
    t = k * DT
    q_ref, dq_ref, ddq_ref = reference(t)
    u = ctrl.step(t, q, dq, q_ref, dq_ref, ddq_ref)
    u_sat = np.clip(u, -U_MAX, U_MAX)
    row = logger.row()
    row[lay.cycle] = k
    row[lay.t] = t
    row[lay.t_wall] = t + 1e-6 * (k % 3)  # seconds since the start, a little late
    row[lay.q] = q
    row[lay.dq] = dq
    row[lay.q_ref] = q_ref
    row[lay.dq_ref] = dq_ref
    row[lay.ddq_ref] = ddq_ref
    row[lay.e] = q - q_ref
    row[lay.u_raw] = u
    row[lay.u_sat] = u_sat
    row[lay.out_pct] = 100.0 * u_sat / U_MAX
    terms = ctrl.terms
    row[lay.s] = terms.s
    row[lay.w] = terms.w
    row[lay.fhat] = terms.fhat
    row[lay.wnorm] = terms.wnorm
    row[lay.lateness_us] = 1.0 + (k % 7)
    row[lay.compute_us] = 20.0
    row[lay.rtt_us] = 150.0 + (k % 13)
    row[lay.saturated] = float(np.count_nonzero(u_sat != u))
    row[lay.comm_fail] = 0.0
    logger.commit()
    return u_sat


def plant_step(k: int, q: np.ndarray, dq: np.ndarray, u: np.ndarray) -> None:
    d = 0.5 * np.sin(3.0 * k * DT + np.arange(N))
    dq += DT * (u + d)
    q += DT * dq


def synthetic_run(path: Path, cycles: int, controller: str = "iftstsmc",
                  summary: dict | None = None, skip_every: int = 0, **kwargs) -> CloseResult:
    """Log a closed-loop run of ``cycles`` cycles (as fast as possible) and close it with
    its tracking metrics (windows: the defaults of docs/CONTROL.md "Metrics") in the summary. With
    ``skip_every`` = N, every N-th cycle is skipped as the scheduler skips a late deadline:
    no row, no controller step."""
    ctrl = make_controller(controller, N, IdentityModel(N), DT)
    logger = start_logger(path, ctrl, **kwargs)
    q = reference(0.0)[0] + 0.01
    dq = np.zeros(N)
    errors = np.empty((cycles, N))
    try:
        for k in range(cycles):
            errors[k] = q - reference(k * DT)[0]
            if skip_every and k % skip_every == skip_every - 1:
                continue
            plant_step(k, q, dq, fill_and_commit(logger, k, ctrl, q, dq))
            if k % 1000 == 0:
                logger.loop_stats({"cycles": k, "lateness_us": {"p50": 2.0, "max": float("inf")}})
        logger.event("info", "trajectory finished")
    finally:
        # the run's own metrics, from its own memory, as the service reports them
        metrics = tracking_metrics(np.arange(cycles) * DT, errors, NAMES, 3.0, (3.8, 6.0), 1e-3)
        result = logger.close("completed", {"metrics": metrics, **(summary or {})})
    return result
