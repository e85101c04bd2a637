"""What replay and report derive from a log's ``run`` metadata: its config and its metrics."""

from __future__ import annotations

from typing import Any

from umac_ctrl.config import Config, config_from_text
from umac_ctrl.control.metrics import tracking_metrics
from umac_ctrl.logs.reader import RunLog

# Metric windows when a log carries no config (docs/CONTROL.md "Metrics" defaults).
DEFAULT_T_SS = 3.0
DEFAULT_TANK_WINDOW = (3.8, 6.0)
DEFAULT_THRESHOLD = 1e-3


def logged_config(log: RunLog) -> Config | None:
    """The run's validated config from the log, or None if the log has none."""
    text = log.run.get("config_yaml")
    if text is None:
        return None
    return config_from_text(text, log.run.get("config_source", f"{log.path}:config_yaml"))


def metric_windows(cfg: Config | None) -> tuple[float, tuple[float, float], Any]:
    """(t_ss, tank_window, convergence threshold) of the run's config, or the defaults."""
    if cfg is None:
        return DEFAULT_T_SS, DEFAULT_TANK_WINDOW, DEFAULT_THRESHOLD
    traj = cfg.trajectory
    return traj.t_ss, tuple(traj.tank_window), list(traj.convergence_threshold)


def log_metrics(log: RunLog, cfg: Config | None) -> list[dict]:
    """Per-joint tracking metrics (control.metrics.tracking_metrics) of the logged errors."""
    t_ss, tank, threshold = metric_windows(cfg)
    return tracking_metrics(log.state["t"], log.state["e"], log.joint_names, t_ss, tank,
                            threshold)
