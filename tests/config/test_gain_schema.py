"""One gain schema: each law's PARAMS is what the config sections, the YAML comments and
docs/CONTROL.md's table say, and config and law accept and refuse the same values."""

from __future__ import annotations

import dataclasses
import math
import pickle
import re
import subprocess
import sys
from pathlib import Path

import pytest
import yaml
from config_helpers import EMULATOR, PROTOTYPE, ROOT, emulator_data

from umac_ctrl.config import GAINS, ControllerConfig, config_from_text, controller_kwargs
from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.gains import RULES, Param
from umac_ctrl.validation import BAD, Context, section, yaml_fields

N = 6
PARAMS = [(law, name) for law, cls in CONTROLLERS.items() for name in cls.PARAMS]


def _config_accepts(law: str, gains: dict) -> bool:
    """Whether the controller section with ``gains`` under ``law`` validates (6 joints)."""
    ctx = Context("x.yaml", N, Path("."))
    return ctx.check(section(ControllerConfig), {"name": law, law: gains}, "controller") is not BAD


def _law_accepts(law: str, gains: dict) -> bool:
    try:
        make_controller(law, N, IdentityModel(N), 1e-3, **gains)
    except ValueError:
        return False
    return True


def _probes(spec: Param) -> list:
    """Values on and around the bounds of a parameter's rule, and values of the wrong kind."""
    if spec.kind == "vector":
        rule = RULES[spec.rule]
        edges = [x for x in (rule.lo, rule.hi) if x is not None]
        near = [e + d for e in edges for d in (-1e-9, 0.0, 1e-9)]
        return [*near, -1.0, 0.0, 0.5, 1.0, 2.0, 1e6, [0.5] * N, [0.5] * (N // 2), [0.5] * 2,
                "abc", True, None]
    if spec.kind == "choice":
        return [*spec.rule, spec.rule[0] + "x", 1]
    if spec.kind == "flag":
        return [True, False, 1, "yes"]
    return []


@pytest.mark.parametrize("law", CONTROLLERS)
def test_each_config_section_is_generated_from_its_law(law):
    assert [f.name for f in yaml_fields(ControllerConfig)] == ["name", *CONTROLLERS]
    fields = yaml_fields(GAINS[law])
    assert [f.name for f in fields] == list(CONTROLLERS[law].PARAMS)
    assert all(f.metadata["default"] is None for f in fields)  # null: the law's default


@pytest.mark.parametrize(("law", "name"), PARAMS)
def test_config_and_law_accept_and_refuse_the_same_values(law, name):
    spec = CONTROLLERS[law].PARAMS[name]
    for value in _probes(spec):
        # What the config hands the law: null is the law's default, and a list of one side's
        # joints applies to both sides.
        given = {} if value is None else {name: value}
        if isinstance(value, list) and len(value) == N // 2:
            given = {name: value * 2}
        assert _config_accepts(law, {name: value}) == _law_accepts(law, given), value


@pytest.mark.parametrize(("gains", "ok"), [
    ({"centres": [[0, 0], [1, 1]]}, True),
    ({"centres": [[0, 0, 0]]}, False),
    ({"w0": [[0.0] * 5] * N}, True),
    ({"w0": [[0.0] * 5] * (N - 1)}, False),
    ({"w0": [[0.0] * 4] * N}, False),
    ({"centres": [[0, 0], [1, 1]], "w0": [[0.0] * 2] * N}, True),
    ({"centres": [[0, 0], [1, 1]], "w0": [[0.0] * 5] * N}, False),
])
def test_config_and_law_agree_on_matrix_shapes(gains, ok):
    assert _config_accepts("iftstsmc", gains) is ok
    assert _law_accepts("iftstsmc", gains) is ok


def test_generated_sections_are_frozen_and_pickle():
    """simulate hands the config to worker processes, so the generated classes must pickle."""
    cfg = config_from_text(EMULATOR.read_text(encoding="utf-8"), str(EMULATOR))
    gains = cfg.controller.iftstsmc
    assert type(gains).__name__ == "IftstsmcGains" and gains.k1 == 3.0
    with pytest.raises(dataclasses.FrozenInstanceError):
        gains.k1 = 1.0
    again = pickle.loads(pickle.dumps(cfg))
    assert again == cfg and type(again.controller.pd) is GAINS["pd"]


@pytest.mark.parametrize("law", CONTROLLERS)
def test_an_empty_section_gives_the_laws_defaults(law):
    data = emulator_data()
    data["controller"] = {"name": law}
    cfg = config_from_text(yaml.safe_dump(data, sort_keys=False), str(EMULATOR))
    configured = make_controller(law, N, IdentityModel(N), 1e-3, **controller_kwargs(cfg)).gains
    defaults = make_controller(law, N, IdentityModel(N), 1e-3).gains
    # The RBF input scaling alone comes from machine.joints, not from the law (config.py).
    derived = {"q_center", "q_span", "v_span"} if law == "iftstsmc" else set()
    assert {k: v for k, v in configured.items() if k not in derived} == \
        {k: v for k, v in defaults.items() if k not in derived}


# --------------------------------------------------------------------------- YAML comments

#: How a comment states a rule: a vector's rule text, a choice's options, a flag, a matrix.
_STATED = r"in \(0, 1\)|>= 0|> 0|> 1|finite|true \| false|[a-z]+ \| [a-z]+|\([nm], [0-9m]\) matrix"


def _stated(spec: Param) -> str:
    if spec.kind == "vector":
        return RULES[spec.rule].text
    if spec.kind == "choice":
        return " | ".join(spec.rule)
    return "true | false"


def _controller_lines(path: Path) -> list[str]:
    text = path.read_text(encoding="utf-8")
    start = text.index("\ncontroller:")
    return text[start + 1:].split("\n\n", 1)[0].splitlines()


def _yaml_rules(path: Path) -> dict[tuple[str, str], tuple[str, str]]:
    """(law, gain) -> (the rule its comment states, the comment's "default …" or "")."""
    found: dict[tuple[str, str], tuple[str, str]] = {}
    blocks: dict[str, str] = {}  # law -> its joined "# law: …" comment block
    law, block = None, None
    for line in _controller_lines(path):
        comment = re.fullmatch(r"\s*# ?(.*)", line)
        head = re.match(r"(\w+): (.*)", comment.group(1)) if comment else None
        if head and head.group(1) in CONTROLLERS:
            block = head.group(1)
            blocks[block] = head.group(2)
        elif comment and block:
            blocks[block] += " " + comment.group(1)
        else:
            block = None
        if re.fullmatch(r"  (\w+):\s*(#.*)?", line):  # a law's block-style section
            law = line.split(":")[0].strip()
        keyed = re.fullmatch(r"    (\w+): [^#]*# (.*)", line)
        if keyed and law in CONTROLLERS:
            stated = re.match(_STATED, keyed.group(2))
            default = re.search(r"default (\S+?)[;,]?$", keyed.group(2))
            found[law, keyed.group(1)] = (stated.group(0) if stated else "",
                                          default.group(1) if default else "")
    for law, text in blocks.items():
        for names, rule in re.findall(rf"((?:\w+, )*\w+) ({_STATED})", text):
            for name in names.split(", "):
                found[law, name] = (rule, "")
    return found


@pytest.mark.parametrize("path", [EMULATOR, PROTOTYPE], ids=lambda p: p.name)
def test_every_gain_named_in_the_yaml_comments_has_that_rule(path):
    stated = _yaml_rules(path)
    for (law, name), (rule, default) in stated.items():
        assert name in CONTROLLERS[law].PARAMS, f"{path.name}: {law}.{name} is no gain of {law}"
        spec = CONTROLLERS[law].PARAMS[name]
        fits = rule.endswith(" matrix") if spec.kind == "matrix" else rule == _stated(spec)
        assert fits, f"{path.name}: {law}.{name}: {rule!r}, PARAMS: {spec}"
        if default:
            assert _same(default, spec.default), f"{path.name}: {law}.{name} default {default}"
    missing = [(law, name) for law, name in PARAMS if (law, name) not in stated]
    assert not missing, f"{path.name}: no rule stated for {missing}"


def _same(text: str, value: object) -> bool:
    if isinstance(value, bool):
        return text == str(value).lower()
    if isinstance(value, str):
        return text == value
    return math.isclose(float(text), float(value))


def test_the_yaml_parser_of_this_test_sees_a_wrong_rule(tmp_path):
    bad = tmp_path / "bad.yaml"
    bad.write_text(EMULATOR.read_text(encoding="utf-8").replace(
        "eta >= 0 (switching", "eta > 0 (switching").replace(
        "width: 1.0          # > 0, per joint", "width: 1.0          # in (0, 1)"),
        encoding="utf-8")
    stated = _yaml_rules(bad)
    assert stated["ftsmc", "eta"][0] == "> 0"
    assert stated["iftstsmc", "width"][0] == "in (0, 1)"


def test_prototype_values_are_the_laws_defaults():
    cfg = config_from_text(PROTOTYPE.read_text(encoding="utf-8"), str(PROTOTYPE))
    for law, name in PARAMS:
        value = getattr(getattr(cfg.controller, law), name)
        if value is not None:
            assert value == CONTROLLERS[law].PARAMS[name].default, (law, name)


# --------------------------------------------------------------------------- docs/CONTROL.md


def _docs_table() -> dict[tuple[str, str], tuple[str, str]]:
    """(law, name) -> (rule cell entry, default cell entry) from the "Parameters" table."""
    text = (ROOT / "docs" / "CONTROL.md").read_text(encoding="utf-8")
    table = text.split("## Parameters", 1)[1].split("\n## ", 1)[0]
    rows: dict[tuple[str, str], tuple[str, str]] = {}
    law = None
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip().strip("|").split(" | ")]
        if len(cells) != 5 or not cells[1].startswith("`"):
            continue
        law = cells[0].strip("`") or law
        names = re.findall(r"`(\w+)`", cells[1])
        rules, defaults = cells[3].split(", "), cells[2].split(", ")
        for i, name in enumerate(names):
            rows[law, name] = (rules[i] if len(rules) == len(names) else cells[3],
                               defaults[i] if len(defaults) == len(names) else "")
    return rows


