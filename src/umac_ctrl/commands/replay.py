"""``umac-ctrl replay LOG.mcap``: re-run the controller on a logged run and compare outputs;
with ``--live``, play the log back to Foxglove instead (as ``umac-ctrl log serve``)."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import numpy as np

from umac_ctrl import __version__
from umac_ctrl.cli import EXIT_FAILED, EXIT_OK
from umac_ctrl.commands.log import add_live_arguments, serve
from umac_ctrl.errors import UsageError
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.replay import ReplayResult, replay
from umac_ctrl.logs.runinfo import log_metrics, logged_config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("log", type=Path, metavar="LOG.mcap")
    parser.add_argument("--controller", metavar="NAME",
                        help="replay another controller (an open-loop counterfactual)")
    parser.add_argument("--gains", type=Path, metavar="FILE",
                        help="YAML/JSON gain overrides (an open-loop counterfactual)")
    parser.add_argument("--json", action="store_true", help="one JSON object on stdout")
    add_live_arguments(parser, default=None)  # --live: as `umac-ctrl log serve`, no replay


def version_note(result: ReplayResult) -> str | None:
    """Why a log of another umac_ctrl version may not replay bit for bit, if it is one."""
    if result.identical or result.counterfactual or result.written_by == __version__:
        return None
    return (f"the log was written by umac_ctrl {result.written_by}, this is {__version__}: "
            "a controller that computes in another order differs in the last bits")


def run(args: argparse.Namespace) -> int:
    if args.live is not None:
        if args.controller or args.gains or args.json:
            raise UsageError("--live plays the log as it is: it takes no --controller, "
                             "--gains or --json")
        return serve(args.log, args.live, args.speed)
    if args.speed != 1.0:
        raise UsageError("--speed is the pace of --live: without it, replay runs as fast as "
                         "it can")
    log = read_log(args.log)
    result = replay(log, args.controller, args.gains)
    cfg = logged_config(log)
    joints = log_metrics(log, cfg)
    ok = result.identical or result.counterfactual
    if args.json:
        diverged = not np.isfinite(log.state["e"]).all()
        print(json.dumps({
            "log": str(log.path),
            "uncertainty_scale": None if cfg is None else cfg.plant.uncertainty_scale,
            "joints": [{"name": j["name"], "rmse": j["rmse"], "masse": j["masse"]}
                       for j in joints],
            "diverged": diverged, **result.to_json()}))
        return EXIT_OK if ok else EXIT_FAILED
    speed = result.to_json()["speed_x"]
    how = "all at once" if result.method == "sequence" else "cycle by cycle"
    print(f"{log.path}: replayed {result.cycles} cycles of {result.controller} {how} "
          f"in {result.replay_s:.3f} s ({speed:.0f}x real time)" if speed else
          f"{log.path}: replayed {result.cycles} cycles of {result.controller} {how}")
    if result.counterfactual:
        print(f"open-loop counterfactual: the logged measurements of the {result.logged_controller}"
              " run are fed to this controller; the plant did not react to its outputs")
    if result.gap_at is not None:
        print(f"cycle {result.gap_at} is missing from the log (dropped); compared up to it")
    diff = result.first_difference
    if diff is None:
        print("outputs bit-identical: max_abs_deviation 0.0")
    else:
        print(f"max_abs_deviation {result.max_abs_deviation!r}; first difference at cycle "
              f"{diff.cycle} (t = {diff.t!r} s), {diff.field}[{diff.joint}]: logged "
              f"{diff.logged!r}, replayed {diff.replayed!r}")
        note = version_note(result)
        if note:
            print(note)
    return EXIT_OK if ok else EXIT_FAILED
