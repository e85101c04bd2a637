"""Channels of a run log: their JSON schemas and the encoding of sample rows into messages.

Every message is JSON. Floats are written with Python's shortest round-trip repr, so a value
read back is bit-identical to the one logged. JSON has no NaN or infinity: a non-finite value
is written as the string ``"NaN"``, ``"Infinity"`` or ``"-Infinity"`` (what ``float()`` parses
back), and the schemas allow exactly those strings wherever a number may be.
"""

from __future__ import annotations

import json
import math
from typing import Any

from umac_ctrl.logs.sample import SampleLayout

STATE, CONTROL, LOOP, LOOP_STATS, EVENTS = "/state", "/control", "/loop", "/loop/stats", "/events"

# Per-cycle channels and the row fields each carries (besides cycle and t).
CYCLE_CHANNELS: dict[str, tuple[str, ...]] = {
    STATE: ("q", "dq", "q_ref", "dq_ref", "ddq_ref", "e"),
    CONTROL: ("u_raw", "u_sat", "out_pct", "s", "w", "fhat", "wnorm", "saturated"),
    LOOP: ("t_wall", "lateness_us", "compute_us", "rtt_us", "comm_fail"),
}
SCALAR_FIELDS = frozenset(("t_wall", "lateness_us", "compute_us", "rtt_us", "saturated",
                           "comm_fail"))

NONFINITE = ("NaN", "Infinity", "-Infinity")
_NUMBER: dict[str, Any] = {"anyOf": [{"type": "number"}, {"enum": list(NONFINITE)}]}

# foxglove.Log levels
LEVELS = {"debug": 1, "info": 2, "warning": 3, "error": 4, "fatal": 5}


def _cycle_schema(topic: str, n_joints: int) -> dict[str, Any]:
    props: dict[str, Any] = {
        "cycle": {"type": "integer", "description": "loop cycle index k"},
        "t": {**_NUMBER, "description": "nominal time k·dt, s"},
    }
    for name in CYCLE_CHANNELS[topic]:
        if name in SCALAR_FIELDS:
            props[name] = dict(_NUMBER)
        else:
            props[name] = {
                "type": "array", "items": _NUMBER, "minItems": n_joints, "maxItems": n_joints,
                "description": "one value per joint, in machine.joints order",
            }
    return {
        "title": f"umac_ctrl{topic.replace('/', '.')}",
        "type": "object",
        "properties": props,
        "required": list(props),
        "additionalProperties": False,
    }


EVENT_SCHEMA: dict[str, Any] = {
    "title": "foxglove.Log",
    "type": "object",
    "properties": {
        "timestamp": {
            "type": "object",
            "properties": {"sec": {"type": "integer", "minimum": 0},
                           "nsec": {"type": "integer", "minimum": 0, "maximum": 999999999}},
            "required": ["sec", "nsec"],
        },
        "level": {"type": "integer", "minimum": 1, "maximum": 5,
                  "description": "1 debug, 2 info, 3 warning, 4 error, 5 fatal"},
        "message": {"type": "string"},
        "name": {"type": "string"},
        "file": {"type": "string"},
        "line": {"type": "integer", "minimum": 0},
    },
    "required": ["timestamp", "level", "message", "name", "file", "line"],
}

STATS_SCHEMA: dict[str, Any] = {
    "title": "umac_ctrl.loop.stats",
    "type": "object",
    "description": "the loop's statistics dict, once a second",
}


def channel_schemas(n_joints: int) -> dict[str, dict[str, Any]]:
    """The JSON schema of every channel, by topic."""
    schemas = {topic: _cycle_schema(topic, n_joints) for topic in CYCLE_CHANNELS}
    schemas[LOOP_STATS] = STATS_SCHEMA
    schemas[EVENTS] = EVENT_SCHEMA
    return schemas


def _tag_nonfinite(obj: Any) -> Any:
    if isinstance(obj, float):
        if math.isfinite(obj):
            return obj
        return "NaN" if math.isnan(obj) else ("Infinity" if obj > 0 else "-Infinity")
    if isinstance(obj, dict):
        return {k: _tag_nonfinite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_tag_nonfinite(v) for v in obj]
    return obj


def dumps(obj: Any) -> bytes:
    """Compact strict JSON with non-finite floats as the strings of ``NONFINITE``."""
    try:
        return json.dumps(obj, separators=(",", ":"), allow_nan=False).encode()
    except ValueError:  # a non-finite float somewhere: the slow path tags it
        return json.dumps(_tag_nonfinite(obj), separators=(",", ":"), allow_nan=False).encode()


def nonfinite_safe(obj: Any) -> Any:
    """``obj`` (JSON-able) with every non-finite float replaced by its ``NONFINITE`` string."""
    return _tag_nonfinite(obj)


class RowEncoder:
    """Turns blocks of sample rows into the per-cycle messages of ``CYCLE_CHANNELS``."""

    def __init__(self, layout: SampleLayout) -> None:
        self.layout = layout
        self._fields = {
            topic: [(name, getattr(layout, name)) for name in names]
            for topic, names in CYCLE_CHANNELS.items()
        }

    def encode(self, row: list[float], finite: bool) -> dict[str, bytes]:
        """Messages by topic for one row (``row`` from ndarray.tolist(); ``finite`` says the
        fast path may be used: no value needs the non-finite encoding)."""
        lay = self.layout
        cycle = row[lay.cycle]
        head = {"cycle": int(cycle) if math.isfinite(cycle) else cycle, "t": row[lay.t]}
        out = {}
        for topic, fields in self._fields.items():
            msg = dict(head)
            for name, index in fields:
                msg[name] = row[index]
            out[topic] = json.dumps(msg, separators=(",", ":")).encode() if finite else dumps(msg)
        return out
