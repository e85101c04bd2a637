"""The emulator stands apart from the controller: importing every hil_sim module loads nothing
of umac_ctrl.control (the laws), so the plant cannot lean on the controller's helpers."""

from __future__ import annotations

import json
import subprocess
import sys

PROBE = """
import importlib, json, pkgutil, sys
import hil_sim
for module in pkgutil.iter_modules(hil_sim.__path__):
    importlib.import_module("hil_sim." + module.name)
print(json.dumps(sorted(m for m in sys.modules if m.startswith("umac_ctrl"))))
"""


def test_hil_sim_imports_nothing_of_the_control_laws():
    done = subprocess.run([sys.executable, "-c", PROBE], capture_output=True, text=True,
                          timeout=60, check=True)
    loaded = json.loads(done.stdout)
    assert "umac_ctrl.mechanism" in loaded  # the shared rigid-body model: the probe works
    assert [m for m in loaded if m.startswith("umac_ctrl.control")] == []
