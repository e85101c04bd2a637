"""Running `umac-ctrl` as a real process for the integration tests."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

CLI = [sys.executable, "-m", "umac_ctrl.cli"]


def umac_ctrl(*args: str, cwd: Path, timeout: float = 90.0) -> subprocess.CompletedProcess:
    """Run ``umac-ctrl ARGS`` to completion; output captured as text."""
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True,
                          timeout=timeout, stdin=subprocess.DEVNULL)


def json_result(proc: subprocess.CompletedProcess | str) -> dict:
    """The one JSON object a ``--json`` run prints on stdout."""
    out = proc if isinstance(proc, str) else proc.stdout
    lines = [ln for ln in out.splitlines() if ln.strip()]
    assert len(lines) == 1, out
    return json.loads(lines[0])
