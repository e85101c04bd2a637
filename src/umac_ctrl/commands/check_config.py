"""``umac-ctrl check-config FILE``: validate a config and say exactly what is wrong."""

from __future__ import annotations

import argparse

from umac_ctrl.config import Config, load_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``check-config``."""
    parser.add_argument("file", metavar="FILE", help="the YAML config file to validate")


def summary(cfg: Config) -> str:
    """One line on what the config runs: controller, joints, rate, transport, trajectory."""
    return (
        f"controller {cfg.controller.name}, {cfg.n_joints} joints, "
        f"loop {cfg.loop.rate_hz:g} Hz, transport {cfg.transport.url} "
        f"(target {cfg.transport.target}), trajectory {cfg.trajectory.kind}"
    )


def run(args: argparse.Namespace) -> int:
    """Print ``ok: FILE`` and a summary; problems surface as ``ConfigError`` (exit 2)."""
    cfg = load_config(args.file)
    print(f"ok: {args.file}")
    print(summary(cfg))
    return 0
