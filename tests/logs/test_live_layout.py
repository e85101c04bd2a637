"""The Foxglove layout shipped with the package: every channel and field it plots exists in
the run log's schemas, and it shows what a lab engineer watches."""

from __future__ import annotations

import importlib.resources
import json
import re

import pytest

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.logs.channels import run_channels

PATH = re.compile(r"(?P<topic>/[a-z/_]+?)\.(?P<field>[a-z_]+)(?:\[(?P<index>\d+)\])?")
NUMBER = {"anyOf": [{"type": "number"}, {"enum": ["NaN", "Infinity", "-Infinity"]}]}


@pytest.fixture(scope="module")
def layout() -> dict:
    ref = importlib.resources.files("umac_ctrl") / "data" / "foxglove-layout.json"
    return json.loads(ref.read_text())


@pytest.fixture(scope="module")
def cfg():
    return load_config(default_config_path())


def _schemas(cfg) -> dict[str, dict]:
    return {spec.topic: json.loads(spec.schema_data)
            for spec in run_channels(cfg.n_joints, [j.name for j in cfg.machine.joints])}


def _panels_in(node) -> list[str]:
    if isinstance(node, str):
        return [node]
    return _panels_in(node["first"]) + _panels_in(node["second"])


def _plotted(layout) -> list[str]:
    return [path["value"] for pid, panel in layout["configById"].items()
            if pid.startswith("Plot!") for path in panel["paths"]]


def test_every_panel_is_placed_and_every_placed_panel_is_configured(layout):
    placed = _panels_in(layout["layout"])
    assert sorted(placed) == sorted(layout["configById"])


def test_every_plotted_path_is_a_numeric_field_of_the_logged_schemas(layout, cfg):
    schemas = _schemas(cfg)
    for value in _plotted(layout):
        match = PATH.fullmatch(value)
        assert match, value
        props = schemas[match["topic"]]["properties"]
        field = props[match["field"]]
        if match["index"] is None:
            assert field == NUMBER, value
        else:
            assert field["type"] == "array" and field["items"] == NUMBER, value
            assert int(match["index"]) < field["maxItems"] == cfg.n_joints, value


def test_the_event_log_and_the_statistics_panels_name_logged_channels(layout, cfg):
    schemas = _schemas(cfg)
    panels = layout["configById"]
    logs = [p["topicToRender"] for pid, p in panels.items() if pid.startswith("Log!")]
    assert logs == ["/events"] and schemas["/events"]["title"] == "foxglove.Log"
    raw = [p["topicPath"] for pid, p in panels.items() if pid.startswith("RawMessages!")]
    assert raw and all(topic in schemas for topic in raw)


def test_it_shows_each_joint_against_its_reference_the_drives_and_the_loop(layout, cfg):
    plotted = set(_plotted(layout))
    for i in range(cfg.n_joints):
        assert {f"/state.q[{i}]", f"/state.q_ref[{i}]", f"/state.e[{i}]",
                f"/control.out_pct[{i}]"} <= plotted
    assert {"/control.saturated", "/loop.lateness_us", "/loop.rtt_us"} <= plotted
    # q and q_ref of a joint share a panel, so the one is seen against the other
    for panel in layout["configById"].values():
        values = {p["value"] for p in panel.get("paths", [])}
        for i in range(cfg.n_joints):
            assert (f"/state.q[{i}]" in values) == (f"/state.q_ref[{i}]" in values)
