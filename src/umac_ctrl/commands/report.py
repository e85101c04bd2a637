"""``umac-ctrl report LOG.mcap [LOG2 …] --out DIR``: figures and RMSE/MASSE tables."""

from __future__ import annotations

import argparse
from pathlib import Path

from umac_ctrl.logs.report import PLOT_HINT, make_report


def add_arguments(parser: argparse.ArgumentParser) -> None:
    parser.add_argument("logs", type=Path, nargs="+", metavar="LOG.mcap",
                        help="one or more run logs; several are overlaid and tabled side by side")
    parser.add_argument("--out", type=Path, default=Path("report"), metavar="DIR",
                        help="output directory (default: ./report)")


def run(args: argparse.Namespace) -> int:
    result = make_report(args.logs, args.out)
    for path in result.files:
        print(path)
    if not result.figures:
        print(f"matplotlib is not installed: wrote the tables only; for the figures: {PLOT_HINT}")
    return 0
