"""`umac-ctrl preflight`: will this PC and this link hold the loop's rate? Read-only.

Times the loop's scheduler on this PC (without and with the configured real-time measures),
one control cycle's computation, and the read-only part of the cycle line over the configured
transport; prints the three sections and a verdict line, and stores the verdict in
``logging.dir`` for ``run``/``dry-run`` to warn against. With no ``--url`` and an emulator
config, it starts the emulator as dry-run does. Exit codes: 0 ok, 1 not ok or the controller
cannot be reached or does not answer, 2 bad usage or config.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from umac_ctrl.commands.dry_run import SCHEMES, emulator_args, emulator_url
from umac_ctrl.config import default_config_path, load_config, override, parse_transport_url
from umac_ctrl.errors import UsageError
from umac_ctrl.pmac import (
    Pmac,
    PmacCommError,
    PmacError,
    PmacProtocolError,
    PmacTimeout,
    open_transport,
)
from umac_ctrl.pmac.urls import TRANSPORTS
from umac_ctrl.runtime.emulator_process import EmulatorProcess, EmulatorStartError, beside_loop
from umac_ctrl.runtime.preflight.probe import run_preflight
from umac_ctrl.runtime.preflight.report import text
from umac_ctrl.runtime.preflight.store import emulator_link, save
from umac_ctrl.runtime.session import wall_clock

if TYPE_CHECKING:
    from umac_ctrl.config import Config

DEFAULT_DURATION_S = 2.0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--config", type=Path,
                        help="config file (default: the packaged emulator.yaml)")
    parser.add_argument("--url", help="the controller to measure (default: transport.url; for "
                                      "an emulator config, an emulator started for the purpose)")
    parser.add_argument("--rate", type=float, metavar="HZ",
                        help="loop rate to try, overrides loop.rate_hz")
    parser.add_argument("--duration", type=float, default=DEFAULT_DURATION_S, metavar="T",
                        help=f"seconds per measurement (three of them; default "
                             f"{DEFAULT_DURATION_S:g})")
    parser.add_argument("--emulator-arg", action="append", default=[], metavar="ARG",
                        help="pass ARG to the emulator started when there is no --url, e.g. "
                             "--emulator-arg=--latency-us=3000 (repeatable)")
    parser.add_argument("--json", action="store_true", help="print one JSON object on stdout")


def _config(args: argparse.Namespace):
    cfg = load_config(args.config or default_config_path())
    if args.rate is not None:
        cfg = override(cfg, "loop.rate_hz", args.rate)
    if not (math.isfinite(args.duration) and args.duration > 0):
        raise UsageError(f"--duration: expected a positive number of seconds, got "
                         f"{args.duration}")
    return cfg


def _fail(why: str) -> int:
    print(f"umac-ctrl preflight: {why}", file=sys.stderr)
    return 1


def run(args: argparse.Namespace) -> int:
    cfg = _config(args)
    extra = emulator_args(args.emulator_arg)
    emulator = None
    if args.url:
        if parse_transport_url(args.url).scheme == "sim":
            raise UsageError("--url: sim:// has no link to measure; give tcp://, udp:// or "
                             "serial://")
        url = link = args.url
    elif cfg.transport.target == "emulator":
        scheme = parse_transport_url(cfg.transport.url).scheme
        if scheme not in SCHEMES:
            raise UsageError(f"{cfg.source}: transport.url: preflight starts an emulator for "
                             f"{', '.join(SCHEMES)}, not {scheme!r} (or give --url)")
        link = emulator_link(scheme, extra)
        wanted = TRANSPORTS[scheme].emulator_endpoint
        emulator = EmulatorProcess(cfg.source, tcp=wanted == "tcp", udp=wanted == "udp",
                                   pty=wanted == "pty", extra_args=extra,
                                   cpu=beside_loop(cfg.loop.realtime))
        try:
            url = emulator_url(scheme, emulator.start(), cfg.transport.url)
        except EmulatorStartError as exc:
            return _fail(str(exc))
        refused = emulator.follow_loop(cfg.loop.realtime)
        if refused:
            print(f"umac-ctrl preflight: warning: {refused}", file=sys.stderr)
    else:
        url = link = cfg.transport.url
    if extra and emulator is None:
        raise UsageError("--emulator-arg: only for the emulator started without --url")
    try:
        return _measure(args, cfg, url, link, started=emulator is not None)
    finally:
        if emulator is not None:
            emulator.stop()


def _measure(args: argparse.Namespace, cfg: Config, url: str, link: str, *, started: bool) -> int:
    timeout_ms = cfg.transport.timeout_ms
    try:
        transport = open_transport(url, timeout_s=timeout_ms * 1e-3,
                                   retries=cfg.transport.retries)
    except PmacCommError as exc:
        return _fail(f"cannot reach the controller at {url}: {exc}")
    with Pmac(transport) as pmac:
        try:
            report, verdict = run_preflight(cfg, pmac, wall_clock(cfg), args.duration,
                                            baud=parse_transport_url(url).baud)
        except PmacTimeout:
            return _fail(f"the controller at {url} does not answer: no reply to VER within "
                         f"{timeout_ms:g} ms (transport.timeout_ms)")
        except (PmacError, PmacProtocolError) as exc:
            return _fail(f"the controller at {url} did not say who it is: "
                         f"{type(exc).__name__}: {exc}")
        except PmacCommError as exc:  # refused or lost on the way (ICMP, reset, no route)
            return _fail(f"cannot reach the controller at {url}: {exc}")
    report["link"] = {"url": url, "started": started, **report["link"]}
    save(cfg, link, verdict)
    print(json.dumps(report) if args.json else text(report))
    return 0 if verdict.ok else 1
