"""`umac-ctrl download`: preprocess a .pmc file, download it, verify it with LIST, summarise."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from umac_ctrl.errors import UsageError
from umac_ctrl.pmac import Pmac, PmacCommError, open_transport, watchdog_defines
from umac_ctrl.pmac.programs import preprocess_file

MIN_TIMEOUT_MS = 1000.0  # LIST of a long buffer takes longer than a control cycle's timeout


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `download`."""
    parser.add_argument("file", type=Path, metavar="PROGRAM.pmc")
    parser.add_argument("--config", type=Path, help="config (default: the packaged emulator.yaml)")
    parser.add_argument("--url", help="override the config's transport.url")
    parser.add_argument("--define", action="append", default=[], metavar="NAME=VALUE",
                        help="override a #define of the file (repeatable)")
    parser.add_argument("--no-verify", action="store_true", help="skip the LIST comparison")


def _defines(pairs: list[str]) -> dict[str, str]:
    out = {}
    for pair in pairs:
        name, sep, value = pair.partition("=")
        if not sep or not name.strip():
            raise UsageError(f"--define {pair!r}: expected NAME=VALUE")
        out[name.strip()] = value.strip()
    return out


def run(args: argparse.Namespace) -> int:
    """Download and verify; exit 1 if the controller refused a line or cannot be reached."""
    from umac_ctrl.config import default_config_path, load_config

    cfg = load_config(args.config or default_config_path())
    s = cfg.safety
    # The config's safety section fixes the watchdog's PLC, variables and timeout; a file that
    # does not use these names is unaffected.
    defines = watchdog_defines(plc=s.watchdog_plc, heartbeat_var=s.heartbeat_var,
                               echo_var=s.heartbeat_echo_var, timeout_ms=s.watchdog_timeout_ms)
    defines.update(_defines(args.define))
    lines = preprocess_file(args.file, defines)
    url = args.url or cfg.transport.url
    timeout_s = max(cfg.transport.timeout_ms, MIN_TIMEOUT_MS) / 1000.0
    try:
        with Pmac(open_transport(url, timeout_s=timeout_s)) as pmac:
            summary = pmac.download_lines(lines, verify=not args.no_verify)
    except PmacCommError as exc:
        print(f"umac-ctrl download: {exc}", file=sys.stderr)
        return 1
    what = ", ".join(summary.buffers) or "no buffers"
    check = "verified" if summary.verified else "not verified"
    print(f"{args.file}: {summary.lines} lines in {summary.packets} "
          f"{'packet' if summary.packets == 1 else 'packets'} to {url}: {what} ({check})")
    return 0
