"""The preflight report as text: three sections (this PC, the link, the verdict)."""

from __future__ import annotations

from umac_ctrl.runtime.service import EMULATED_MARK


def _pct(d: dict) -> str:
    return f"p50 {d['p50']:.1f} / p99 {d['p99']:.1f} / max {d['max']:.1f} us"


def _run(label: str, run: dict) -> str:
    served = run["cycles"] + run["missed"]
    return (f"  {label}: wake-up lateness {_pct(run['lateness_us'])}, missed {run['missed']} "
            f"of {served}")


def text(report: dict) -> str:
    """The human-readable report of :func:`.probe.run_preflight`'s object."""
    pc, link, verdict = report["pc"], report["link"], report["verdict"]
    lines = [f"this PC: {pc['cpu']}, {pc['usable_cores']} of {pc['cores']} cores usable, "
             f"{pc['kernel']}, Python {pc['python']}; the loop's scheduler at "
             f"{pc['rate_hz']:g} Hz for {pc['duration_s']:g} s",
             _run("without real-time measures", pc["without_measures"])]
    rt = pc["with_measures"]
    if rt is not None:
        lines.append(_run(f"with {', '.join(rt['applied'])}", rt))
        lines += [f"  refused: {r}" for r in rt["refused"]]
    lines.append(f"  computation per cycle ({pc['controller']}: codec, supervisor, controller "
                 f"step): {_pct(pc['compute_us'])}")
    lines += [f"  {'ok ' if f['ok'] else 'FIX'} {f['name']}: {f['text']}" for f in pc["findings"]]
    ident = link["identity"]
    servo = f", servo {ident['servo_hz']:.1f} Hz" if ident["servo_hz"] else ""
    lines += [
        f"link: {link['url']}{' (emulator started for this preflight)' if link['started'] else ''}"
        f": VER {ident['version']} CID {ident['cid']} TYPE {ident['type']}{servo}",
        f"  read-only cycle line at {link['rate_hz']:g} Hz for {link['duration_s']:g} s: "
        f"{link['exchanges']} exchanges, round trip {_pct(link['rtt_us'])}, "
        f"timeouts {link['timeouts']}, failures {link['failures']}, missed {link['missed']}",
        f"  line: {link['command']}",
    ]
    if link["writes_wire_us"]:
        lines.append(f"  the cycle line's writes, not sent here, add {link['writes_wire_us']:.0f} "
                     "us on this serial link (counted in the verdict)")
    emulated = EMULATED_MARK in ident["type"].upper()
    if emulated != (link["target"] == "emulator"):
        refuser = "run" if emulated else "dry-run"
        lines.append(f"  note: transport.target is {link['target']} but TYPE says "
                     f"{ident['type']!r}: `umac-ctrl {refuser}` will refuse this controller")
    if link["last_error"]:
        lines.append(f"  last failure: {link['last_error']}")
    ok = "ok" if verdict["ok"] else "not ok"
    lines.append(f"{ok} at {verdict['rate_hz']:g} Hz: {verdict['reason']}")
    return "\n".join(lines)
