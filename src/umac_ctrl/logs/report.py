"""``report``: figures like the paper's Figs. 4–11 and RMSE/MASSE tables of one or more runs.

Tables (``metrics.md``, ``metrics.json``; non-finite values as in the logs, e.g. ``"NaN"``
for a MASSE window the run never reached) are computed from the logged errors with
``control.metrics.tracking_metrics`` over the windows of each run's own config. Figures need
matplotlib (the ``plot`` extra); without it only the tables are written.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path

from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.reader import RunLog, read_log
from umac_ctrl.logs.runinfo import log_metrics, logged_config, metric_windows
from umac_ctrl.logs.schemas import nonfinite_safe

METRICS = (("rmse", "RMSE"), ("masse", "MASSE"),
           ("masse_ex_tank", "MASSE outside the tank-entry window"),
           ("convergence_time", "convergence time (s)"))
FIGURES = ("tracking.png", "tracking_error.png", "control_effort.png", "loop_lateness.png")
PLOT_HINT = "pip install 'umac-ctrl[plot]'"


@dataclass
class Run:
    """One log in a report, with its label, metric windows and metrics."""

    label: str
    log: RunLog
    tank_window: tuple[float, float]
    metrics: list[dict]


@dataclass(frozen=True)
class ReportResult:
    files: list[Path]
    figures: bool  # False when matplotlib is missing


def load_runs(paths: list[Path]) -> list[Run]:
    """Read every log; raises LogError for unreadable ones or logs of different joint sets."""
    runs = []
    for i, path in enumerate(paths, 1):
        log = read_log(path)
        if runs and log.joint_names != runs[0].log.joint_names:
            raise LogError(f"{path}: joints {log.joint_names} differ from those of "
                           f"{runs[0].log.path}")
        if log.cycles == 0:
            raise LogError(f"{path}: no complete cycle in the log")
        cfg = logged_config(log)
        controller = log.run.get("controller", "?")
        label = f"{path.stem} ({controller})" if len(paths) == 1 else \
            f"{i}: {path.stem} ({controller})"
        runs.append(Run(label, log, metric_windows(cfg)[1], log_metrics(log, cfg)))
    return runs


def _fmt(value: float | None) -> str:
    if value is None or (isinstance(value, float) and math.isnan(value)):
        return "—"
    return "∞" if math.isinf(value) else f"{value:.4g}"


def tables_markdown(runs: list[Run]) -> str:
    """One table per metric, runs as rows and joints as columns (the paper's Table I)."""
    names = runs[0].log.joint_names
    lines = ["# Tracking metrics", ""]
    for key, title in METRICS:
        lines += [f"## {title}", "", "| run | " + " | ".join(names) + " |",
                  "|---|" + "---:|" * len(names)]
        for run in runs:
            lines.append(f"| {run.label} | " + " | ".join(_fmt(m[key]) for m in run.metrics)
                         + " |")
        lines.append("")
    lines.append("Joint units: m for sliders, rad for wheels. Stop reasons: " + "; ".join(
        f"{run.label}: {run.log.stop_reason or 'log not closed'}" for run in runs) + ".")
    return "\n".join(lines) + "\n"


def tables_json(runs: list[Run]) -> dict:
    return {"runs": [{"label": run.label, "log": str(run.log.path),
                      "controller": run.log.run.get("controller"),
                      "stop_reason": run.log.stop_reason, "cycles": run.log.cycles,
                      "joints": run.metrics} for run in runs]}


def _grid(n: int):
    from matplotlib.figure import Figure

    ncols = min(3, n)
    nrows = math.ceil(n / ncols)
    fig = Figure(figsize=(4.2 * ncols, 2.8 * nrows), layout="constrained")
    axes = fig.subplots(nrows, ncols, squeeze=False).ravel()
    for ax in axes[n:]:
        ax.set_visible(False)
    return fig, axes


def write_figures(runs: list[Run], out: Path) -> list[Path]:
    """The four PNG figures of ``FIGURES`` in ``out``."""
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    names = runs[0].log.joint_names
    files = []

    def save(fig, name: str) -> None:
        FigureCanvasAgg(fig)
        fig.savefig(out / name, dpi=110)
        files.append(out / name)

    panels = (("tracking.png", "q", "position"), ("tracking_error.png", "e", "error e = q − q_d"),
              ("control_effort.png", "u_sat", "control effort (N, N·m)"))
    for name, key, ylabel in panels:
        fig, axes = _grid(len(names))
        for j, ax in enumerate(axes[: len(names)]):
            if key == "q":
                ref = runs[0].log.state
                ax.plot(ref["t"], ref["q_ref"][:, j], "k--", lw=1.0, label="reference")
            if key == "e":
                ax.axvspan(*runs[0].tank_window, color="tab:blue", alpha=0.12,
                           label="tank entry")
            for run in runs:
                data = run.log.control if key == "u_sat" else run.log.state
                ax.plot(run.log.state["t"], data[key][:, j], lw=0.8, label=run.label)
            ax.set_title(names[j])
            ax.set_xlabel("t (s)")
            ax.set_ylabel(ylabel)
            ax.grid(alpha=0.3)
        axes[0].legend(fontsize="small")
        save(fig, name)
    fig, axes = _grid(1)
    for run in runs:
        axes[0].hist(run.log.loop["lateness_us"], bins=100, histtype="step", label=run.label)
    axes[0].set_yscale("log")
    axes[0].set_xlabel("cycle lateness (µs)")
    axes[0].set_ylabel("cycles")
    axes[0].legend(fontsize="small")
    save(fig, FIGURES[3])
    return files


def make_report(paths: list[Path], out: Path) -> ReportResult:
    """Write the tables and (with matplotlib) the figures of ``paths`` into ``out``."""
    runs = load_runs(paths)
    try:
        out.mkdir(parents=True, exist_ok=True)
        files = [out / "metrics.md", out / "metrics.json"]
        files[0].write_text(tables_markdown(runs))
        files[1].write_text(json.dumps(nonfinite_safe(tables_json(runs)), indent=2,
                                       allow_nan=False) + "\n")
    except OSError as exc:
        raise LogError(f"{out}: cannot write the report: {exc.strerror or exc}") from exc
    try:
        import matplotlib  # noqa: F401 - only to learn whether figures are possible
    except ImportError:
        return ReportResult(files, figures=False)
    return ReportResult(files + write_figures(runs, out), figures=True)