def test_the_docs_parameter_table_is_params():
    rows = _docs_table()
    assert sorted(rows) == sorted(PARAMS)
    for (law, name), (rule, default) in rows.items():
        spec = CONTROLLERS[law].PARAMS[name]
        if spec.kind == "vector":
            assert rule.split(",")[0] == spec.rule, (law, name, rule)
            assert _same(default, spec.default), (law, name, default)
        elif spec.kind == "choice":
            assert re.findall(r"`(\w+)`", rule) == list(spec.rule), (law, name)
        else:
            assert spec.kind in rule, (law, name, rule)


# --------------------------------------------------------------------------- a new law


def test_a_new_law_is_its_module_plus_one_registry_line(tmp_path):
    """A law registered before the config is imported gets its section, checked by its PARAMS
    (a second process, so this one's registry and config stay as they are)."""
    script = f"""
from umac_ctrl.control import gains as g
from umac_ctrl.control.pd import Pd
from umac_ctrl.control.registry import CONTROLLERS

class Pd2(Pd):
    name = "pd2"
    PARAMS = {{"kp": g.vector(1.0, "unit", "test gain"), "kd": g.vector(2.0, "positive", "d")}}

CONTROLLERS["pd2"] = Pd2
from umac_ctrl.config import config_from_text
from umac_ctrl.errors import ConfigError
text = open({str(EMULATOR)!r}, encoding="utf-8").read().replace(
    "  pd: {{kp: 100.0, kd: 20.0}}", "  pd: {{kp: 100.0, kd: 20.0}}\\n  pd2: {{kp: 1.5}}")
try:
    config_from_text(text, "x.yaml")
except ConfigError as exc:
    print("\\n".join(exc.problems))
"""
    res = subprocess.run([sys.executable, "-c", script], capture_output=True, text=True,
                         timeout=60, cwd=tmp_path)
    assert res.returncode == 0, res.stderr
    assert res.stdout.splitlines() == [
        "x.yaml: controller.pd2.kp: expected a number in (0, 1) (docs/CONTROL.md: 0 < kp < 1), got "
        "1.5"]
