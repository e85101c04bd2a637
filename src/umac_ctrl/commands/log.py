"""``umac-ctrl log``: inspect (``info``), repair (``repair``) and play back (``serve``) MCAP
run logs."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from umac_ctrl.errors import UsageError
from umac_ctrl.logs.live_address import parse_live, require_sdk
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.repair import repair


def add_live_arguments(parser: argparse.ArgumentParser, *, default: object) -> None:
    """--live [HOST:]PORT (``default`` when absent) and --speed X, for playing a log back."""
    parser.add_argument("--live", nargs="?", const=True, default=default, metavar="[HOST:]PORT",
                        help="play the log to Foxglove, served here (default 127.0.0.1:8765)")
    parser.add_argument("--speed", type=float, default=1.0, metavar="X",
                        help="with --live: play at X times real time (default 1)")


def serve(log: Path, live: object, speed: float) -> int:
    """Play ``log`` back over a Foxglove WebSocket server at ``live``; the exit code."""
    try:
        address = parse_live(live)
    except ValueError as exc:
        raise UsageError(f"--live: {exc}") from None
    require_sdk()
    from umac_ctrl.logs.playback import serve_log

    if not address.loopback:
        print(f"umac-ctrl log serve: warning: serving on {address}, not loopback: anyone who "
              "can reach this host can watch the log", file=sys.stderr)

    def ready(url: str) -> None:
        print(f"serving {log} at {url}: plays at {speed:g}x real time once a client "
              "subscribes (Ctrl-C stops)", flush=True)

    played = serve_log(log, address, speed=speed, on_ready=ready)
    print(f"played {played.messages} messages ({played.span_s:.3f} s of log) in "
          f"{played.wall_s:.3f} s")
    return 0


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    rp = sub.add_parser("repair", help="make a truncated log (crash, power loss) complete again")
    rp.add_argument("log", type=Path, metavar="LOG.mcap")
    rp.add_argument("-o", "--output", type=Path, metavar="OUT.mcap",
                    help="where to write (default LOG.repaired.mcap; never overwrites)")
    info = sub.add_parser("info", help="channels, message counts, duration and stop reason")
    info.add_argument("log", type=Path, metavar="LOG.mcap")
    sv = sub.add_parser("serve", help="play a log back to Foxglove over its WebSocket protocol")
    sv.add_argument("log", type=Path, metavar="LOG.mcap")
    add_live_arguments(sv, default=True)


def run(args: argparse.Namespace) -> int:
    if args.log_command == "serve":
        return serve(args.log, args.live, args.speed)
    if args.log_command == "repair":
        result = repair(args.log, args.output)
        state = "complete already" if result.was_complete else (
            f"truncated at byte {result.cut_at}" if result.cut_at is not None else "unfinished")
        print(f"{result.source} ({state}): saved {result.messages} messages, {result.cycles} "
              f"cycles, {result.span_s:.3f} s of log time to {result.output}")
        return 0
    log = read_log(args.log)
    print(f"{log.path}: {'complete' if log.complete else 'truncated (run `umac-ctrl log repair`)'}")
    print(f"  joints: {', '.join(log.joint_names)}")
    run_meta = log.run
    if "controller" in run_meta:
        print(f"  controller: {run_meta['controller']}")
    print(f"  cycles: {log.cycles}, duration: {log.duration_s:.3f} s (nominal)")
    for topic, count in sorted(log.counts.items()):
        print(f"  {topic:<12} {count:>9} messages")
    if log.attachments:
        print(f"  attachments: {', '.join(sorted(log.attachments))}")
    summary = log.summary
    if summary is None:
        print("  stop reason: none (the run did not close its log)")
    else:
        print(f"  stop reason: {summary['stop_reason']}")
        print(f"  drops: {summary.get('drops')}")
    return 0
