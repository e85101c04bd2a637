"""The last preflight verdict per config and link, kept in the run directory (logging.dir),
so that ``run`` and ``dry-run`` can warn when loop.rate_hz is above what the link held.

The file is ``<logging.dir>/preflight.json``: ``{"<config>|<link>": {verdict, "at"}}``. The
link is the URL asked for, or ``emulator <scheme> [emulator args]`` for an emulator started
by the command itself (its port changes every time).
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import json
import os
import sys
from pathlib import Path
from typing import TYPE_CHECKING

from umac_ctrl.runtime.preflight.verdict import Verdict

if TYPE_CHECKING:
    from umac_ctrl.config import Config

FILE_NAME = "preflight.json"


def emulator_link(scheme: str, emulator_args: list[str] | tuple[str, ...] = ()) -> str:
    """The link name of an emulator started by the command (dry-run, preflight)."""
    return " ".join(["emulator", scheme, *emulator_args])


def _path(cfg: Config) -> Path:
    return Path(cfg.logging.dir) / FILE_NAME


def _key(cfg: Config, link: str) -> str:
    return f"{Path(cfg.source).resolve()}|{link}"


def _entries(path: Path) -> dict:
    try:
        data = json.loads(path.read_text())
    except (OSError, ValueError):
        return {}
    return data if isinstance(data, dict) else {}


def save(cfg: Config, link: str, verdict: Verdict, now: _dt.datetime | None = None) -> Path | None:
    """Record ``verdict`` for ``cfg`` and ``link``; the file's path, or None if it cannot be
    written (a read-only run directory does not fail the preflight)."""
    path = _path(cfg)
    at = (now or _dt.datetime.now(_dt.UTC)).strftime("%Y-%m-%d %H:%M UTC")
    tmp = path.with_name(f".{FILE_NAME}.{os.getpid()}")
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        entries = _entries(path)
        entries[_key(cfg, link)] = {**verdict.as_dict(), "at": at}
        tmp.write_text(json.dumps(entries, indent=1, sort_keys=True) + "\n")
        os.replace(tmp, path)
    except OSError:
        with contextlib.suppress(OSError):
            tmp.unlink()
        return None
    return path


def last(cfg: Config, link: str) -> dict | None:
    """The stored verdict for ``cfg`` and ``link`` (None when there is none)."""
    entry = _entries(_path(cfg)).get(_key(cfg, link))
    return entry if isinstance(entry, dict) else None


def rate_warning(cfg: Config, link: str) -> str | None:
    """Why loop.rate_hz is above the last preflight's verdict for ``cfg`` over ``link``
    (None when it is not, or no preflight is stored)."""
    entry = last(cfg, link)
    try:
        fits = float(entry["max_rate_hz"]) if entry else None
    except (KeyError, TypeError, ValueError):
        return None
    if fits is None or cfg.loop.rate_hz <= fits:
        return None
    return (f"loop.rate_hz {cfg.loop.rate_hz:g} Hz is above the {fits:g} Hz that the last "
            f"preflight ({entry.get('at', '?')}) found for this config over {link}; lower "
            "--rate or loop.rate_hz, or run `umac-ctrl preflight` again")


def warn_above_preflight(cfg: Config, link: str, command: str) -> None:
    """Print :func:`rate_warning` as one line on stderr, if there is one."""
    warning = rate_warning(cfg, link)
    if warning:
        print(f"umac-ctrl {command}: warning: {warning}", file=sys.stderr)
