"""RunLogger end to end: a real writer process, a real MCAP file read back by the library."""

from __future__ import annotations

import json
import math
import os
import signal
import time
from pathlib import Path

import numpy as np
import pytest
from logs_jsonschema import errors
from logs_synth import NAMES, N, synthetic_run
from mcap.reader import make_reader

from umac_ctrl.logs import LogError, RunLogger
from umac_ctrl.logs.reader import read_log
from umac_ctrl.logs.schemas import CYCLE_CHANNELS
from umac_ctrl.runtime.affinity import pin_process


def _start(path, **kwargs):
    return RunLogger.start(path, n_joints=N, joint_names=NAMES, metadata={"note": "test"},
                           **kwargs)


def _rows(layout, count, rng):
    rows = rng.standard_normal((count, layout.width)) * 10.0 ** rng.integers(-12, 12, (count, 1))
    rows[:, layout.cycle] = np.arange(count)
    rows[:, layout.t] = np.arange(count) * 1e-3
    rows[:, layout.t_wall] = rows[:, layout.t] + 2e-6 * np.arange(count)
    rows[3, layout.q.start] = math.nan
    rows[4, layout.u_raw.start + 1] = math.inf
    rows[5, layout.lateness_us] = -math.inf
    return rows


def test_round_trip_is_bit_exact_and_every_message_validates(tmp_path):
    path = tmp_path / "run.mcap"
    logger = _start(path, attachments={"plc1.pmc": b"OPEN PLC 1\n"})
    rows = _rows(logger.layout, 500, np.random.default_rng(1))
    for r in rows:
        logger.row()[:] = r
        assert logger.commit()
    assert logger.event("warning", "NaN in q, Infinity in u")
    assert logger.loop_stats({"cycles": 500, "p99": float("nan"), "nested": {"a": [1, 2]}})
    result = logger.close("completed", {"metrics": [{"name": "j", "rmse": 1e-3}],
                                        "masse": float("nan"), "bad": object()})
    assert result.complete and result.cycles == 500 and result.drops == 0

    with open(path, "rb") as fh:
        reader = make_reader(fh)
        summary = reader.get_summary()
        schemas = {cid: json.loads(summary.schemas[ch.schema_id].data)
                   for cid, ch in summary.channels.items()}
        checked = 0
        for _, channel, message in reader.iter_messages():
            assert errors(json.loads(message.data), schemas[channel.id]) == [], channel.topic
            checked += 1
        assert checked == summary.statistics.message_count == 3 * 500 + 2 + 1
        loop_times = [m.log_time for _, _, m in reader.iter_messages(topics=["/loop"])]
    t_wall = rows[:, logger.layout.t_wall]
    offsets = np.array(loop_times) - loop_times[0]
    assert np.abs(offsets - np.round((t_wall - t_wall[0]) * 1e9)).max() <= 1  # start + t_wall

    log = read_log(path)
    lay = logger.layout
    assert log.complete and log.joint_names == NAMES and log.cycles == 500
    for topic, fields in CYCLE_CHANNELS.items():
        arrays = {"/state": log.state, "/control": log.control, "/loop": log.loop}[topic]
        for name in fields:
            logged = arrays[name]
            expected = rows[:, getattr(lay, name)]
            # bit for bit, NaN and infinities included
            assert logged.tobytes() == expected.reshape(logged.shape).tobytes(), name
    assert log.summary["stop_reason"] == "completed"
    assert log.summary["cycles"] == 500 and log.summary["drops"] == 0
    assert log.summary["metrics"] == [{"name": "j", "rmse": 1e-3}]
    assert log.summary["masse"] == "NaN" and "unloggable" in log.summary["bad"]
    assert log.attachments == {"plc1.pmc": b"OPEN PLC 1\n"}
    assert log.run == {"note": "test"}
    assert {"umac_ctrl", "python", "numpy", "host", "clock"} <= set(log.metadata["environment"])
    assert log.stats == [{"cycles": 500, "p99": "NaN", "nested": {"a": [1, 2]}}]
    messages = [(e["level"], e["message"]) for e in log.events]
    assert messages == [(3, "NaN in q, Infinity in u"), (2, "run stopped: completed")]
    assert log.events[0]["file"] == __file__


def test_overflow_is_counted_and_reported(tmp_path):
    path = tmp_path / "run.mcap"
    logger = _start(path, queue_size=16)
    os.kill(logger.writer_pid, signal.SIGSTOP)  # a writer that cannot keep up, deterministically
    try:
        results = []
        for k in range(40):
            logger.row()[0] = k
            results.append(logger.commit())
    finally:
        os.kill(logger.writer_pid, signal.SIGCONT)
    assert results == [True] * 16 + [False] * 24
    assert logger.dropped == 24
    result = logger.close("completed")
    assert result.complete and result.drops == 24 and result.cycles == 40
    log = read_log(path)
    assert log.cycles == 16 and log.summary["drops"] == 24
    assert any(e["level"] == 3 and "24 samples dropped" in e["message"] for e in log.events)


