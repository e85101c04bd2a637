"""Compose one run from a config: controller, trajectory, log, link, service.

The commands (``dry-run``, ``run``) and the stepped full-stack runs all go through
:func:`run_session`, so they differ only in the clock, the URL and the expected target.
"""

from __future__ import annotations

import datetime as _dt
import importlib.resources
import sys
from collections.abc import Callable
from pathlib import Path
from typing import TYPE_CHECKING

from umac_ctrl.config import controller_kwargs
from umac_ctrl.control import make_controller
from umac_ctrl.logs import RunLogger
from umac_ctrl.logs.meta import run_metadata
from umac_ctrl.mechanism import NominalModel
from umac_ctrl.pmac import Pmac, PmacCommError, open_transport
from umac_ctrl.pmac.programs import ProgramLine, preprocess_file, watchdog_defines
from umac_ctrl.runtime.clock import Clock, MonotonicClock
from umac_ctrl.runtime.service import ControlService, RunResult
from umac_ctrl.trajectory import trajectory_from_config

if TYPE_CHECKING:
    from umac_ctrl.config import Config


def controller_from_config(cfg: Config):
    """The configured controller on the machine's nominal model, at the loop period."""
    model = NominalModel(cfg.machine.geometry, cfg.machine.masses)
    return make_controller(cfg.controller.name, cfg.n_joints, model, 1.0 / cfg.loop.rate_hz,
                           **controller_kwargs(cfg))


def default_log_path(cfg: Config, now: _dt.datetime | None = None) -> Path:
    """``<logging.dir>/<UTC timestamp>-<controller>.mcap`` (relative dirs: to the CWD)."""
    now = now or _dt.datetime.now(_dt.UTC)
    return Path(cfg.logging.dir) / f"{now:%Y%m%dT%H%M%S}-{cfg.controller.name}.mcap"


def watchdog_program(cfg: Config) -> list[ProgramLine] | None:
    """The packaged watchdog PLC preprocessed for ``cfg.safety`` (None: not downloaded)."""
    safety = cfg.safety
    if not safety.download_watchdog:
        return None
    path = importlib.resources.files("umac_ctrl") / "firmware" / "watchdog.pmc"
    return preprocess_file(str(path), watchdog_defines(
        plc=safety.watchdog_plc, heartbeat_var=safety.heartbeat_var,
        echo_var=safety.heartbeat_echo_var, timeout_ms=safety.watchdog_timeout_ms))


def wall_clock(cfg: Config) -> MonotonicClock:
    """The loop's real clock with the configured spin before each deadline."""
    return MonotonicClock(spin_ns=cfg.loop.spin_us * 1000)


def run_session(
    cfg,
    url: str,
    *,
    expect_emulator: bool,
    clock: Clock | None = None,
    duration: float | None = None,
    log_path: Path | None = None,
    sim_peer=None,
    realtime: bool = True,
    on_stats: Callable[[dict], None] | None = None,
) -> RunResult:
    """Run the configured controller over ``url`` and return what happened.

    Logging follows ``cfg.logging.enabled``; ``log_path`` defaults to :func:`default_log_path`.
    With ``cfg.logging.live`` the log's writer process serves the run to Foxglove clients too;
    its URL is printed on stderr.
    """
    clock = clock or wall_clock(cfg)
    controller = controller_from_config(cfg)
    trajectory = trajectory_from_config(cfg)
    watchdog = watchdog_program(cfg)
    logger = None
    if cfg.logging.enabled:
        log_path = Path(log_path) if log_path is not None else default_log_path(cfg)
        log_path.parent.mkdir(parents=True, exist_ok=True)
        logger = RunLogger.start(
            log_path, n_joints=cfg.n_joints, joint_names=[j.name for j in cfg.machine.joints],
            metadata=run_metadata(controller, config=cfg),
            attachments={"watchdog.pmc": "\n".join(ln.text for ln in watchdog).encode()}
            if watchdog else {},
            queue_size=cfg.logging.queue_size,
            flush_interval_s=cfg.logging.flush_interval_s, chunk_size=cfg.logging.chunk_size,
            clock=lambda: clock.now_ns() * 1e-9, live=cfg.logging.live,
        )
        if logger.live_url:
            print(f"live: {logger.live_url} (Foxglove: open connection, Foxglove WebSocket)",
                  file=sys.stderr, flush=True)
    try:
        try:
            transport = open_transport(url, timeout_s=cfg.transport.timeout_ms * 1e-3,
                                       retries=cfg.transport.retries, sim_peer=sim_peer)
        except PmacCommError as exc:
            reason = f"cannot reach the controller at {url}: {exc}"
            if logger is not None:
                logger.close(reason)
            return RunResult(controller=controller.name, stop_reason=reason, completed=False,
                             aborted=False, log=log_path if logger is not None else None)
        pmac = Pmac(transport)
        try:
            service = ControlService(cfg, pmac, controller, trajectory, clock=clock,
                                     logger=logger, expect_emulator=expect_emulator,
                                     duration=duration, realtime=realtime, on_stats=on_stats,
                                     watchdog=watchdog)
            result = service.run()
        finally:
            pmac.close()
    except BaseException as exc:
        # The service closes the log on every path it owns; this covers the ones before it
        # (a link that cannot be opened). close() is idempotent.
        if logger is not None:
            logger.close(f"error: {type(exc).__name__}: {exc}")
        raise
    result.log = log_path if logger is not None else None
    return result
