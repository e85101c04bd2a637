"""`umac-ctrl term`: a guarded PMAC terminal.

Each line is parsed into typed commands (umac_ctrl.pmac.grammar); text it cannot parse or the
guard refuses is reported and not sent. Replies are printed one line each.
"""

from __future__ import annotations

import argparse
import sys
from collections.abc import Iterator
from pathlib import Path

from umac_ctrl.errors import UsageError
from umac_ctrl.pmac import Pmac, PmacCommError, PmacError, open_transport
from umac_ctrl.pmac.errors import GuardError
from umac_ctrl.pmac.grammar import parse

PROMPT = "pmac> "
DEFAULT_TIMEOUT_MS = 1000.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Options of `term`."""
    parser.add_argument("commands", nargs="*", metavar="COMMAND",
                        help="command lines to send (default: read lines from stdin, "
                             "interactively on a terminal)")
    parser.add_argument("--url", help="tcp://HOST:PORT, udp://HOST:PORT or serial:///dev/X?baud=N "
                                      "(default: the config's transport.url)")
    parser.add_argument("--config", type=Path, help="config file whose transport.url to use")
    parser.add_argument("--timeout-ms", type=float, default=DEFAULT_TIMEOUT_MS,
                        help=f"per-request timeout (default {DEFAULT_TIMEOUT_MS:g})")


def endpoint(url: str | None, config: Path | None) -> str:
    """The URL to use: ``url``, else the config's transport.url."""
    if url:
        return url
    from umac_ctrl.config import default_config_path, load_config

    return load_config(config or default_config_path()).transport.url


def _lines(args: argparse.Namespace) -> Iterator[str]:
    if args.commands:
        yield from args.commands
    elif sys.stdin.isatty():
        while True:
            try:
                text = input(PROMPT)
            except EOFError:
                return
            if text.strip().lower() in ("exit", "quit"):
                return
            yield text
    else:
        for text in sys.stdin:
            yield text.rstrip("\r\n")


def run(args: argparse.Namespace) -> int:
    """Send each line; exit 0 if all went through, 1 on controller or link errors, 2 if any
    line was refused."""
    if not args.timeout_ms > 0:
        raise UsageError("--timeout-ms must be > 0")
    url = endpoint(args.url, args.config)
    try:
        transport = open_transport(url, timeout_s=args.timeout_ms / 1000.0)
    except PmacCommError as exc:
        print(f"umac-ctrl term: {exc}", file=sys.stderr)
        return 1
    refused = failed = False
    with Pmac(transport) as pmac:
        for text in _lines(args):
            if not text.strip():
                continue
            try:
                cmds = parse(text)
            except GuardError as exc:
                print(f"not sent: {exc}", file=sys.stderr)
                refused = True
                continue
            for cmd in cmds:
                try:
                    reply = pmac.command(cmd)
                except PmacError as exc:
                    print(f"ERR{exc.code:03d}: {exc.meaning} ({cmd.text})", file=sys.stderr)
                    failed = True
                    continue
                except PmacCommError as exc:
                    print(f"umac-ctrl term: {exc}", file=sys.stderr)
                    return 1
                if reply:
                    print(reply, flush=True)
    return 2 if refused else 1 if failed else 0
