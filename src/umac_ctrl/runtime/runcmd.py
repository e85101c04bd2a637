"""What the ``dry-run`` and ``run`` commands share: options, config, status line, output."""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from umac_ctrl.config import CONTROLLERS, default_config_path, load_config, override
from umac_ctrl.errors import UsageError
from umac_ctrl.logs.live_address import parse_live, require_sdk
from umac_ctrl.runtime.service import RunResult

if TYPE_CHECKING:
    from umac_ctrl.config import Config


def add_common_arguments(parser: argparse.ArgumentParser, *, default_config: bool) -> None:
    """--config, --controller, --duration, --rate, --log, --live, --json."""
    parser.add_argument("--config", type=Path, required=not default_config,
                        help="config file" + (" (default: the packaged emulator.yaml)"
                                              if default_config else ""))
    parser.add_argument("--controller", choices=CONTROLLERS,
                        help="control law (default: controller.name of the config)")
    parser.add_argument("--duration", type=float, metavar="T",
                        help="seconds to run (default: the whole trajectory)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="loop rate, overrides loop.rate_hz (lower it for slow links)")
    parser.add_argument("--log", type=Path, metavar="PATH",
                        help="MCAP log file (default: <logging.dir>/<timestamp>-<controller>.mcap)")
    parser.add_argument("--live", nargs="?", const=True, metavar="[HOST:]PORT",
                        help="serve the run live to Foxglove (default 127.0.0.1:8765; "
                             "overrides logging.live; needs pip install '.[live]')")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def check_live(cfg: Config, command: str) -> None:
    """Refuse live streaming without the SDK or without a log; warn of a non-loopback host."""
    live = cfg.logging.live
    if live is None:
        return
    require_sdk()
    if not cfg.logging.enabled:
        raise UsageError(f"{cfg.source}: logging.enabled is false: live streaming serves the "
                         "run log's channels, so it needs the log")
    if not live.loopback:
        print(f"umac-ctrl {command}: warning: live stream on {live}, not loopback: anyone who "
              "can reach this host can watch the run", file=sys.stderr)


def load(args: argparse.Namespace):
    """The config named by ``args`` with the command-line overrides applied."""
    cfg = load_config(args.config or default_config_path())
    if args.controller:
        cfg = override(cfg, "controller.name", args.controller)
    if args.rate is not None:
        cfg = override(cfg, "loop.rate_hz", args.rate)
    if args.live is not None:
        try:
            cfg = override(cfg, "logging.live", str(parse_live(args.live)))
        except ValueError as exc:
            raise UsageError(f"--live: {exc}") from None
    check_live(cfg, args.command)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration: expected a positive number of seconds, got {args.duration}")
    return cfg


def status_printer(enabled: bool):
    """A once-a-second live status line on stderr when it is a terminal, else None."""
    if not enabled or not sys.stderr.isatty():
        return None

    def show(s: dict) -> None:
        lat = s["lateness_us"]
        sys.stderr.write(
            f"\r{s['cycles']:>7d} cycles  {s['achieved_hz']:7.1f} Hz  missed {s['missed']:<5d} "
            f"late p99 {lat['p99']:7.1f} us  max {lat['max']:8.1f} us  "
            f"comm fail {s['comm_failures']:<4d}"
        )
        sys.stderr.flush()

    return show


def _num(x):
    """JSON has no NaN/inf: those become null."""
    return x if isinstance(x, int | float) and math.isfinite(x) else None


def to_json(result: RunResult, cfg: Config) -> dict:
    """The ``--json`` object of a dry-run/run (docs/DESIGN.md "Command line")."""
    loop = result.loop
    lat = loop.get("lateness_us", {})
    return {
        "controller": result.controller,
        "uncertainty_scale": cfg.plant.uncertainty_scale if cfg.plant is not None else None,
        "joints": [{k: _num(v) if k != "name" else v for k, v in j.items()}
                   for j in result.joints],
        "diverged": result.diverged,
        "log": str(result.log) if result.log is not None else None,
        "loop": {
            "rate_hz": cfg.loop.rate_hz,
            "cycles": loop.get("cycles", 0),
            "missed": loop.get("missed", 0),
            "lateness_us": {k: _num(lat.get(k, 0.0)) for k in ("p50", "p99", "max")},
            # Where a cycle's time goes: the exchange's round trip and the computation after it.
            **{name: {k: _num(loop.get(name, {}).get(k, 0.0)) for k in ("p50", "p99", "max")}
               for name in ("rtt_us", "compute_us")},
            "round_trips_per_cycle": loop.get("round_trips_per_cycle", 0.0),
            "comm_failures": loop.get("comm_failures", 0),
            "saturated_cycles": loop.get("saturated_cycles", 0),
        },
        "realtime": result.realtime,
        "stop_reason": result.stop_reason,
    }


def _fmt(x) -> str:
    # A metric with no data (MASSE of a run shorter than t_ss) is NaN or None: show "-".
    if x is None or (isinstance(x, float) and math.isnan(x)):
        return "-"
    return f"{x:.4g}" if isinstance(x, float) else str(x)


def table(result: RunResult, cfg: Config) -> str:
    """The human-readable result: metrics per joint and the loop statistics."""
    lines = [f"controller {result.controller}   stop: {result.stop_reason}"]
    if result.identity:
        lines.append(f"controller link: {result.identity}")
    if result.joints:
        lines.append(f"{'joint':<16}{'RMSE':>12}{'MASSE':>12}{'MASSE ex tank':>15}"
                     f"{'conv. time s':>14}")
        for j in result.joints:
            lines.append(f"{j['name']:<16}{_fmt(j['rmse']):>12}{_fmt(j['masse']):>12}"
                         f"{_fmt(j.get('masse_ex_tank')):>15}"
                         f"{_fmt(j.get('convergence_time')):>14}")
    loop = result.loop
    if loop:
        lat = loop["lateness_us"]
        lines.append(
            f"loop: {cfg.loop.rate_hz:g} Hz, {loop['cycles']} cycles, {loop['missed']} missed "
            f"({100 * loop['missed_fraction']:.2f} %), lateness p50 {lat['p50']:.1f} / "
            f"p99 {lat['p99']:.1f} / max {lat['max']:.1f} us, "
            f"round trips per cycle {loop['round_trips_per_cycle']:.3f}, "
            f"comm failures {loop['comm_failures']}, saturated cycles {loop['saturated_cycles']}"
        )
        rtt, comp = loop["rtt_us"], loop["compute_us"]
        lines.append(
            f"loop time per cycle: round trip p50 {rtt['p50']:.1f} / p99 {rtt['p99']:.1f} / "
            f"max {rtt['max']:.1f} us, compute p50 {comp['p50']:.1f} / p99 {comp['p99']:.1f} / "
            f"max {comp['max']:.1f} us"
        )
    for refused in result.realtime.get("refused", []):
        lines.append(f"real-time measure refused: {refused}")
    if result.log is not None:
        lines.append(f"log: {result.log}")
    return "\n".join(lines)


def finish(args: argparse.Namespace, result: RunResult, cfg: Config) -> int:
    """Print the result (table or JSON) and return the exit code."""
    if sys.stderr.isatty():
        sys.stderr.write("\n")
    if args.json:
        print(json.dumps(to_json(result, cfg)))
    else:
        print(table(result, cfg))
    return result.exit_code
