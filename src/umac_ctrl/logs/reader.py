"""Reading run logs: complete files through the summary, truncated ones record by record.

``read_records`` gives the raw MCAP content (what ``repair`` rewrites); ``read_log`` decodes
it into per-channel numpy arrays, events, loop statistics and metadata.
"""

from __future__ import annotations

import json
import os
import struct
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import zstandard
from mcap.exceptions import McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema
from mcap.stream_reader import StreamReader, breakup_chunk

from umac_ctrl.logs import schemas
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.sample import JOINT_FIELDS

MAGIC = b"\x89MCAP0\r\n"
# What the mcap library raises on a cut or damaged tail (short read, bad length, bad zstd
# frame, bad CRC, half a UTF-8 string).
CUT_ERRORS = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError)


@dataclass
class Records:
    """The raw content of an MCAP file, in file order."""

    complete: bool  # it had a valid summary section
    schemas: dict[int, Schema] = field(default_factory=dict)
    channels: dict[int, Channel] = field(default_factory=dict)
    messages: list[Message] = field(default_factory=list)
    metadata: list[Metadata] = field(default_factory=list)
    attachments: list[Attachment] = field(default_factory=list)
    cut_at: int | None = None  # byte offset where a truncated file stopped being readable


def read_records(path: str | os.PathLike[str]) -> Records:
    """Every readable record of ``path``. Raises LogError if it is not an MCAP file."""
    path = Path(path)
    try:
        with open(path, "rb") as fh:
            if fh.read(len(MAGIC)) != MAGIC:
                raise LogError(f"{path}: not an MCAP file")
            fh.seek(-len(MAGIC), os.SEEK_END)
            if fh.read(len(MAGIC)) == MAGIC:
                fh.seek(0)
                records = _read_indexed(fh)
                if records is not None:
                    return records
            fh.seek(0)
            return _read_stream(fh)
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from exc


def _read_indexed(fh) -> Records | None:
    try:
        reader = make_reader(fh)
        summary = reader.get_summary()
        if summary is None:
            return None
        records = Records(complete=True, schemas=dict(summary.schemas),
                          channels=dict(summary.channels))
        records.messages = [m for _, _, m in reader.iter_messages(log_time_order=False)]
        records.metadata = list(reader.iter_metadata())
        records.attachments = list(reader.iter_attachments())
        return records
    except CUT_ERRORS:
        return None  # a damaged summary: the record-by-record path salvages what it can


def _read_stream(fh) -> Records:
    records = Records(complete=False)
    size = os.fstat(fh.fileno()).st_size
    stream = StreamReader(fh, emit_chunks=True, record_size_limit=size)
    offset = 0
    try:
        for record in stream.records:
            if isinstance(record, Chunk):
                _add(records, breakup_chunk(record, validate_crc=True))
            else:
                _add(records, [record])
            offset = fh.tell()
    except CUT_ERRORS:
        records.cut_at = offset
    return records


def _add(records: Records, items) -> None:
    for item in items:
        if isinstance(item, Message):
            records.messages.append(item)
        elif isinstance(item, Schema):
            records.schemas[item.id] = item
        elif isinstance(item, Channel):
            records.channels[item.id] = item
        elif isinstance(item, Metadata):
            records.metadata.append(item)
        elif isinstance(item, Attachment):
            records.attachments.append(item)


