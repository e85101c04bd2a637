"""Reading run logs record by record, complete files and truncated ones alike.

``read_records`` gives the raw MCAP content (what ``repair`` rewrites); ``read_log`` decodes
it into per-channel numpy arrays, events, loop statistics and metadata. The mcap library
reads the file's records; the message records inside chunks, tens of thousands a minute,
are unpacked here with one ``struct`` call each, several times faster than the library's
general path (which still parses a chunk's schema and channel records).
"""

from __future__ import annotations

import io
import json
import os
import struct
import zlib
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import lz4.frame
import numpy as np
import zstandard
from mcap.data_stream import ReadDataStream
from mcap.exceptions import McapError
from mcap.opcode import Opcode
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Chunk, Message, Metadata, Schema

from umac_ctrl.logs import schemas
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.sample import JOINT_FIELDS

MAGIC = b"\x89MCAP0\r\n"
# What the mcap library raises on a cut or damaged tail (short read, bad length, bad zstd
# frame, bad CRC, half a UTF-8 string).
CUT_ERRORS = (McapError, struct.error, ValueError, EOFError, zstandard.ZstdError,
              RuntimeError)
_RECORD_HEAD = struct.Struct("<BQ")  # opcode, length
_MESSAGE_HEAD = struct.Struct("<HIQQ")  # channel id, sequence, log time, publish time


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
            complete = fh.read(len(MAGIC)) == MAGIC and _has_summary(fh)
            fh.seek(0)
            records = _read_stream(fh)
            records.complete = complete and records.cut_at is None
            return records
    except OSError as exc:
        raise LogError(f"{path}: cannot read: {exc.strerror or exc}") from exc


def _has_summary(fh) -> bool:
    """Whether the file ends in a valid summary section (a writer that finished)."""
    try:
        fh.seek(0)
        return make_reader(fh).get_summary() is not None
    except CUT_ERRORS:
        return False


def _read_stream(fh) -> Records:
    """Every record up to the footer or to where the file stops being readable."""
    records = Records(complete=False)
    size = os.fstat(fh.fileno()).st_size
    offset = fh.seek(len(MAGIC))
    try:
        while True:
            head = fh.read(_RECORD_HEAD.size)
            if len(head) < _RECORD_HEAD.size:
                raise EOFError("the file ends inside a record header")
            opcode, length = _RECORD_HEAD.unpack(head)
            if opcode == Opcode.FOOTER:
                break
            if length > size - offset - _RECORD_HEAD.size:
                raise EOFError("a record runs past the end of the file")
            body = fh.read(length)
            kind = _RECORDS.get(opcode)
            if kind is Chunk:
                _add(records, _chunk_records(Chunk.read(ReadDataStream(io.BytesIO(body)))))
            elif kind is Message:
                _add(records, [Message.read(ReadDataStream(io.BytesIO(body)), length)])
            elif kind is not None:
                _add(records, [kind.read(ReadDataStream(io.BytesIO(body)))])
            # Indexes, statistics and the like only summarise what was read already.
            offset += _RECORD_HEAD.size + length
    except CUT_ERRORS:
        records.cut_at = offset
    return records


_RECORDS = {Opcode.CHUNK: Chunk, Opcode.MESSAGE: Message, Opcode.SCHEMA: Schema,
            Opcode.CHANNEL: Channel, Opcode.METADATA: Metadata, Opcode.ATTACHMENT: Attachment}


def _chunk_records(chunk: Chunk) -> list:
    """The records of a chunk, its CRC checked (a mismatch raises ValueError)."""
    if chunk.compression == "zstd":
        data = zstandard.ZstdDecompressor().decompress(chunk.data,
                                                       max_output_size=chunk.uncompressed_size)
    elif chunk.compression == "lz4":
        data = lz4.frame.decompress(chunk.data)
    elif chunk.compression == "":
        data = chunk.data
    else:
        raise ValueError(f"unknown chunk compression {chunk.compression!r}")
    if chunk.uncompressed_crc != 0 and zlib.crc32(data) != chunk.uncompressed_crc:
        raise ValueError("chunk CRC mismatch")
    out: list = []
    pos, end = 0, len(data)
    while pos < end:
        opcode, length = _RECORD_HEAD.unpack_from(data, pos)
        pos += _RECORD_HEAD.size
        if pos + length > end:
            raise ValueError("a chunk record runs past the chunk")
        if opcode == Opcode.MESSAGE:
            channel, sequence, log_time, publish_time = _MESSAGE_HEAD.unpack_from(data, pos)
            out.append(Message(channel_id=channel, sequence=sequence, log_time=log_time,
                               publish_time=publish_time,
                               data=data[pos + _MESSAGE_HEAD.size:pos + length]))
        elif opcode in (Opcode.CHANNEL, Opcode.SCHEMA):
            stream = ReadDataStream(io.BytesIO(data[pos:pos + length]))
            out.append((Channel if opcode == Opcode.CHANNEL else Schema).read(stream))
        pos += length
    return out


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
