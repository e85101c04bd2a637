"""`umac-ctrl run`: the controller against the real UMAC.

Refuses a config whose transport.target is the emulator, and a controller whose TYPE reply
says EMULATED; asks for confirmation unless --yes. Exit codes as for dry-run.
"""

from __future__ import annotations

import argparse
import sys
from typing import TYPE_CHECKING

from umac_ctrl.errors import UsageError
from umac_ctrl.runtime.preflight.store import warn_above_preflight
from umac_ctrl.runtime.runcmd import add_common_arguments, finish, load, status_printer
from umac_ctrl.runtime.session import run_session

if TYPE_CHECKING:
    from umac_ctrl.config import Config


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, default_config=False)
    parser.add_argument("--yes", action="store_true",
                        help="do not ask for confirmation before the machine moves")


def confirm(cfg: Config) -> bool:
    """Ask on the terminal; anything but 'yes' declines (so does a closed stdin)."""
    joints = ", ".join(f"#{j.motor} {j.name}" for j in cfg.machine.joints)
    sys.stderr.write(
        f"umac-ctrl run: about to drive {joints} through {cfg.transport.url} with "
        f"{cfg.controller.name} at {cfg.loop.rate_hz:g} Hz.\n"
        "The machine will move. Type 'yes' to start: "
    )
    sys.stderr.flush()
    answer = sys.stdin.readline()
    return answer.strip().lower() == "yes"


def run(args: argparse.Namespace) -> int:
    cfg = load(args)
    if cfg.transport.target != "umac":
        raise UsageError(f"{cfg.source}: transport.target is {cfg.transport.target!r}: run drives "
                         "only the real UMAC (use `umac-ctrl dry-run` for the emulator)")
    warn_above_preflight(cfg, cfg.transport.url, "run")
    if not args.yes and not confirm(cfg):
        raise UsageError("not confirmed; nothing was sent to the controller")
    result = run_session(cfg, cfg.transport.url, expect_emulator=False, duration=args.duration,
                         log_path=args.log, on_stats=status_printer(not args.json))
    return finish(args, result, cfg)
