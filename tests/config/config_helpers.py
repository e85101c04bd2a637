"""Shared helpers of the config tests: the valid configs as data, edits by key path, files."""

from __future__ import annotations

import copy
import re
from pathlib import Path
from typing import Any

import pytest
import yaml

from umac_ctrl.config import load_config
from umac_ctrl.errors import ConfigError

ROOT = Path(__file__).resolve().parents[2]
EMULATOR = ROOT / "config" / "emulator.yaml"
PROTOTYPE = ROOT / "config" / "prototype.yaml"
DELETE = object()


def emulator_data() -> dict:
    """A fresh copy of config/emulator.yaml as plain data."""
    return copy.deepcopy(_EMULATOR_DATA)


def prototype_data() -> dict:
    """A fresh copy of config/prototype.yaml as plain data."""
    return copy.deepcopy(_PROTOTYPE_DATA)


def _steps(dotted: str) -> list[str | int]:
    return [int(s) if s.isdigit() else s for s in re.split(r"\.|\[|\]\.?", dotted) if s]


def edit(data: dict, dotted: str, value: Any) -> dict:
    """Set (or with DELETE remove) the key at ``dotted`` (``a.b[2].c``) in ``data``; returns it."""
    *parents, last = _steps(dotted)
    node = data
    for step in parents:
        node = node[step]
    if value is DELETE:
        del node[last]
    else:
        node[last] = value
    return data


def write(directory: Path, data: Any, name: str = "cfg.yaml") -> Path:
    """Dump ``data`` as YAML into ``directory/name``."""
    path = directory / name
    path.write_text(yaml.safe_dump(data, sort_keys=False), encoding="utf-8")
    return path


def problems_of(path: Path) -> list[str]:
    """The problem lines ``load_config(path)`` raises (fails the test if it loads)."""
    with pytest.raises(ConfigError) as info:
        load_config(path)
    return info.value.problems


_EMULATOR_DATA = yaml.safe_load(EMULATOR.read_text(encoding="utf-8"))
_PROTOTYPE_DATA = yaml.safe_load(PROTOTYPE.read_text(encoding="utf-8"))
