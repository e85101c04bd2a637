"""Logs survive crashes: SIGKILL of the writer, SIGKILL and SIGTERM of the loop process."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys
import time
from pathlib import Path

import pytest
from logs_synth import synthetic_run
from mcap.reader import make_reader

from umac_ctrl.cli import main as cli_main
from umac_ctrl.logs.reader import read_log, read_records
from umac_ctrl.logs.repair import TRUNCATED_REASON

HERE = Path(__file__).resolve().parent


class Producer:
    """The loop process of ``logs_producer.py``, with its progress lines."""

    def __init__(self, path: Path) -> None:
        self.proc = subprocess.Popen([sys.executable, str(HERE / "logs_producer.py"), str(path)],
                                     stdout=subprocess.PIPE, text=True, cwd=HERE)
        first = self.proc.stdout.readline().split()
        assert first[0] == "writer", first
        self.writer_pid = int(first[1])
        self.t = 0.0

    def run_until(self, t: float) -> None:
        while self.t < t:
            line = self.proc.stdout.readline()
            assert line, "producer exited early"
            self.t = float(line.split()[1])

    def finish(self, timeout: float = 10.0) -> int:
        try:
            status = self.proc.wait(timeout)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait()
            self.proc.stdout.close()
        return status


def _wait_gone(pid: int, timeout: float = 10.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        try:
            with open(f"/proc/{pid}/stat") as fh:
                if fh.read().rsplit(")", 1)[1].split()[0] == "Z":
                    return  # exited; waiting for its new parent to reap it
        except FileNotFoundError:
            return
        time.sleep(0.02)
    pytest.fail(f"process {pid} still running")


def test_sigkill_of_the_writer_loses_at_most_the_last_second(tmp_path, capsys):
    path = tmp_path / "run.mcap"
    producer = Producer(path)
    try:
        producer.run_until(1.5)
        os.kill(producer.writer_pid, signal.SIGKILL)
        t_killed = producer.t  # committed at least this far when the writer died
        os.kill(producer.proc.pid, signal.SIGTERM)
    finally:
        producer.finish()
    assert not read_log(path).complete

    assert cli_main(["log", "repair", str(path)]) == 0
    out = capsys.readouterr().out
    repaired = tmp_path / "run.repaired.mcap"
    assert "saved" in out and str(repaired) in out
    with open(repaired, "rb") as fh:  # a complete, indexed file
        reader = make_reader(fh)
        assert reader.get_summary().statistics.message_count > 0
        assert sum(1 for _ in reader.iter_messages(topics=["/state"])) > 0
    log = read_log(repaired)
    assert log.complete and log.stop_reason == TRUNCATED_REASON
    assert log.state["t"][-1] >= t_killed - 1.0
    assert log.state["cycle"].tolist() == list(range(log.cycles))


def test_sigterm_of_the_loop_process_gives_a_complete_log(tmp_path):
    path = tmp_path / "run.mcap"
    producer = Producer(path)
    try:
        producer.run_until(0.5)
        os.kill(producer.proc.pid, signal.SIGTERM)
    finally:
        assert producer.finish() == 0
    _wait_gone(producer.writer_pid)
    log = read_log(path)
    assert log.complete and log.stop_reason == "SIGTERM"
    assert log.events[-1]["message"] == "run stopped: SIGTERM"
    assert log.cycles >= 500 and log.summary["cycles"] == log.cycles


def test_sigkill_of_the_loop_process_lets_the_writer_finish_the_file(tmp_path):
    path = tmp_path / "run.mcap"
    producer = Producer(path)
    try:
        producer.run_until(0.3)
        os.kill(producer.proc.pid, signal.SIGKILL)
    finally:
        producer.finish()
    _wait_gone(producer.writer_pid)
    log = read_log(path)
    assert log.complete and log.stop_reason == "producer process died"
    assert log.state["t"][-1] >= 0.3 - 1e-9


def test_sigterm_of_the_writer_finishes_the_file(tmp_path):
    path = tmp_path / "run.mcap"
    producer = Producer(path)
    try:
        producer.run_until(0.3)
        os.kill(producer.writer_pid, signal.SIGTERM)
        _wait_gone(producer.writer_pid)
        os.kill(producer.proc.pid, signal.SIGTERM)
    finally:
        producer.finish()
    log = read_log(path)
    assert log.complete and log.stop_reason == "log writer received SIGTERM"


def _compressed_records_of_middle_chunk(data: bytes) -> tuple[int, int]:
    """(start, end) of the compressed records of the chunk nearest the middle of an MCAP file.
    Any byte elsewhere may be one the reader does not check (a message index between chunks,
    a chunk's time range): a byte flipped at the middle of the file went unnoticed about one
    time in forty."""
    chunks, pos = [], 8  # past the magic
    while pos < len(data) - 8:
        opcode, length = struct.unpack_from("<BQ", data, pos)
        if opcode == 0x06:  # Chunk: start and end time, sizes, CRC, compression, records
            body = pos + 9
            name_len = struct.unpack_from("<I", data, body + 28)[0]
            records = body + 32 + name_len + 8
            chunks.append((records, records + struct.unpack_from("<Q", data, records - 8)[0]))
        pos += 9 + length
    return min(chunks, key=lambda c: abs(c[0] - len(data) // 2))


def test_a_damaged_chunk_ends_the_reading_there_and_keeps_what_came_before(tmp_path):
    path = tmp_path / "run.mcap"
    synthetic_run(path, 3000, queue_size=3100, chunk_size=65536)  # about 36 chunks
    whole = read_records(path)
    data = bytearray(path.read_bytes())
    start, end = _compressed_records_of_middle_chunk(bytes(data))
    flipped = (start + end) // 2
    data[flipped] ^= 0xFF  # inside a chunk's compressed records: a bad frame or a bad CRC
    path.write_bytes(bytes(data))
    damaged = read_records(path)
    assert not damaged.complete and damaged.cut_at is not None and damaged.cut_at <= flipped
    assert 0 < len(damaged.messages) < len(whole.messages)
    kept = len(damaged.messages)
    assert [m.data for m in damaged.messages] == [m.data for m in whole.messages[:kept]]
