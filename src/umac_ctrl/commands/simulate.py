"""``umac-ctrl simulate``: controller + emulated plant in-process, as fast as possible.

One run prints the per-joint metrics; ``--compare`` runs every controller and prints the
paper's Table I layout (RMSE, both MASSE and convergence time per joint, percent change vs
FTSMC and FTSTSMC); single runs also report the peak load in the connecting rod. ``--runs N``
is a Monte Carlo study (median and p95 of RMSE per joint), ``--asymmetry-spread S`` draws the
two sides' differences per run too. ``--json`` prints one JSON object instead; the same seed
gives the same bytes. Exit 1 when a run diverged.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
from typing import Any

import numpy as np

from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.control import CONTROLLERS
from umac_ctrl.errors import UsageError

BASELINES = ("ftsmc", "ftstsmc")
METRICS = (
    ("rmse", "RMSE"),
    ("masse", "MASSE"),
    ("masse_ex_tank", "MASSE excluding the tank entry"),
)


def add_arguments(parser: argparse.ArgumentParser) -> None:
    """Arguments of ``simulate`` (numbers are checked by ``run`` for one-line errors)."""
    parser.add_argument(
        "--controller",
        metavar="NAME",
        help=f"{' | '.join(CONTROLLERS)} (default: the config's controller)",
    )
    parser.add_argument(
        "--uncertainty-scale",
        metavar="K",
        help="κ: multiplies friction, disturbance and bath (default: the config's)",
    )
    parser.add_argument("--seed", metavar="S", help="plant seed (default: plant.seed)")
    parser.add_argument("--duration", metavar="T", help="seconds to run (default: the whole cycle)")
    parser.add_argument("--config", metavar="F", help="config file (default: the emulator config)")
    parser.add_argument("--json", action="store_true", help="print one JSON object")
    parser.add_argument(
        "--compare",
        action="store_true",
        help="run every controller; print the paper's Table I layout",
    )
    parser.add_argument(
        "--hardware-model",
        action="store_true",
        help="encoders and amplifiers in the loop (quantisation, saturation)",
    )
    parser.add_argument(
        "--runs", metavar="N", help="Monte Carlo: N plant variations (load ±40 %%, friction ×0.5–2)"
    )
    parser.add_argument(
        "--asymmetry-spread",
        metavar="S",
        help="with --runs: per run and side, car-body share, friction and drive gain ×(1 ± S) "
        "and disturbance phase ± S·π around plant.asymmetry, seeded; 0 <= S < 1 (default 0)",
    )


def _number(
    flag: str, text: str | None, *, integer: bool = False, low: float = 0.0, strict: bool = False
) -> Any:
    if text is None:
        return None
    try:
        value = int(text) if integer else float(text)
    except ValueError:
        kind = "an integer" if integer else "a number"
        raise UsageError(f"{flag}: expected {kind}, got {text!r}") from None
    if not math.isfinite(value) or value < low or (strict and value == low):
        relation = ">" if strict else ">="
        raise UsageError(f"{flag}: expected a finite value {relation} {low:g}, got {text}")
    return value


def _options(args: argparse.Namespace) -> dict[str, Any]:
    opts = {
        "kappa": _number("--uncertainty-scale", args.uncertainty_scale),
        "seed": _number("--seed", args.seed, integer=True),
        "duration": _number("--duration", args.duration, strict=True),
        "runs": _number("--runs", args.runs, integer=True, low=1),
        "spread": _number("--asymmetry-spread", args.asymmetry_spread),
    }
    if opts["spread"] is not None and opts["runs"] is None:
        raise UsageError("--asymmetry-spread needs --runs (it varies the sides per run)")
    if opts["spread"] is not None and not opts["spread"] < 1.0:
        raise UsageError(f"--asymmetry-spread: expected a value < 1, got {args.asymmetry_spread}")
    if args.controller is not None and args.controller not in CONTROLLERS:
        raise UsageError(
            f"--controller: unknown {args.controller!r}, expected one of {', '.join(CONTROLLERS)}"
        )
    if args.controller is not None and args.compare:
        raise UsageError("--controller and --compare exclude each other (--compare runs all)")
    if opts["runs"] is not None and args.hardware_model:
        raise UsageError("--runs uses the batched ideal plant; drop --hardware-model")
    return opts


class _ProgressBar:
    """A one-line bar on stderr, only when stderr is a terminal."""

    def __init__(self, label: str) -> None:
        self.label = label
        self.enabled = sys.stderr.isatty()

    def __call__(self, fraction: float) -> None:
        if not self.enabled:
            return
        filled = int(30 * fraction)
        end = "\n" if fraction >= 1.0 else ""
        sys.stderr.write(
            f"\r{self.label:>10} [{'#' * filled}{'.' * (30 - filled)}] {100 * fraction:3.0f}%{end}"
        )
        sys.stderr.flush()


def run(args: argparse.Namespace) -> int:
    """Run, print the table (or JSON), return 1 if any run diverged."""
    opts = _options(args)
    cfg = load_config(args.config if args.config else default_config_path())
    if opts["kappa"] is not None:
        cfg = override(cfg, "plant.uncertainty_scale", opts["kappa"])
    spread = opts["spread"] or 0.0
    asym = cfg.plant.asymmetry
    if spread + 2.0 * abs(asym.com_offset) / asym.rod_length >= 1.0:
        raise UsageError(f"--asymmetry-spread: {spread:g} with plant.asymmetry.com_offset "
                         f"{asym.com_offset:g} m would put the whole car body on one side")
    # Imported here: the plant and the controllers are this command's heavy part.
    from umac_ctrl.simulation import simulate_batch, simulate_run
    from umac_ctrl.trajectory import trajectory_from_config

    names = list(CONTROLLERS) if args.compare else [args.controller or cfg.controller.name]
    seed = cfg.plant.seed if opts["seed"] is None else opts["seed"]
    head = {
        "uncertainty_scale": cfg.plant.uncertainty_scale,
        "seed": seed,
        "duration": opts["duration"] or trajectory_from_config(cfg).duration,
        "hardware_model": args.hardware_model,
    }
    if opts["runs"] is not None:
        head["asymmetry_spread"] = spread
    results = []
    for name in names:
        bar = _ProgressBar(name)
        if opts["runs"] is None:
            res = simulate_run(
                cfg,
                name,
                duration=opts["duration"],
                seed=seed,
                hardware_model=args.hardware_model,
                rod_load=True,
                progress=bar,
            )
            results.append(_single_json(cfg, res))
        else:
            res = simulate_batch(
                cfg, name, runs=opts["runs"], duration=opts["duration"], seed=seed,
                asymmetry_spread=spread, progress=bar,
            )
            results.append(_batch_json(cfg, res))
    diverged = any(r["diverged"] for r in results)
    if args.compare:
        out = {"compare": True, **head, "results": results, "diverged": diverged}
        if opts["runs"] is None and not diverged:
            out["change_percent"] = _changes(results)
    else:
        out = {**results[0], **head}
    print(json.dumps(out) if args.json else _text(out))
    return 1 if diverged else 0


def _finite(value: Any) -> Any:
    # An empty window (a run shorter than t_ss) has no MASSE: null, never a NaN in JSON.
    return value if not isinstance(value, float) or math.isfinite(value) else None


def _single_json(cfg: Any, res: Any) -> dict[str, Any]:
    names = [j.name for j in cfg.machine.joints]
    return {
        "controller": res.controller,
        "joints": [{k: _finite(v) for k, v in m.items()} for m in res.metrics],
        "diverged": res.diverged,
        "reason": res.reason,
        "saturation": dict(zip(names, res.saturation.tolist(), strict=True)),
        "rod_peak": None if res.rod_peak is None else dict(
            zip(("force", "torque"), res.rod_peak, strict=True)),
    }


def _batch_json(cfg: Any, res: Any) -> dict[str, Any]:
    ok = res.rmse[~res.diverged]
    joints = []
    for j, joint in enumerate(cfg.machine.joints):
        col = ok[:, j]
        joints.append(
            {
                "name": joint.name,
                "rmse_median": float(np.median(col)) if len(col) else None,
                "rmse_p95": float(np.percentile(col, 95)) if len(col) else None,
            }
        )
    count = int(res.diverged.sum())
    return {
        "controller": res.controller,
        "runs": len(res.diverged),
        "joints": joints,
        "diverged_runs": count,
        "diverged": count > 0,
    }


def _change(value: float | None, base: float | None) -> float | None:
    return None if value is None or not base else 100.0 * (value / base - 1.0)


def _changes(results: list[dict]) -> dict[str, Any]:
    """Percent change of every metric against each baseline controller."""
    by_name = {r["controller"]: r["joints"] for r in results}
    out: dict[str, Any] = {}
    for base in BASELINES:
        ref = by_name[base]
        out[f"vs_{base}"] = {
            name: [
                {"name": j["name"], **{key: _change(j[key], b[key]) for key, _ in METRICS}}
                for j, b in zip(joints, ref, strict=True)
            ]
            for name, joints in by_name.items()
            if name != base
        }
    return out


def _text(out: dict[str, Any]) -> str:
    lines = [
        f"κ = {out['uncertainty_scale']:g}, seed {out['seed']}"
        + (", hardware model" if out["hardware_model"] else "")
        + (f", asymmetry spread {out['asymmetry_spread']:g}" if out.get("asymmetry_spread")
           else "")
    ]
    results = out["results"] if out.get("compare") else [out]
    for r in results:
        if r["diverged"]:
            lines.append(
                f"{r['controller']}: DIVERGED"
                + (
                    f" — {r['reason']}"
                    if r.get("reason")
                    else f" in {r['diverged_runs']} of {r['runs']} runs"
                )
            )
    good = [r for r in results if "runs" in r or not r["diverged"]]
    if not good:
        return "\n".join(lines)
    joints = [j["name"] for j in good[0]["joints"]]
    width = max(12, *(len(n) for n in joints))
    header = f"{'':12}" + "".join(f"{n:>{width + 1}}" for n in joints)

    def block(title: str, rows: list[tuple[str, list]], fmt: str) -> None:
        lines.extend(["", title, header])
        for label, values in rows:
            cells = "".join(f"{'—' if v is None else format(v, fmt):>{width + 1}}" for v in values)
            lines.append(f"{label:12}{cells}")

    if "runs" in good[0]:
        for key, title in (
            ("rmse_median", "RMSE, median of runs"),
            ("rmse_p95", "RMSE, p95 of runs"),
        ):
            block(
                f"{title} ({good[0]['runs']} runs; m | rad)",
                [(r["controller"], [j[key] for j in r["joints"]]) for r in good],
                ".3e",
            )
        return "\n".join(lines)
    for key, title in METRICS:
        block(
            f"{title} (m | rad)",
            [(r["controller"], [j[key] for j in r["joints"]]) for r in good],
            ".3e",
        )
    block(
        "convergence time (s)",
        [(r["controller"], [j["convergence_time"] for j in r["joints"]]) for r in good],
        ".3f",
    )
    peaks = [(r["controller"], r["rod_peak"]) for r in good if r.get("rod_peak")]
    if peaks:
        lines.extend(["", "peak load in the connecting rod (at the control instants)"])
        lines.extend(f"{name:12}{p['force']:>12.4g} N{p['torque']:>12.4g} N·m"
                     for name, p in peaks)
    if len(good) == 1:
        r = good[0]
        block(
            "saturated cycles (%)",
            [(r["controller"], [100 * v for v in r["saturation"].values()])],
            ".1f",
        )
    for base, table in out.get("change_percent", {}).items():
        for key, title in METRICS:
            block(
                f"{title}: change {base.replace('_', ' ')} (%)",
                [(name, [j[key] for j in rows]) for name, rows in table.items()],
                "+.1f",
            )
    return "\n".join(lines)
