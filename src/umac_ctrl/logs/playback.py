"""Play a run log back over the live server, paced by its log times (``umac-ctrl log serve``).

The channels and schemas are the file's own, so a client sees a past run exactly as it saw
the live one. Playback starts when the first client subscribes (a log is short; one started
before anyone watches would be missed), runs at ``speed`` times real time, and the server stops
at the end.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from umac_ctrl import __version__
from umac_ctrl.errors import UsageError
from umac_ctrl.logs.channels import ChannelSpec
from umac_ctrl.logs.live import LiveServer
from umac_ctrl.logs.live_address import LiveAddress
from umac_ctrl.logs.reader import read_records

# After the first subscription, the other panels of a layout get this long to subscribe.
GRACE_S = 0.5
TIME_EVERY_NS = 10_000_000  # a time broadcast every 10 ms of log time


@dataclass(frozen=True)
class Playback:
    """What was played: message count, log time span and wall time taken."""

    messages: int
    span_s: float
    wall_s: float


def check_speed(speed: float) -> float:
    """``speed`` if it is a positive finite factor, else a UsageError."""
    if not (math.isfinite(speed) and speed > 0):
        raise UsageError(f"--speed: expected a positive factor of real time, got {speed}")
    return speed


def serve_log(path: Path, address: LiveAddress, *, speed: float = 1.0,
              on_ready: Callable[[str], None] = print) -> Playback:
    """Serve the log at ``path`` on ``address`` and play it once a client subscribes.

    ``on_ready`` is given the server's URL. Raises LogError for an unreadable log or a
    refused address, UsageError for a bad ``speed``.
    """
    check_speed(speed)
    records = read_records(path)
    channels = {cid: ChannelSpec(ch.topic, records.schemas[ch.schema_id].name,
                                 records.schemas[ch.schema_id].data, dict(ch.metadata),
                                 records.schemas[ch.schema_id].encoding, ch.message_encoding)
                for cid, ch in sorted(records.channels.items())}
    messages = sorted(records.messages, key=lambda m: m.log_time)
    server = LiveServer(address, channels.values(),
                        name=f"umac_ctrl {__version__}: {Path(path).name} (playback)")
    try:
        on_ready(server.url)
        server.subscribed.wait()
        time.sleep(GRACE_S)
        return _play(server, channels, messages, speed)
    finally:
        server.stop()


def _play(server: LiveServer, channels: dict[int, ChannelSpec], messages: list,
          speed: float) -> Playback:
    start = time.monotonic()
    if not messages:
        return Playback(0, 0.0, 0.0)
    t0 = messages[0].log_time
    next_time = t0
    for msg in messages:
        delay = start + (msg.log_time - t0) * 1e-9 / speed - time.monotonic()
        if delay > 0:
            time.sleep(delay)
        server.publish(channels[msg.channel_id].topic, msg.data, msg.log_time)
        if msg.log_time >= next_time:
            server.broadcast_time(msg.log_time)
            next_time = msg.log_time + TIME_EVERY_NS
    return Playback(len(messages), (messages[-1].log_time - t0) * 1e-9,
                    time.monotonic() - start)
