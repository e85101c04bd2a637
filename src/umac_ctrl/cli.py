"""The `umac-ctrl` command line: a thin dispatcher over ``umac_ctrl.commands``.

Each command lives in its own module with ``add_arguments(parser)`` and ``run(args) -> int``.
Only the module of the command being run is imported, so a command's heavy dependencies (the
emulator, matplotlib, …) cost nothing to the others.
"""

from __future__ import annotations

import argparse
import importlib
import os
import sys

from umac_ctrl import __version__
from umac_ctrl.errors import ConfigError, UsageError

# name -> (module under umac_ctrl.commands, one-line help)
COMMANDS: dict[str, tuple[str, str]] = {
    "dry-run": ("dry_run", "run the electro-coating cycle on the embedded emulator (the main job)"),
    "run": ("run", "run the controller against the real UMAC"),
    "simulate": ("simulate", "controller + plant in-process, as fast as possible"),
    "emulator": ("emulator", "serve the PMAC emulator over TCP, UDP and a pseudo-terminal"),
    "download": ("download", "download a PMAC program/PLC and verify it"),
    "term": ("term", "a guarded PMAC terminal"),
    "replay": ("replay", "re-run a controller on a logged run"),
    "report": ("report", "PNG plots and RMSE/MASSE tables of one or more runs"),
    "log": ("log", "inspect and repair MCAP run logs"),
    "check-config": ("check_config", "validate a config file"),
    "bounds": ("bounds", "fixed-time figures of a controller's gain set"),
    "bench": ("bench", "run every benchmark and print one table"),
    "preflight": ("preflight", "read-only check: will this PC and link hold the loop's rate?"),
}

EXIT_OK = 0
EXIT_FAILED = 1
EXIT_USAGE = 2


def _command_module(name: str):
    return importlib.import_module(f"umac_ctrl.commands.{COMMANDS[name][0]}")


def build_parser(selected: str | None) -> tuple[argparse.ArgumentParser, object | None]:
    """The top-level parser; only ``selected``'s module is imported to add its arguments."""
    parser = argparse.ArgumentParser(
        prog="umac-ctrl",
        description="IFTSTSMC controller service for the Turbo PMAC2/UMAC electro-coating "
        "conveyor, with a software-in-the-loop emulator.",
    )
    parser.add_argument("--version", action="version", version=f"umac-ctrl {__version__}")
    sub = parser.add_subparsers(dest="command", metavar="COMMAND", required=True)
    module = None
    for name, (_, help_text) in COMMANDS.items():
        sp = sub.add_parser(name, help=help_text, description=help_text)
        if name == selected:
            module = _command_module(name)
            module.add_arguments(sp)
    return parser, module


def main(argv: list[str] | None = None) -> int:
    """Entry point of the console script; returns the process exit code."""
    argv = sys.argv[1:] if argv is None else argv
    selected = next((a for a in argv if not a.startswith("-")), None)
    if selected not in COMMANDS:
        selected = None
    parser, module = build_parser(selected)
    args = parser.parse_args(argv)
    try:
        code = int(module.run(args))
        sys.stdout.flush()  # inside the try: a closed pipe shows up here, not at exit
        return code
    except ConfigError as exc:
        # Each problem line already names the file and the key.
        print("\n".join(exc.problems), file=sys.stderr)
        return EXIT_USAGE
    except UsageError as exc:
        print(f"umac-ctrl {args.command}: {exc}", file=sys.stderr)
        return EXIT_USAGE
    except KeyboardInterrupt:
        return 130
    except BrokenPipeError:
        # The reader went away (`umac-ctrl simulate --json | head`): not an error of ours.
        # Point stdout at /dev/null so the interpreter's final flush does not raise again.
        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return EXIT_OK


if __name__ == "__main__":
    sys.exit(main())
