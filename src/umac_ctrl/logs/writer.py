"""The log writer process: drains the shared rings into an MCAP file.

Run as ``python -m umac_ctrl.logs.writer`` by ``RunLogger``; it reads its ``WriterInit`` as
a pickle on stdin, opens the file, writes schemas, metadata and attachments, says ``ready`` on
stdout and then loops: drain, encode, write, flush at least every ``flush_interval_s``. It
finishes the file (stop event, ``run_summary`` metadata, summary section) when the producer
sends ``close``, when it receives SIGTERM, or when the producer process disappears.

With ``init.live`` set it also serves every message it writes over the Foxglove WebSocket
protocol (``umac_ctrl.logs.live``) — except the rows of a drain that leaves it behind the loop
(``LIVE_BEHIND_ROWS`` or more still queued): those go to the file only, so a live client never
costs the file a row.
"""

from __future__ import annotations

import json
import math
import os
import pickle
import platform
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
from mcap.writer import CompressionType, Writer

from umac_ctrl import __version__
from umac_ctrl.logs import schemas
from umac_ctrl.logs.channels import run_channels
from umac_ctrl.logs.handoff import WriterInit
from umac_ctrl.logs.ring import Ring
from umac_ctrl.logs.sample import SampleLayout

POLL_S = 0.005  # idle sleep; at 1 kHz the sample ring holds seconds, so this is plenty
DROP_REPORT_S = 1.0  # at most one "samples dropped" event per this interval
# The writer needs about 15 % of a core at 1 kHz, on average. At nice 5 it still gets about a
# quarter of a core against a competing nice-0 process (so the ring does not overflow), yet
# yields to the loop whenever both are runnable. Nice 19 would starve it under such a load.
WRITER_NICE = 5
BATCH = 1024  # rows encoded per drain, so messages and flushes interleave under load
LIVE_BEHIND_ROWS = 256  # a quarter of a second at 1 kHz; in step, a drain leaves a handful


def environment() -> dict[str, str]:
    """Versions, host and git revision for the ``environment`` metadata record."""
    env = {
        "umac_ctrl": __version__,
        "python": platform.python_version(),
        "numpy": np.__version__,
        "host": socket.gethostname(),
        "platform": platform.platform(),
    }
    try:
        from importlib.metadata import version

        env["mcap"] = version("mcap")
    except Exception:  # metadata missing in odd installs: the record just lacks the key
        pass
    repo = Path(__file__).resolve().parent
    try:
        rev = subprocess.run(["git", "-C", str(repo), "rev-parse", "HEAD"], capture_output=True,
                             text=True, timeout=2.0, check=False)
        if rev.returncode == 0:
            env["git_revision"] = rev.stdout.strip()
    except (OSError, subprocess.TimeoutExpired):
        pass
    return env


