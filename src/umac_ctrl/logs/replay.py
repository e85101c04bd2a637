"""Replay: feed a log's measurements and references through a fresh controller.

By default the controller is rebuilt exactly as logged (name, period, resolved gains, initial
state, nominal model), so every output must come out bit-identical. It first takes all cycles
at once (``Controller.sequence``, bit for bit what the steps give, many times faster); only if
that does not reproduce the log, or does not apply, does it step cycle by cycle, and the steps'
verdict is the one reported. With another controller or gains it is an open-loop
counterfactual, always stepped: the logged plant did not react to the new outputs.
Cycles with ``comm_fail`` set or all-NaN ``u_raw`` are skipped (the loop did not step the
controller on them); the comparison ends at the first cycle missing from the log (a dropped
row breaks the chain of controller states).
"""

from __future__ import annotations

import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import Any

import numpy as np
import yaml

from umac_ctrl.config import Config, controller_kwargs
from umac_ctrl.control import IdentityModel, make_controller
from umac_ctrl.errors import UsageError
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.meta import decode_gains, decode_state
from umac_ctrl.logs.reader import RunLog
from umac_ctrl.logs.runinfo import logged_config

COMPARED = ("u_raw", "s", "w", "fhat", "wnorm")  # the controller's outputs in the log


@dataclass(frozen=True)
class Difference:
    """The first output that differs: cycle, nominal time, joint, field, both values."""

    cycle: int
    t: float
    joint: str
    field: str
    logged: float
    replayed: float


@dataclass(frozen=True)
class ReplayResult:
    """Outcome of a replay. ``max_abs_deviation`` is over every compared output."""

    controller: str
    logged_controller: str
    counterfactual: bool
    cycles: int  # cycles stepped and compared
    max_abs_deviation: float
    first_difference: Difference | None
    gap_at: int | None  # first cycle missing from the log, if any
    replay_s: float  # wall time of the controller's computation
    duration_s: float  # nominal time covered
    method: str  # "sequence" (all cycles at once) or "steps" (cycle by cycle)
    written_by: str  # the umac_ctrl version that wrote the log ("unknown" if not recorded)

    @property
    def identical(self) -> bool:
        return self.first_difference is None

    def to_json(self) -> dict[str, Any]:
        out = asdict(self)
        out["identical"] = self.identical
        out["speed_x"] = self.duration_s / self.replay_s if self.replay_s > 0 else None
        return out


def load_gains_file(path: Path, controller: str) -> dict[str, Any]:
    """Gain overrides from a YAML/JSON mapping (``{k1: 2.0, …}``, or ``{<controller>: {…}}``
    as in a config's controller section). Lists become float arrays."""
    try:
        data = yaml.safe_load(Path(path).read_text())
    except OSError as exc:
        raise UsageError(f"{path}: cannot read gains: {exc.strerror or exc}") from exc
    except yaml.YAMLError as exc:
        raise UsageError(f"{path}: not YAML/JSON: {str(exc).splitlines()[0]}") from exc
    if isinstance(data, Mapping) and isinstance(data.get(controller), Mapping):
        data = data[controller]
    if not isinstance(data, Mapping):
        raise UsageError(f"{path}: expected a mapping of gain names to values")
    return {str(k): np.array(v, dtype=float) if isinstance(v, list) else v
            for k, v in data.items()}


def _model(log: RunLog, cfg: Config | None):
    kind = log.run.get("model", "nominal")
    if kind == "identity":
        return IdentityModel(log.n_joints)
    if kind != "nominal":
        raise LogError(f"{log.path}: unknown model {kind!r} in the run metadata")
    if cfg is None:
        raise LogError(f"{log.path}: the run's config is missing; cannot rebuild the nominal model")
    from umac_ctrl.mechanism import NominalModel

    return NominalModel(cfg.machine.geometry, cfg.machine.masses)


def controller_from_log(log: RunLog, controller: str | None = None,
                     gains_file: Path | None = None):
    """The controller to replay and whether it is a counterfactual (see module docstring)."""
    run = log.run
    missing = [k for k in ("controller", "controller_dt", "controller_gains", "controller_state")
               if k not in run]
    if missing:
        raise LogError(f"{log.path}: no {', '.join(missing)} in the run metadata; replay needs "
                       "a log written with umac_ctrl.logs.meta.run_metadata")
    cfg = logged_config(log)
    logged = run["controller"]
    name = controller or logged
    counterfactual = name != logged or gains_file is not None
    if name == logged:
        gains = decode_gains(run["controller_gains"])
    else:
        gains = controller_kwargs(cfg, name) if cfg is not None else {}
    if gains_file is not None:
        gains.update(load_gains_file(gains_file, name))
    try:
        ctrl = make_controller(name, log.n_joints, _model(log, cfg), float(run["controller_dt"]),
                               **gains)
        if not counterfactual:
            ctrl.load_state(decode_state(run["controller_state"]))
    except ValueError as exc:
        raise UsageError(str(exc)) from exc
    return ctrl, counterfactual


