"""``umac-ctrl bounds``: the fixed-time figures of docs/CONTROL.md for a configured gain set.

Applies to ftstsmc, iftstsmc and ftstsmc1 (for ftstsmc1 the sliding phase is asymptotic and
only the reaching-phase figures are given). pd and ftsmc have no fixed-time property: asking
for them is a usage error (exit 2) that says so.
"""

from __future__ import annotations

import argparse
import json
import math
from typing import Any

from umac_ctrl.config import controller_kwargs, default_config_path, load_config
from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.bounds import APPLIES, NOT_APPLICABLE, fixed_time_report
from umac_ctrl.errors import UsageError


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``bounds``."""
    parser.add_argument("--controller", metavar="NAME", choices=list(CONTROLLERS),
                        help=f"{' | '.join(APPLIES)} (default: the config's controller)")
    parser.add_argument("--config", metavar="F", help="config file (default: the emulator config)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument("--lambda-t1", type=float, metavar="X",
                        help="assumed λ_min(T1) to evaluate eq. (16) (with --lambda-t2)")
    parser.add_argument("--lambda-t2", type=float, metavar="X",
                        help="assumed λ_min(T2) to evaluate eq. (16) (with --lambda-t1)")


def run(args: argparse.Namespace) -> int:
    """Print the figures as a table, or as one JSON object with ``--json``."""
    if (args.lambda_t1 is None) != (args.lambda_t2 is None):
        raise UsageError("--lambda-t1 and --lambda-t2 go together")
    for flag, value in (("--lambda-t1", args.lambda_t1), ("--lambda-t2", args.lambda_t2)):
        if value is not None and not (math.isfinite(value) and value > 0.0):
            raise UsageError(f"{flag} must be a finite number > 0, got {value}")
    cfg = load_config(args.config if args.config else default_config_path())
    name = args.controller or cfg.controller.name
    if name in NOT_APPLICABLE:
        raise UsageError(f"no fixed-time figures for {name}: {NOT_APPLICABLE[name]}")
    try:
        ctrl = make_controller(name, cfg.n_joints, IdentityModel(cfg.n_joints),
                               1.0 / cfg.loop.rate_hz, **controller_kwargs(cfg, name))
    except ValueError as exc:
        raise UsageError(f"{cfg.source}: controller.{name}: {exc}") from None
    report = fixed_time_report(name, ctrl.gains, cfg.n_joints,
                               lam_t1=args.lambda_t1, lam_t2=args.lambda_t2)
    names = [j.name for j in cfg.machine.joints]
    for entry in report["gain_sets"]:
        entry["joints"] = [names[j] for j in entry["joints"]]
    report["config"] = str(cfg.source)
    print(json.dumps(report) if args.json else format_report(report))
    return 0


def _seconds(x: float | None) -> str:
    return "never" if x is None else f"{x:.3g}"


def _row(label: str, values: list[str]) -> str:
    return f"  {label:<10}" + "".join(f"{v:>10}" for v in values)


def format_report(report: dict[str, Any]) -> str:
    """The human-readable table of a :func:`fixed_time_report` (joints given by name)."""
    lines = [f"Fixed-time figures of {report['controller']} ({report['config']})"]
    for entry in report["gain_sets"]:
        gains = "  ".join(f"{k} = {v:g}" for k, v in entry["gains"].items())
        lines += ["", f"Joints: {', '.join(entry['joints'])}", f"Gains:  {gains}", "",
                  "Lyapunov matrix B, eq. (13); eq. (16): T <= a/λmin(T1)² + c/λmin(T2)",
                  f"  {'B33':<10}{'eigenvalues':<30}{'pos. def.':<11}eq. (16)"]
        for lyap in entry["lyapunov"]:
            eig = "  ".join(f"{x:.5g}" for x in lyap["eigenvalues"])
            eq16 = lyap.get("eq16")
            tail = "n/a (B not positive definite)" if eq16 is None else \
                f"a = {eq16['a']:.4g}, c = {eq16['c']:.4g}"
            if eq16 is not None and "bound" in eq16:
                tail += f", T <= {eq16['bound']:.4g} s"
            pd = "yes" if lyap["positive_definite"] else "NO"
            lines.append(f"  {lyap['b33']:<10}{eig:<30}{pd:<11}{tail}")
        lines += ["", "Sliding phase: T_s(e0) = ∫0^|e0| dr / (r^α + r^β)"]
        sliding = entry["sliding"]
        if sliding is None:
            lines.append("  does not apply (linear surface: asymptotic, see notes)")
        else:
            lines.append(f"  bound 1/(1−α) + 1/(β−1) = {sliding['bound']:.3g} s, "
                         f"worst case (|e0| → ∞) = {sliding['worst_case']:.3g} s")
            lines.append(_row("e0", [f"{p['e0']:g}" for p in sliding["settling"]]))
            lines.append(_row("T_s [s]", [_seconds(p["time"]) for p in sliding["settling"]]))
        reach = entry["reaching"]
        lines += ["", f"Reaching phase, measured: disturbance-free s-dynamics, w_law "
                      f"{reach['w_law']}, RK4 h = {reach['step']:g} s, until |s|, |w| <= "
                      f"{reach['threshold']:g}"]
        lines.append(_row("s0", [f"{p['s0']:g}" for p in reach["times"]]))
        lines.append(_row("time [s]", [_seconds(p["time"]) for p in reach["times"]]))
    if report["notes"]:
        lines += ["", "Notes:"] + [f"  - {note}" for note in report["notes"]]
    return "\n".join(lines)
