"""`umac-ctrl dry-run`: the full stack against the emulator, started as a separate process.

The emulator runs in its own process on free loopback ports; the loop talks to it over TCP,
UDP or its pseudo-terminal exactly as it would to the UMAC, in real time at loop.rate_hz.
``--emulator-arg ARG`` (repeatable) passes ARG to that emulator, e.g. its fault options
(``--emulator-arg=--drop=0.05``, ``--emulator-arg=--latency-us=800``) from the first request on.
Exit codes: 0 the run completed, 1 it failed, was aborted or interrupted (SIGINT and SIGTERM
both give 1; the stop reason says which), 2 bad usage or config.
"""

from __future__ import annotations

import argparse
import sys

from umac_ctrl.config import parse_transport_url
from umac_ctrl.errors import UsageError
from umac_ctrl.pmac.urls import TRANSPORTS
from umac_ctrl.runtime.emulator_process import EmulatorProcess, EmulatorStartError, beside_loop
from umac_ctrl.runtime.preflight.store import emulator_link, warn_above_preflight
from umac_ctrl.runtime.runcmd import add_common_arguments, finish, load, status_printer
from umac_ctrl.runtime.session import run_session

#: The transports whose emulator endpoint dry-run can open (the table says which).
SCHEMES = tuple(name for name, scheme in TRANSPORTS.items() if scheme.emulator_endpoint)
# Options dry-run sets itself: passing them through would cut it off from its emulator.
WIRED_OPTIONS = ("--tcp", "--udp", "--pty", "--ready-file", "--config", "--cpu")


def add_arguments(parser: argparse.ArgumentParser) -> None:
    add_common_arguments(parser, default_config=True)
    parser.add_argument("--transport", choices=SCHEMES,
                        help="link to the emulator (default: the scheme of transport.url)")
    parser.add_argument("--emulator-arg", action="append", default=[], metavar="ARG",
                        help="pass ARG to the emulator, e.g. a fault option: "
                             "--emulator-arg=--drop=0.05 (repeatable)")


def emulator_args(args: list[str]) -> tuple[str, ...]:
    """The pass-through arguments, refusing the options dry-run sets itself."""
    for arg in args:
        if arg.split("=", 1)[0] in WIRED_OPTIONS:
            raise UsageError(f"--emulator-arg: {arg.split('=', 1)[0]} is set by dry-run itself")
    return tuple(args)


def emulator_url(scheme: str, endpoints: dict[str, str], config_url: str) -> str:
    """The URL of the started emulator's endpoint for ``scheme``."""
    endpoint = endpoints[TRANSPORTS[scheme].emulator_endpoint]
    if scheme == "serial":
        baud = parse_transport_url(config_url).baud if config_url.startswith("serial") else None
        return f"serial://{endpoint}" + (f"?baud={baud}" if baud else "")
    return f"{scheme}://{endpoint}"


def run(args: argparse.Namespace) -> int:
    cfg = load(args)
    if cfg.transport.target != "emulator":
        raise UsageError(f"{cfg.source}: transport.target is {cfg.transport.target!r}: dry-run "
                         "drives only the emulator (use `umac-ctrl run` for the UMAC)")
    scheme = args.transport or parse_transport_url(cfg.transport.url).scheme
    if scheme not in SCHEMES:
        raise UsageError(f"--transport: dry-run needs {', '.join(SCHEMES)}, got {scheme!r}")
    warn_above_preflight(cfg, emulator_link(scheme, emulator_args(args.emulator_arg)), "dry-run")
    wanted = TRANSPORTS[scheme].emulator_endpoint
    emulator = EmulatorProcess(cfg.source, tcp=wanted == "tcp", udp=wanted == "udp",
                               pty=wanted == "pty", extra_args=emulator_args(args.emulator_arg),
                               cpu=beside_loop(cfg.loop.realtime))
    try:
        endpoints = emulator.start()
    except EmulatorStartError as exc:
        print(f"umac-ctrl dry-run: {exc}", file=sys.stderr)
        return 1
    refused = emulator.follow_loop(cfg.loop.realtime)
    if refused:
        print(f"umac-ctrl dry-run: warning: {refused}", file=sys.stderr)
    try:
        result = run_session(
            cfg, emulator_url(scheme, endpoints, cfg.transport.url), expect_emulator=True,
            duration=args.duration, log_path=args.log, on_stats=status_printer(not args.json),
        )
    finally:
        emulator.stop()
    return finish(args, result, cfg)
