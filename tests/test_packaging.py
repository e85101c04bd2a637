"""A plain (non-editable) install ships every package of the tree, so that `pip install .`
runs what the editable test install ran (a package missing from pyproject's list imports
from the work tree in tests and fails only once installed)."""

from __future__ import annotations

import tomllib
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _packages_in_tree() -> set[str]:
    """Dotted names of the directories with an __init__.py under src/ and hil_sim/."""
    found = set()
    for base, top in ((ROOT / "src", ROOT / "src"), (ROOT, ROOT / "hil_sim")):
        for init in top.rglob("__init__.py"):
            found.add(".".join(init.parent.relative_to(base).parts))
    return found


def test_every_package_is_listed_for_the_install():
    setuptools = tomllib.loads((ROOT / "pyproject.toml").read_text())["tool"]["setuptools"]
    assert _packages_in_tree() == set(setuptools["packages"])
    assert "umac_ctrl.runtime.preflight" in setuptools["packages"]
