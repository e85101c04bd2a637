"""No class name is defined twice across src/ and hil_sim/: a config section and the thing it
configures, or two results of different shapes, must not be told apart by their module alone."""

from __future__ import annotations

import ast
from collections import defaultdict
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]


def _class_names() -> dict[str, list[str]]:
    where: dict[str, list[str]] = defaultdict(list)
    for top in ("src", "hil_sim"):
        for path in sorted((ROOT / top).rglob("*.py")):
            for node in ast.walk(ast.parse(path.read_text(encoding="utf-8"))):
                if isinstance(node, ast.ClassDef):
                    where[node.name].append(f"{path.relative_to(ROOT)}:{node.lineno}")
    return where


def test_every_class_name_is_defined_once():
    twice = {name: places for name, places in _class_names().items() if len(places) > 1}
    assert twice == {}


def test_the_check_sees_the_classes():
    where = _class_names()
    assert "ControlService" in where and "Core" in where and "TransportConfig" in where
