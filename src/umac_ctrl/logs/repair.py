"""``log repair``: rewrite whatever a truncated log still holds as a complete MCAP file."""

from __future__ import annotations

import os
from collections import Counter
from dataclasses import dataclass
from pathlib import Path

from mcap.writer import CompressionType, Writer

from umac_ctrl.logs import schemas
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.reader import read_records

TRUNCATED_REASON = "log truncated (writer stopped without closing it); repaired"


@dataclass(frozen=True)
class RepairResult:
    """What a repair saved."""

    source: Path
    output: Path
    was_complete: bool
    messages: int
    cycles: int
    span_s: float  # log time from the first to the last saved message
    cut_at: int | None  # byte offset where the source stopped being readable


def default_output(path: Path) -> Path:
    """``LOG.mcap`` → ``LOG.repaired.mcap``."""
    return path.with_name(f"{path.stem}.repaired{path.suffix or '.mcap'}")


def repair(source: str | os.PathLike[str], output: str | os.PathLike[str] | None = None,
           *, chunk_size: int = 1 << 20) -> RepairResult:
    """Write every readable record of ``source`` to ``output`` (default ``default_output``)
    as a complete, indexed file. A log that never closed gets a ``run_summary`` saying so.
    Never overwrites anything; raises LogError for unreadable input or an existing output."""
    source = Path(source)
    output = default_output(source) if output is None else Path(output)
    if output.exists() or output.resolve() == source.resolve():
        raise LogError(f"{output}: exists; refusing to overwrite it")
    records = read_records(source)
    if not any(m.name == "layout" for m in records.metadata):
        raise LogError(f"{source}: not a umac_ctrl run log (no layout metadata)")
    topics = {cid: ch.topic for cid, ch in records.channels.items()}
    per_topic = Counter(topics.get(m.channel_id) for m in records.messages)
    cycles = min(per_topic[topic] for topic in schemas.CYCLE_CHANNELS)  # whole cycles only
    try:
        with open(output, "xb") as fh:
            writer = Writer(fh, chunk_size=chunk_size, compression=CompressionType.ZSTD)
            writer.start(profile="", library="umac_ctrl log repair")
            schema_ids = {old: writer.register_schema(s.name, s.encoding, s.data)
                          for old, s in sorted(records.schemas.items())}
            channel_ids = {old: writer.register_channel(c.topic, c.message_encoding,
                                                        schema_ids.get(c.schema_id, 0),
                                                        dict(c.metadata))
                           for old, c in sorted(records.channels.items())}
            has_summary = False
            for m in records.metadata:
                has_summary |= m.name == "run_summary"
                writer.add_metadata(m.name, dict(m.metadata))
            for a in records.attachments:
                writer.add_attachment(a.create_time, a.log_time, a.name, a.media_type, a.data)
            saved = 0
            for msg in records.messages:
                if msg.channel_id in channel_ids:
                    writer.add_message(channel_ids[msg.channel_id], msg.log_time, msg.data,
                                       msg.publish_time, msg.sequence)
                    saved += 1
            if not has_summary:
                writer.add_metadata("run_summary", {
                    "stop_reason": TRUNCATED_REASON, "cycles": str(cycles), "drops": "null",
                    "event_drops": "null"})
            writer.add_metadata("repair", {"source": str(source), "messages": str(saved),
                                           "cut_at": str(records.cut_at)})
            writer.finish()
    except OSError as exc:
        raise LogError(f"{output}: cannot write: {exc.strerror or exc}") from exc
    times = [m.log_time for m in records.messages]
    span = (max(times) - min(times)) / 1e9 if times else 0.0
    return RepairResult(source, output, records.complete, saved, cycles, span, records.cut_at)
