"""Fault injection on the emulator's links: what a bad network or a sick controller does.

Every knob acts on replies (the request is always executed, as on a real controller that
answered into a lossy link), decided by one seeded generator so a run is repeatable:

- ``drop``: probability that a reply is not sent.
- ``delay_ms`` + ``jitter_ms``: each reply waits delay + U(0, jitter) ms (on top of
  ``latency_us``, the controller's own command latency, ``plant.command_latency_us``).
- ``corrupt``: probability that one byte of a reply is flipped.
- ``truncate``: probability that a reply loses its second half (its terminator with it).
- ``duplicate``: probability that a reply is sent twice.
- ``stale``: probability that a reply is the previous request's reply instead.
- ``stall``: stop answering altogether (requests are still executed).
- ``close_after``: close a TCP connection after this many requests (0 = never).
"""

from __future__ import annotations

import random
from dataclasses import asdict, dataclass, fields
from typing import Any


class FaultConfigError(ValueError):
    """An unknown fault knob or a value out of its range."""


@dataclass
class FaultConfig:
    """The fault knobs (all off by default)."""

    drop: float = 0.0
    delay_ms: float = 0.0
    jitter_ms: float = 0.0
    corrupt: float = 0.0
    truncate: float = 0.0
    duplicate: float = 0.0
    stale: float = 0.0
    stall: bool = False
    close_after: int = 0
    latency_us: float = 0.0
    latency_jitter_us: float = 0.0

    def update(self, changes: dict[str, Any]) -> None:
        """Set knobs from a mapping (the control socket, the command line); validated."""
        known = {f.name: f.type for f in fields(self)}
        for key, value in changes.items():
            if key not in known:
                raise FaultConfigError(f"unknown fault {key!r}; known: {', '.join(known)}")
            if key == "stall":
                if not isinstance(value, bool):
                    raise FaultConfigError("stall must be true or false")
                self.stall = value
                continue
            if isinstance(value, bool) or not isinstance(value, int | float):
                raise FaultConfigError(f"{key} must be a number, got {value!r}")
            if key == "close_after":
                if value < 0 or int(value) != value:
                    raise FaultConfigError("close_after must be a whole number >= 0")
                self.close_after = int(value)
                continue
            if key in _PROBABILITIES and not 0 <= value <= 1:
                raise FaultConfigError(f"{key} is a probability in [0, 1], got {value}")
            if value < 0:
                raise FaultConfigError(f"{key} must be >= 0, got {value}")
            setattr(self, key, float(value))

    def as_dict(self) -> dict[str, Any]:
        return asdict(self)


_PROBABILITIES = ("drop", "corrupt", "truncate", "duplicate", "stale")


@dataclass
class Outgoing:
    """What to do with one reply: send ``packets`` after ``delay_s``, then maybe close."""

    packets: list[bytes]
    delay_s: float
    close: bool = False


class FaultInjector:
    """Applies a FaultConfig to the replies of one link (its own ``previous`` reply)."""

    def __init__(self, config: FaultConfig, rng: random.Random) -> None:
        self.config = config
        self.rng = rng

    def apply(self, reply: bytes, link: dict[str, Any]) -> Outgoing:
        """The fate of ``reply`` on a link whose state (request count, last reply) is ``link``."""
        c, rng = self.config, self.rng
        link["requests"] = link.get("requests", 0) + 1
        close = bool(c.close_after) and link["requests"] >= c.close_after
        previous = link.get("previous")
        link["previous"] = reply
        delay = c.latency_us * 1e-6 + c.delay_ms * 1e-3
        if c.latency_jitter_us:
            delay += rng.uniform(0.0, c.latency_jitter_us) * 1e-6
        if c.jitter_ms:
            delay += rng.uniform(0.0, c.jitter_ms) * 1e-3
        if c.stall or (c.drop and rng.random() < c.drop):
            return Outgoing([], 0.0, close)
        if c.stale and previous is not None and rng.random() < c.stale:
            reply = previous
        if c.corrupt and reply and rng.random() < c.corrupt:
            i = rng.randrange(len(reply))
            reply = reply[:i] + bytes([reply[i] ^ (1 << rng.randrange(8))]) + reply[i + 1 :]
        if c.truncate and len(reply) > 1 and rng.random() < c.truncate:
            reply = reply[: len(reply) // 2]
        packets = [reply]
        if c.duplicate and rng.random() < c.duplicate:
            packets.append(reply)
        return Outgoing(packets, delay, close)
