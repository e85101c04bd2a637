"""``umac-ctrl log``: inspect (``info``) and repair (``repair``) MCAP run logs."""

from __future__ import annotations

import argparse
from pathlib import Path

from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.repair import repair


def add_arguments(parser: argparse.ArgumentParser) -> None:
    sub = parser.add_subparsers(dest="log_command", metavar="ACTION", required=True)
    rp = sub.add_parser("repair", help="make a truncated log (crash, power loss) complete again")
    rp.add_argument("log", type=Path, metavar="LOG.mcap")
    rp.add_argument("-o", "--output", type=Path, metavar="OUT.mcap",
                    help="where to write (default LOG.repaired.mcap; never overwrites)")
    info = sub.add_parser("info", help="channels, message counts, duration and stop reason")
    info.add_argument("log", type=Path, metavar="LOG.mcap")


def run(args: argparse.Namespace) -> int:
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
