"""``umac-ctrl emulator``: serve the PMAC emulator over TCP, UDP and a pseudo-terminal.

With no endpoint option it serves TCP and UDP on 127.0.0.1:1025. Port 0 picks a free port.
``--ready-file F`` receives ``{"tcp": …, "udp": …, "pty": …, "control": …}`` (the endpoints
opened) atomically once serving; the JSON-lines control endpoint (hil_sim.servers) sets
faults at run time and reports the emulator's state. SIGTERM / SIGINT stop it cleanly (exit 0).
"""

from __future__ import annotations

import argparse
import contextlib
import gc
import json
import os
import signal
import tempfile
import threading
from pathlib import Path
from typing import TYPE_CHECKING

from umac_ctrl.errors import UsageError
from umac_ctrl.runtime.affinity import pin_process
from umac_ctrl.runtime.realtime import set_timer_slack

if TYPE_CHECKING:
    from umac_ctrl.config import Config

DEFAULT_ENDPOINT = "127.0.0.1:1025"

_FAULTS = (
    ("--drop", "drop", float, "probability that a reply is dropped"),
    ("--delay-ms", "delay_ms", float, "fixed delay before every reply, ms"),
    ("--jitter-ms", "jitter_ms", float, "extra uniform random delay up to this, ms"),
    ("--corrupt", "corrupt", float, "probability that one byte of a reply is flipped"),
    ("--truncate", "truncate", float, "probability that a reply loses its second half"),
    ("--duplicate", "duplicate", float, "probability that a reply is sent twice"),
    ("--stale", "stale", float, "probability that the previous reply is sent instead"),
    ("--close-after", "close_after", int, "close a TCP connection after N requests"),
    ("--latency-us", "latency_us", float, "command latency (default plant.command_latency_us)"),
    ("--latency-jitter-us", "latency_jitter_us", float,
     "latency jitter (default plant.command_jitter_us)"),
)  # fmt: skip


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("--tcp", metavar="HOST:PORT", help="serve TCP here (port 0: free port)")
    parser.add_argument("--udp", metavar="HOST:PORT", help="serve UDP here (port 0: free port)")
    parser.add_argument("--pty", action="store_true", help="serve serial on a pseudo-terminal")
    parser.add_argument(
        "--control", metavar="HOST:PORT", default="127.0.0.1:0",
        help="JSON-lines control endpoint (faults, state); default 127.0.0.1:0",
    )  # fmt: skip
    parser.add_argument("--ready-file", type=Path, help="write the endpoints here once serving")
    parser.add_argument("--config", type=Path, help="config file (default: the emulator config)")
    parser.add_argument("--seed", type=int, help="plant and fault seed (default plant.seed)")
    parser.add_argument("--cpu", type=int, metavar="N",
                        help="run on CPU N only, taking turns with a host loop pinned there "
                             "(dry-run passes its loop's CPU): sleep between requests instead "
                             "of polling")
    faults = parser.add_argument_group("fault injection (also settable through --control)")
    for flag, dest, kind, text in _FAULTS:
        faults.add_argument(flag, dest=dest, type=kind, help=text)
    faults.add_argument("--stall", action="store_true", help="execute requests, never answer")


def _endpoint(text: str | None, option: str) -> tuple[str, int] | None:
    from hil_sim.servers import parse_endpoint

    if text is None:
        return None
    try:
        return parse_endpoint(text)
    except ValueError as exc:
        raise UsageError(f"{option}: {exc}") from None


def _write_ready(path: Path, endpoints: dict[str, str]) -> None:
    """Write atomically: a reader never sees a half-written file."""
    path = path.resolve()
    fd, tmp = tempfile.mkstemp(dir=path.parent, prefix=f".{path.name}.")
    try:
        with os.fdopen(fd, "w") as fh:
            json.dump(endpoints, fh)
        os.replace(tmp, path)
    except BaseException:
        Path(tmp).unlink(missing_ok=True)
        raise


def _initial_state(cfg: Config) -> tuple[list[float], list[float]]:
    """q_d(0) + the configured initial error, dq_d(0) (interfaces §4)."""
    from umac_ctrl.trajectory import trajectory_from_config

    q_d, dq_d, _ = trajectory_from_config(cfg).sample(0.0)
    err = cfg.trajectory.initial_error
    return [float(q) + float(e) for q, e in zip(q_d, err, strict=True)], [float(v) for v in dq_d]


def run(args: argparse.Namespace) -> int:
    from hil_sim.emulator import Emulator
    from hil_sim.faults import FaultConfig, FaultConfigError
    from hil_sim.servers import EmulatorServer
    from umac_ctrl.config import default_config_path, load_config

    cfg = load_config(args.config or default_config_path())
    tcp, udp = _endpoint(args.tcp, "--tcp"), _endpoint(args.udp, "--udp")
    control = _endpoint(args.control, "--control")
    if tcp is None and udp is None and not args.pty:
        tcp = udp = _endpoint(DEFAULT_ENDPOINT, "default")
    if args.ready_file is not None and not args.ready_file.resolve().parent.is_dir():
        raise UsageError(f"--ready-file: directory of {args.ready_file} does not exist")
    faults = FaultConfig(
        latency_us=float(cfg.plant.command_latency_us),
        latency_jitter_us=float(cfg.plant.command_jitter_us),
    )
    changes = {dest: getattr(args, dest) for _f, dest, _k, _t in _FAULTS}
    changes = {k: v for k, v in changes.items() if v is not None}
    if args.stall:
        changes["stall"] = True
    try:
        faults.update(changes)
    except FaultConfigError as exc:
        raise UsageError(str(exc)) from None
    seed = int(cfg.plant.seed if args.seed is None else args.seed)
    if args.cpu is not None:
        try:  # before the serving threads start, which inherit it
            pin_process(os.getpid(), {args.cpu})
        except (OSError, ValueError) as exc:
            raise UsageError(f"--cpu: cannot run on CPU {args.cpu}: {exc}") from None
    with contextlib.suppress(OSError):
        # Its servo ticks stand in for a hardware interrupt: with the default 50 µs of timer
        # slack every tick ran about 70 µs late, still due when the host's next request came,
        # which then waited for it (docs/benchmarks.md). The serving threads inherit this.
        set_timer_slack(1)
    q0, dq0 = _initial_state(cfg)

    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGTERM, signal.SIGINT)}
    emulator = Emulator(cfg.machine, cfg.plant, realtime=True, seed=seed, q0=q0, dq0=dq0)
    try:
        server = EmulatorServer(
            emulator, tcp=tcp, udp=udp, pty=args.pty, control=control, faults=faults, seed=seed,
            beside_host=args.cpu is not None,
        )
    except OSError as exc:
        for s, h in previous.items():
            signal.signal(s, h)
        raise UsageError(f"cannot open endpoint: {exc}") from None
    # It stands in for hard real-time hardware: keep its start-up objects out of later
    # collections (a full one over them took 12 ms, a stall of every reply).
    gc.freeze()
    try:
        endpoints = server.start()  # its I/O thread drives the servo clock too
        if args.ready_file is not None:
            _write_ready(args.ready_file, endpoints)
        print(json.dumps(endpoints), flush=True)
        while not stop.wait(0.5):
            pass
    finally:
        server.stop()
        emulator.stop()
        for s, h in previous.items():
            signal.signal(s, h)
        if args.ready_file is not None:
            args.ready_file.unlink(missing_ok=True)
    return 0