def replay(log: RunLog, controller: str | None = None,
           gains_file: Path | None = None) -> ReplayResult:
    """Step a fresh controller over the logged cycles and compare its outputs with the log."""
    ctrl, counterfactual = controller_from_log(log, controller, gains_file)
    st, lp = log.state, log.loop
    cycles = st["cycle"]
    # The cycle index also jumps where the scheduler skipped a late deadline; the controller
    # was stepped once per logged row there, so only rows the logger dropped break the chain.
    # Where the drop count is unknown (a repaired log), every jump is taken as a drop.
    drops = (log.summary or {}).get("drops")
    gaps = (np.flatnonzero(cycles != cycles[0] + np.arange(len(cycles)))
            if len(cycles) and drops != 0 else [])
    end = int(gaps[0]) if len(gaps) else len(cycles)
    gap_at = int(cycles[0] + end) if len(gaps) else None
    stepped = (lp["comm_fail"][:end] == 0) & ~np.isnan(log.control["u_raw"][:end]).all(axis=1)
    rows = np.flatnonzero(stepped)
    if not counterfactual:
        start = time.perf_counter()
        found = ctrl.sequence(*(st[k][rows] for k in ("q", "dq", "q_ref", "dq_ref", "ddq_ref")))
        elapsed = time.perf_counter() - start
        if found is not None:
            out = {name: found["u" if name == "u_raw" else name] for name in COMPARED}
            result = _compare(log, ctrl.name, counterfactual, rows, out, elapsed, gap_at,
                              "sequence")
            if result.identical:
                return result
    t, q, dq = st["t"], st["q"], st["dq"]
    q_ref, dq_ref, ddq_ref = st["q_ref"], st["dq_ref"], st["ddq_ref"]
    out = {name: np.empty((len(rows), log.n_joints)) for name in COMPARED}
    u_out, terms = out["u_raw"], ctrl.terms
    term_out = [(out[name], getattr(terms, name)) for name in COMPARED[1:]]
    start = time.perf_counter()
    for i, k in enumerate(rows.tolist()):
        try:
            u_out[i] = ctrl.step(t[k], q[k], dq[k], q_ref[k], dq_ref[k], ddq_ref[k])
        except ValueError as exc:
            raise LogError(f"{log.path}: cycle {int(cycles[k])}: the controller refused the "
                           f"logged input: {exc}") from exc
        for dest, src in term_out:
            dest[i] = src
    elapsed = time.perf_counter() - start
    return _compare(log, ctrl.name, counterfactual, rows, out, elapsed, gap_at, "steps")


def _compare(log: RunLog, name: str, counterfactual: bool, rows: np.ndarray,
             out: dict[str, np.ndarray], elapsed: float, gap_at: int | None,
             method: str) -> ReplayResult:
    first: tuple[int, int, str] | None = None  # (row, joint, field)
    worst = 0.0
    for field_name in COMPARED:
        logged = log.control[field_name][rows]
        replayed = out[field_name]
        same = (logged == replayed) | (np.isnan(logged) & np.isnan(replayed))
        if same.all():
            continue
        with np.errstate(invalid="ignore"):
            dev = np.where(same, 0.0, np.abs(logged - replayed))
        worst = max(worst, float(np.nan_to_num(dev, nan=np.inf).max()))
        r, j = np.unravel_index(int(np.argmax(~same.ravel())), same.shape)
        if first is None or (r, COMPARED.index(field_name)) < (first[0], COMPARED.index(first[2])):
            first = (int(r), int(j), field_name)
    diff = None
    if first is not None:
        r, j, field_name = first
        k = int(rows[r])
        diff = Difference(cycle=int(log.state["cycle"][k]), t=float(log.state["t"][k]),
                          joint=log.joint_names[j], field=field_name,
                          logged=float(log.control[field_name][k, j]),
                          replayed=float(out[field_name][r, j]))
    t = log.state["t"][rows]
    duration = float(t[-1] - t[0]) + float(log.run.get("controller_dt", 0.0)) if len(t) else 0.0
    return ReplayResult(controller=name, logged_controller=log.run["controller"],
                        counterfactual=counterfactual, cycles=len(rows), max_abs_deviation=worst,
                        first_difference=diff, gap_at=gap_at, replay_s=elapsed,
                        duration_s=duration, method=method,
                        written_by=log.metadata.get("environment", {}).get("umac_ctrl", "unknown"))
