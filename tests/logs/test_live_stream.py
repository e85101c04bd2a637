"""Live streaming from the writer process: a real writer process, real loopback sockets, a
real WebSocket client, the MCAP file read back to compare.

Against a stepped full-stack run (the loop held at its first virtual second until a client is
subscribed), and against a ``RunLogger`` whose writer is stopped while rows pile up, to show
that the rows of a drain that leaves the writer behind go to the file only.
"""

from __future__ import annotations

import json
import math
import os
import signal
import threading
import time

import numpy as np
import pytest
from live_client import (
    FoxgloveClient,
    RawClient,
    assert_messages_match,
    assert_same_channels,
    free_port,
)
from logs_synth import NAMES, N

from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.logs import RunLogger
from umac_ctrl.logs.live_address import LiveAddress
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.schemas import CYCLE_CHANNELS, STATE
from umac_ctrl.logs.writer import BATCH, LIVE_BEHIND_ROWS
from umac_ctrl.runtime.stepped import stepped_run

TOPICS = 5


def _connect(url: str, timeout_s: float = 30.0) -> FoxgloveClient:
    """Connect once the server listens (the writer starts it as the run starts)."""
    deadline = time.monotonic() + timeout_s
    while True:
        try:
            client = FoxgloveClient(url)
            client.read_advertisements(TOPICS)
            return client
        except OSError:
            if time.monotonic() > deadline:
                raise
            time.sleep(0.05)


def test_a_stepped_run_streams_the_logged_channels_and_rows(tmp_path):
    port = free_port()
    cfg = override(load_config(default_config_path()), "logging.live", f"127.0.0.1:{port}")
    assert cfg.logging.live == LiveAddress("127.0.0.1", port)
    log = tmp_path / "run.mcap"
    subscribed = threading.Event()
    seconds = []

    def on_stats(snap):  # inside the loop, once a virtual second: hold it for the client
        seconds.append(snap["cycles"])
        if len(seconds) == 1:
            assert subscribed.wait(30)

    outcome = {}
    run = threading.Thread(target=lambda: outcome.update(result=stepped_run(
        cfg, duration=3.0, log_path=log, on_stats=on_stats)))
    run.start()
    try:
        client = _connect(f"ws://127.0.0.1:{port}")
        stalled = RawClient("127.0.0.1", port, TOPICS)  # subscribes, never reads
        vanished = RawClient("127.0.0.1", port, TOPICS)
        client.subscribe_all()
        time.sleep(0.3)  # the server takes the subscriptions on its own threads
        vanished.reset()
        subscribed.set()
        client.collect(timeout_s=60)  # until the writer finishes the file and stops
        client.close()
        stalled.close()
    finally:
        subscribed.set()
        run.join(60)
    result = outcome["result"]
    assert result.completed, result.stop_reason
    assert client.server_info["op"] == "serverInfo"
    assert "time" in client.server_info["capabilities"]
    assert_same_channels(client, log)
    counts = assert_messages_match(client, log)
    assert all(counts.get(topic, 0) > 0 for topic in CYCLE_CHANNELS), counts
    assert client.times, "no time broadcast"
    data = read_log(log)
    # The misbehaving clients cost the file nothing: every cycle the loop ran, no drops.
    assert data.complete, data.summary
    assert data.summary["drops"] == 0, data.summary
    assert data.cycles == result.loop["cycles"]
    assert np.all(np.diff(data.state["cycle"]) > 0)
    # And the run itself is the one it is without live streaming (virtual time: bit for bit).
    plain = tmp_path / "plain.mcap"
    stepped_run(override(cfg, "logging.live", False), duration=3.0, log_path=plain)
    alone = read_log(plain)
    for name in ("q", "q_ref", "e", "u_sat", "out_pct"):
        channel = "state" if name in alone.state else "control"
        assert np.array_equal(getattr(alone, channel)[name], getattr(data, channel)[name]), name


def _rows(layout, first: int, count: int) -> np.ndarray:
    rows = np.zeros((count, layout.width))
    rows[:, layout.cycle] = first + np.arange(count)
    rows[:, layout.t] = rows[:, layout.cycle] * 1e-3
    rows[:, layout.t_wall] = rows[:, layout.t] + 1e-6
    rows[:, layout.q] = np.sin(rows[:, [layout.cycle]] + np.arange(N))
    return rows


def _stopped(pid: int, timeout_s: float = 10.0) -> None:
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        with open(f"/proc/{pid}/stat") as fh:
            if fh.read().rsplit(")", 1)[1].split()[0] == "T":
                return
        time.sleep(0.005)
    raise AssertionError("the writer did not stop")


def test_a_writer_behind_streams_only_what_leaves_it_in_step_and_logs_every_row(tmp_path):
    path = tmp_path / "run.mcap"
    logger = RunLogger.start(path, n_joints=N, joint_names=NAMES, metadata={"note": "test"},
                             live=LiveAddress("127.0.0.1", 0))
    try:
        client = FoxgloveClient(logger.live_url)
        client.read_advertisements(TOPICS)
        client.subscribe_all()
        row, layout = logger.row(), logger.layout
        probe = 0
        deadline = time.monotonic() + 20
        while not client.on(STATE):  # in step: each row is streamed once subscribed
            assert time.monotonic() < deadline
            row[:] = _rows(layout, probe, 1)[0]
            logger.commit()
            probe += 1
            client.collect(timeout_s=0.05)
        client.received.clear()
        # Stop the writer, queue a pile of rows, let it go: it drains BATCH rows at a time.
        pile, first = 4000, 10_000
        os.kill(logger.writer_pid, signal.SIGSTOP)
        try:
            _stopped(logger.writer_pid)
            for r in _rows(layout, first, pile):
                row[:] = r
                assert logger.commit()
        finally:
            os.kill(logger.writer_pid, signal.SIGCONT)
        last = first + pile - 1  # the frames of a client come in order: wait for the last row
        client.read_until(lambda: bool(client.received)
                          and json.loads(client.received[-1].data).get("cycle") == last)
    finally:
        result = logger.close("completed")
    client.collect(timeout_s=10)
    client.close()
    assert result.complete and result.drops == 0
    # The drains that left LIVE_BEHIND_ROWS or more queued were not streamed.
    blocks = math.ceil(pile / BATCH)
    streamed_from = next(first + b * BATCH for b in range(blocks)
                         if pile - (b + 1) * BATCH < LIVE_BEHIND_ROWS)
    cycles = [json.loads(r.data)["cycle"] for r in client.on(STATE)]
    assert cycles == list(range(streamed_from, first + pile))
    assert_messages_match(client, path)
    logged = read_log(path)
    assert logged.cycles == probe + pile  # the file has every row


def test_a_port_in_use_is_one_line_and_no_log_is_left_half_made(tmp_path):
    path = tmp_path / "run.mcap"
    first = RunLogger.start(path, n_joints=N, joint_names=NAMES, metadata={},
                            live=LiveAddress("127.0.0.1", 0))
    try:
        port = int(first.live_url.rsplit(":", 1)[1])
        with pytest.raises(Exception, match=f"cannot serve on 127.0.0.1:{port}") as info:
            RunLogger.start(tmp_path / "second.mcap", n_joints=N, joint_names=NAMES,
                            metadata={}, live=LiveAddress("127.0.0.1", port))
        assert "\n" not in str(info.value)
    finally:
        first.close("completed")
    assert not (tmp_path / "second.mcap").exists()
