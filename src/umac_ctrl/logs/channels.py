"""The channels of a run log as registered by the MCAP writer and the live server alike.

One description per topic (schema name, encoding and bytes, channel metadata), so that a
Foxglove client connected to a live run sees exactly the channels and schemas of the file.
"""

from __future__ import annotations

import json
from dataclasses import dataclass

from umac_ctrl.logs import schemas


@dataclass(frozen=True)
class ChannelSpec:
    """One channel: its topic, message encoding, schema and metadata."""

    topic: str
    schema_name: str
    schema_data: bytes
    metadata: dict[str, str]
    schema_encoding: str = "jsonschema"
    message_encoding: str = "json"


def run_channels(n_joints: int, joint_names: list[str]) -> list[ChannelSpec]:
    """The channels of a run log with ``n_joints`` joints named ``joint_names``."""
    metadata = {"joint_names": json.dumps(joint_names)}
    return [ChannelSpec(topic, schema["title"], json.dumps(schema).encode(), dict(metadata))
            for topic, schema in schemas.channel_schemas(n_joints).items()]