@dataclass
class RunLog:
    """A decoded run log. ``state``, ``control`` and ``loop`` map field names (``cycle``,
    ``t`` and the channel's fields) to arrays with one entry per logged cycle; joint fields
    have shape (cycles, n_joints)."""

    path: Path
    complete: bool
    joint_names: list[str]
    metadata: dict[str, dict[str, str]]
    attachments: dict[str, bytes]
    counts: dict[str, int]
    state: dict[str, np.ndarray]
    control: dict[str, np.ndarray]
    loop: dict[str, np.ndarray]
    stats: list[dict[str, Any]]
    events: list[dict[str, Any]]
    time_span_ns: tuple[int, int] | None  # first and last message log time

    @property
    def n_joints(self) -> int:
        return len(self.joint_names)

    @property
    def cycles(self) -> int:
        return len(self.state["t"])

    @property
    def run(self) -> dict[str, str]:
        """The ``run`` metadata record (config, controller, … see ``meta``)."""
        return self.metadata.get("run", {})

    @property
    def summary(self) -> dict[str, Any] | None:
        """The decoded ``run_summary`` record, or None if the run never closed its log."""
        raw = self.metadata.get("run_summary")
        if raw is None:
            return None
        out: dict[str, Any] = {}
        for key, value in raw.items():
            try:
                out[key] = value if key == "stop_reason" else json.loads(value)
            except ValueError:
                out[key] = value
        return out

    @property
    def stop_reason(self) -> str | None:
        summary = self.summary
        return None if summary is None else summary.get("stop_reason")

    @property
    def duration_s(self) -> float:
        """Nominal time covered by the logged cycles."""
        t = self.state["t"]
        return float(t[-1] - t[0]) if len(t) else 0.0


def _decode_array_channel(datas: list[bytes], names: tuple[str, ...], n: int,
                          source: Path) -> dict[str, np.ndarray]:
    try:
        objs = json.loads(b"[" + b",".join(datas) + b"]")
        out = {"cycle": np.array([o["cycle"] for o in objs], dtype=np.int64),
               "t": np.array([o["t"] for o in objs], dtype=float)}
        for name in names:
            values = np.array([o[name] for o in objs], dtype=float)
            out[name] = values.reshape(-1, n) if name in JOINT_FIELDS else values
    except (ValueError, KeyError, TypeError) as exc:
        raise LogError(f"{source}: malformed message: {exc}") from exc
    return out


def read_log(path: str | os.PathLike[str]) -> RunLog:
    """Decode a run log (complete or truncated). Raises LogError if it is not one."""
    path = Path(path)
    records = read_records(path)
    metadata: dict[str, dict[str, str]] = {}
    for m in records.metadata:
        metadata[m.name] = dict(m.metadata)
    layout = metadata.get("layout")
    if layout is None:
        raise LogError(f"{path}: not a umac_ctrl run log (no layout metadata)")
    try:
        joint_names = list(json.loads(layout["joint_names"]))
    except (KeyError, ValueError) as exc:
        raise LogError(f"{path}: damaged layout metadata") from exc
    n = len(joint_names)
    by_topic: dict[str, list[bytes]] = {}
    start = end = None
    for msg in records.messages:
        channel = records.channels.get(msg.channel_id)
        if channel is None:
            continue
        by_topic.setdefault(channel.topic, []).append(msg.data)
        start = msg.log_time if start is None else min(start, msg.log_time)
        end = msg.log_time if end is None else max(end, msg.log_time)
    # A cut can fall between the messages of one cycle: keep the cycles every channel has.
    complete_cycles = min(len(by_topic.get(topic, [])) for topic in schemas.CYCLE_CHANNELS)
    arrays = {topic: _decode_array_channel(by_topic.get(topic, [])[:complete_cycles], names, n,
                                           path)
              for topic, names in schemas.CYCLE_CHANNELS.items()}
    try:
        stats = [json.loads(d) for d in by_topic.get(schemas.LOOP_STATS, [])]
        events = [json.loads(d) for d in by_topic.get(schemas.EVENTS, [])]
    except ValueError as exc:
        raise LogError(f"{path}: malformed message: {exc}") from exc
    return RunLog(
        path=path, complete=records.complete, joint_names=joint_names, metadata=metadata,
        attachments={a.name: a.data for a in records.attachments},
        counts={topic: len(d) for topic, d in by_topic.items()},
        state=arrays[schemas.STATE], control=arrays[schemas.CONTROL], loop=arrays[schemas.LOOP],
        stats=stats, events=events,
        time_span_ns=None if start is None else (start, end))
