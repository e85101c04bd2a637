"""What the loop process hands the writer process when it starts it.

Kept apart from ``writer`` so that the loop process never imports the MCAP library.
"""

from __future__ import annotations

from dataclasses import dataclass

from umac_ctrl.logs.ring import RingSpec


@dataclass
class WriterInit:
    """Everything the writer process needs, sent once on its stdin."""

    path: str
    n_joints: int
    joint_names: list[str]
    metadata: dict[str, str]
    attachments: dict[str, bytes]
    chunk_size: int
    flush_interval_s: float
    start_ns: int  # wall-clock epoch ns of the run's start: rows' t_wall counts from it
    clock_name: str
    producer_pid: int
    samples: RingSpec
    messages: RingSpec
    live: tuple[str, int] | None = None  # host, port to serve the channels live on