class LogFile:
    """The MCAP file being written: channels registered, rows and records encoded."""

    def __init__(self, init: WriterInit, live=None) -> None:
        self.init = init
        self.live = live  # a umac_ctrl.logs.live.LiveServer, or None
        self.layout = SampleLayout(init.n_joints)
        self.encoder = schemas.RowEncoder(self.layout)
        self.rows_written = 0
        self._fh = open(init.path, "wb")  # noqa: SIM115 - closed in finish()
        self._mcap = Writer(self._fh, chunk_size=init.chunk_size,
                            compression=CompressionType.ZSTD)
        self._mcap.start(profile="", library=f"umac_ctrl/{__version__}")
        names = json.dumps(init.joint_names)
        self._channels: dict[str, int] = {}
        for spec in run_channels(init.n_joints, init.joint_names):
            sid = self._mcap.register_schema(spec.schema_name, spec.schema_encoding,
                                             spec.schema_data)
            self._channels[spec.topic] = self._mcap.register_channel(
                spec.topic, spec.message_encoding, sid, spec.metadata)
        self._mcap.add_metadata("run", dict(init.metadata))
        self._mcap.add_metadata("environment", {**environment(), "clock": init.clock_name,
                                                "start_time_ns": str(init.start_ns)})
        self._mcap.add_metadata("layout", {
            "n_joints": str(init.n_joints),
            "joint_names": names,
            "fields": json.dumps(SampleLayout.field_names()),
            "nonfinite": "non-finite floats are the JSON strings NaN, Infinity, -Infinity",
        })
        for name, data in init.attachments.items():
            self._mcap.add_attachment(init.start_ns, init.start_ns, name, "text/plain", data)
        self.flush()

    def log_time(self, t_wall: float) -> int:
        """Epoch ns of a row's ``t_wall`` (seconds since the run's start)."""
        return self.init.start_ns + max(0, round(t_wall * 1e9))

    def write_rows(self, block: np.ndarray, *, stream: bool = True) -> None:
        """Write ``block``'s rows; serve them live too if ``stream`` (and live is on)."""
        lay = self.layout
        live = self.live if stream else None
        finite = np.isfinite(block).all(axis=1).tolist()
        start = self.init.start_ns
        for row, ok in zip(block.tolist(), finite, strict=True):
            cycle, t, t_wall = row[lay.cycle], row[lay.t], row[lay.t_wall]
            seq = int(cycle) if ok or math.isfinite(cycle) else 0
            # log time from the loop clock, publish time from the nominal schedule
            log_t = self.log_time(t_wall) if ok or math.isfinite(t_wall) else start
            pub_t = start + max(0, round(t * 1e9)) if ok or math.isfinite(t) else start
            for topic, data in self.encoder.encode(row, ok).items():
                self._mcap.add_message(self._channels[topic], log_t, data, pub_t, seq)
                if live is not None:
                    live.publish(topic, data, log_t)
        self.rows_written += len(block)
        if live is not None and len(block):
            live.broadcast_time(log_t)

    def write_event(self, level: int, text: str, name: str, file: str, line: int,
                    time_ns: int) -> None:
        msg = {"timestamp": {"sec": time_ns // 1_000_000_000, "nsec": time_ns % 1_000_000_000},
               "level": level, "message": text, "name": name, "file": file, "line": line}
        data = schemas.dumps(msg)
        self._mcap.add_message(self._channels[schemas.EVENTS], time_ns, data, time_ns)
        if self.live is not None:
            self.live.publish(schemas.EVENTS, data, time_ns)

    def write_stats(self, data: bytes, time_ns: int) -> None:
        self._mcap.add_message(self._channels[schemas.LOOP_STATS], time_ns, data, time_ns)
        if self.live is not None:
            self.live.publish(schemas.LOOP_STATS, data, time_ns)

    def flush(self) -> None:
        self._mcap.flush()
        os.fsync(self._fh.fileno())  # flushed means on disk: a power cut loses no more

    def finish(self, stop_reason: str, summary: dict[str, str], drops: int,
               event_drops: int) -> None:
        now = time.time_ns()
        self.write_event(2, f"run stopped: {stop_reason}", "umac_ctrl.logs", __file__, 0, now)
        record = {"stop_reason": stop_reason, "cycles": str(self.rows_written),
                  "drops": str(drops), "event_drops": str(event_drops)}
        self._mcap.add_metadata("run_summary", {**summary, **record})
        self._mcap.finish()
        self._fh.flush()
        os.fsync(self._fh.fileno())
        self._fh.close()
        if self.live is not None:
            self.live.stop()


class WriterLoop:
    """Drains the rings into a ``LogFile`` until told (or forced) to stop."""

    def __init__(self, init: WriterInit) -> None:
        self.init = init
        self.samples = Ring.attach(init.samples)
        self.messages = Ring.attach(init.messages)
        self.file = LogFile(init, _live_server(init))
        self.terminated = False
        self._drops_reported = 0

    def run(self) -> None:
        last_flush = time.monotonic()
        last_drop_check = last_flush
        while True:
            # Messages first: every row committed before a message is visible once it is.
            messages = self.messages.drain_bytes()
            block = self.samples.drain_rows(BATCH)
            self._write(block)
            for raw in messages:
                msg = pickle.loads(raw)
                kind = msg.pop("kind")
                if kind == "close":
                    return self._finish(msg["reason"], msg["summary"])
                if kind == "event":
                    self.file.write_event(**msg)
                else:
                    self.file.write_stats(msg["data"], msg["time_ns"])
            now = time.monotonic()
            if now - last_drop_check >= DROP_REPORT_S:
                last_drop_check = now
                self._report_drops()
            if self.terminated:
                return self._finish("log writer received SIGTERM", {})
            if os.getppid() != self.init.producer_pid:
                return self._finish("producer process died", {})
            if now - last_flush >= self.init.flush_interval_s:
                self.file.flush()
                last_flush = now
            if not messages and len(block) < BATCH:
                time.sleep(POLL_S)

    def _write(self, block: np.ndarray) -> None:
        if len(block):
            behind = self.samples.written - self.samples.read >= LIVE_BEHIND_ROWS
            self.file.write_rows(block, stream=not behind)

    def _report_drops(self) -> None:
        dropped = self.samples.dropped
        if dropped > self._drops_reported:
            self.file.write_event(
                3, f"log queue full: {dropped - self._drops_reported} samples dropped "
                f"({dropped} in total)", "umac_ctrl.logs", __file__, 0, time.time_ns())
            self._drops_reported = dropped

    def _finish(self, reason: str, summary: dict[str, str]) -> None:
        while len(block := self.samples.drain_rows(BATCH)):
            self._write(block)
        self._report_drops()
        self.file.finish(reason, summary, self.samples.dropped, self.messages.dropped)
        self.samples.close()
        self.messages.close()


def _live_server(init: WriterInit):
    """The live server of ``init.live`` (imported here: only a live run needs the SDK)."""
    if init.live is None:
        return None
    from umac_ctrl.logs.live import LiveServer
    from umac_ctrl.logs.live_address import LiveAddress

    return LiveServer(LiveAddress(*init.live), run_channels(init.n_joints, init.joint_names),
                      name=f"umac_ctrl {__version__}: {Path(init.path).name}", beside_run=True)


def main() -> int:
    """Entry point of the writer process."""
    # Ctrl-C reaches the whole process group; the producer decides when the log ends.
    signal.signal(signal.SIGINT, signal.SIG_IGN)
    # The loop and the emulator need the CPU on time; the writer only needs it on average
    # (the ring holds seconds of samples).
    os.nice(WRITER_NICE)
    init: WriterInit = pickle.load(sys.stdin.buffer)
    try:
        loop = WriterLoop(init)
    except Exception as exc:
        print(f"error: {exc}", flush=True)
        return 1

    def on_term(signum: int, frame: object) -> None:
        loop.terminated = True

    signal.signal(signal.SIGTERM, on_term)
    live = loop.file.live
    print("ready" if live is None else f"ready {live.url}", flush=True)
    sys.stdout.close()
    loop.run()
    return 0


if __name__ == "__main__":
    sys.exit(main())