def test_close_is_idempotent_and_calls_after_close_are_refused(tmp_path):
    logger = _start(tmp_path / "run.mcap")
    first = logger.close("completed")
    assert logger.close("again") is first
    assert not logger.commit() and not logger.event("info", "late") and not logger.loop_stats({})
    assert read_log(tmp_path / "run.mcap").stop_reason == "completed"


def test_close_reports_a_dead_writer_without_hanging(tmp_path):
    path = tmp_path / "run.mcap"
    logger = _start(path)
    os.kill(logger.writer_pid, signal.SIGKILL)
    deadline = time.monotonic() + 5.0
    while logger._process.poll() is None and time.monotonic() < deadline:
        time.sleep(0.01)
    result = logger.close("completed")
    assert not result.complete
    assert "exited early" in result.problem and "log repair" in result.problem
    assert not read_log(path).complete


def test_close_gives_up_on_a_stuck_writer(tmp_path):
    logger = _start(tmp_path / "run.mcap")
    os.kill(logger.writer_pid, signal.SIGSTOP)  # stopped: it can neither finish nor exit
    start = time.monotonic()
    result = logger.close("completed", timeout_s=0.3)
    assert time.monotonic() - start < 5.0
    assert not result.complete and "killed" in result.problem


def test_events_take_level_names_and_refuse_bad_levels(tmp_path):
    logger = _start(tmp_path / "run.mcap")
    try:
        for bad in (0, 6, "loud", True, 2.0):
            with pytest.raises(ValueError):
                logger.event(bad, "x")
        assert logger.event("ERROR", "e") and logger.event(5, "f")
        assert logger.event("debug", "y" * 10_000)
    finally:
        logger.close("completed")
    events = read_log(tmp_path / "run.mcap").events
    assert [e["level"] for e in events] == [4, 5, 1, 2]
    assert events[2]["message"].endswith("[5904 characters cut]")


def test_start_refuses_an_existing_file_and_an_unwritable_path(tmp_path):
    existing = tmp_path / "old.mcap"
    existing.write_bytes(b"precious")
    with pytest.raises(LogError, match="exists"):
        _start(existing)
    assert existing.read_bytes() == b"precious"
    with pytest.raises(LogError, match="cannot start the log writer"):
        _start(tmp_path / "no" / "such" / "dir" / "run.mcap")
    with pytest.raises(ValueError, match="joint names"):
        RunLogger.start(tmp_path / "x.mcap", n_joints=2, joint_names=["a"], metadata={})
    with pytest.raises(ValueError, match="must be str"):
        RunLogger.start(tmp_path / "x.mcap", n_joints=1, joint_names=["a"], metadata={"k": 1})


def test_context_manager_closes_with_the_exception(tmp_path):
    path = tmp_path / "run.mcap"
    with pytest.raises(RuntimeError), _start(path):
        raise RuntimeError("supervisor abort")
    assert read_log(path).stop_reason == "RuntimeError: supervisor abort"


def test_closed_loop_synthetic_run_logs_every_cycle(tmp_path):
    path = tmp_path / "run.mcap"
    result = synthetic_run(path, 3000, queue_size=4096, flush_interval_s=0.05)
    assert result.complete and result.drops == 0
    log = read_log(path)
    assert log.cycles == 3000 and log.counts["/loop/stats"] == 3
    assert np.array_equal(log.state["cycle"], np.arange(3000))
    assert np.array_equal(log.state["e"], log.state["q"] - log.state["q_ref"])


def test_the_writer_yields_the_cpu_to_the_loop(tmp_path):
    from umac_ctrl.logs.writer import WRITER_NICE

    logger = _start(tmp_path / "nice.mcap")
    try:
        # Field 19 of /proc/PID/stat (after the parenthesised name) is the nice value.
        stat = Path(f"/proc/{logger.writer_pid}/stat").read_text()
        nice = int(stat.rsplit(")", 1)[1].split()[16])
        assert nice == min(19, os.nice(0) + WRITER_NICE)
    finally:
        logger.close("test over")



@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_the_writer_is_kept_off_the_loops_cpu(tmp_path):
    logger = _start(tmp_path / "apart.mcap")
    try:
        loop_cpu = max(os.sched_getaffinity(0))
        logger.keep_off_cpu(loop_cpu)
        for tid in os.listdir(f"/proc/{logger.writer_pid}/task"):
            assert loop_cpu not in os.sched_getaffinity(int(tid))
    finally:
        logger.close("test over")


def test_keeping_the_writer_off_its_only_cpu_is_refused(tmp_path):
    logger = _start(tmp_path / "nowhere.mcap")
    try:
        cpu = min(os.sched_getaffinity(0))
        pin_process(logger.writer_pid, {cpu})
        with pytest.raises(OSError, match="no CPU left"):
            logger.keep_off_cpu(cpu)
    finally:
        logger.close("test over")
