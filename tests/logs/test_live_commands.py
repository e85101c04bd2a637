"""``--live`` through the command line: one real ``umac-ctrl dry-run --live`` process against
its emulator process, ``log serve`` / ``replay --live`` playing a log back, and the one-line
refusals. Real loopback sockets, a real WebSocket client, the MCAP file read back to compare.
"""

from __future__ import annotations

import json
import re
import selectors
import subprocess
import sys
import time
from pathlib import Path

import pytest
from live_client import FoxgloveClient, RawClient, assert_messages_match, assert_same_channels
from logs_synth import synthetic_run

from umac_ctrl.logs.reader import read_log, read_records
from umac_ctrl.logs.schemas import CYCLE_CHANNELS

CLI = [sys.executable, "-m", "umac_ctrl.cli"]
TOPICS = 5
URL = re.compile(r"ws://127\.0\.0\.1:(\d+)")


def _read_url(stream, timeout_s: float = 60.0) -> tuple[str, int, str]:
    """Read ``stream`` line by line until one names the server's URL."""
    seen = ""
    with selectors.DefaultSelector() as sel:
        sel.register(stream, selectors.EVENT_READ)
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            if not sel.select(max(0.0, deadline - time.monotonic())):
                break
            line = stream.readline()
            if not line:
                break
            seen += line
            if match := URL.search(line):
                return match.group(0), int(match.group(1)), seen
    raise AssertionError(f"no URL announced; output so far: {seen!r}")


def _finish(proc: subprocess.Popen, timeout_s: float = 90.0) -> tuple[str, str]:
    try:
        return proc.communicate(timeout=timeout_s)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()


def test_dry_run_live_streams_the_run_and_misbehaving_clients_cost_nothing(tmp_path,
                                                                          smoke_config):
    log = tmp_path / "run.mcap"
    # The smoke limits: a start-up timeout would leave no cycle to stream (tests/conftest.py).
    proc = subprocess.Popen([*CLI, "dry-run", "--config", str(smoke_config), "--duration", "4",
                             "--live", "127.0.0.1:0", "--json", "--log", str(log)],
                            cwd=tmp_path, text=True,
                            stdin=subprocess.DEVNULL, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE)
    try:
        url, port, _ = _read_url(proc.stderr)
        client = FoxgloveClient(url)
        client.read_advertisements(TOPICS)
        client.subscribe_all()
        stalled = RawClient("127.0.0.1", port, TOPICS)  # subscribes, then never reads
        vanished = RawClient("127.0.0.1", port, TOPICS)
        time.sleep(0.5)
        vanished.reset()  # gone without a close frame
        client.collect(timeout_s=90)  # until the run ends and the writer stops serving
        client.close()
        stalled.close()
        out, err = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert "Traceback" not in err
    result = json.loads(out)
    # The stream is under test, not the controller: on a loaded machine a run may abort (on
    # following error, say), and its log is still whole. Either way, exit code and reason agree.
    assert proc.returncode == (0 if result["stop_reason"] == "completed" else 1), err
    assert client.subprotocol in ("foxglove.sdk.v1", "foxglove.websocket.v1")
    info = client.server_info
    assert info["op"] == "serverInfo" and "time" in info["capabilities"]
    assert info["name"].endswith(f": {log.name}")  # the server names the file it writes
    assert_same_channels(client, log)
    counts = assert_messages_match(client, log)
    assert all(counts.get(topic, 0) > 0 for topic in CYCLE_CHANNELS), (counts, result)
    logged = read_log(log)
    # Every executed cycle is in the file, none dropped, whoever was connected.
    assert logged.complete and logged.summary["drops"] == 0
    assert logged.stop_reason == result["stop_reason"]
    assert logged.cycles == result["loop"]["cycles"] > 0


@pytest.fixture(scope="module")
def short_log(tmp_path_factory) -> Path:
    path = tmp_path_factory.mktemp("live") / "run.mcap"
    assert synthetic_run(path, 1500).complete
    return path


@pytest.mark.parametrize("command", [["log", "serve"], ["replay"]])
def test_a_log_is_played_back_whole_in_log_time_order(short_log, command):
    proc = subprocess.Popen([*CLI, *command, str(short_log), "--live", "127.0.0.1:0",
                             "--speed", "3"], text=True, stdin=subprocess.DEVNULL,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    try:
        url, _, _ = _read_url(proc.stdout)
        client = FoxgloveClient(url)
        client.read_advertisements(TOPICS)
        client.subscribe_all()  # playback starts now
        started = time.monotonic()
        client.collect(timeout_s=60)
        took = time.monotonic() - started
        client.close()
        out, err = _finish(proc)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 0, err
    assert client.server_info["name"].endswith(f": {short_log.name} (playback)")
    assert_same_channels(client, short_log)
    counts = assert_messages_match(client, short_log)
    records = read_records(short_log)
    in_file = {}
    for m in records.messages:
        topic = records.channels[m.channel_id].topic
        in_file[topic] = in_file.get(topic, 0) + 1
    assert counts == in_file  # every message of the file, once
    times = [r.log_time for r in client.received]
    assert times == sorted(times)
    span_s = (times[-1] - times[0]) * 1e-9
    assert took >= span_s / 3 * 0.9  # paced by log time, not as fast as possible
    assert f"played {len(times)} messages" in out


def _cli(*args: str, tmp_path: Path, code: str = "") -> subprocess.CompletedProcess:
    prelude = code + "import sys; from umac_ctrl.cli import main; sys.exit(main(sys.argv[1:]))"
    return subprocess.run([sys.executable, "-c", prelude, *args], cwd=tmp_path, text=True,
                          capture_output=True, stdin=subprocess.DEVNULL, timeout=60)


def test_without_the_sdk_live_says_how_to_install_it_in_one_line(tmp_path, short_log):
    hide = "import sys; sys.modules['foxglove'] = None\n"  # as if foxglove-sdk were missing
    for args in (["dry-run", "--live", "--duration", "1"], ["log", "serve", str(short_log)]):
        proc = _cli(*args, tmp_path=tmp_path, code=hide)
        assert proc.returncode == 2, proc.stderr
        assert proc.stderr.count("\n") == 1 and "pip install '.[live]'" in proc.stderr
    assert not (tmp_path / "runs").exists()  # refused before anything started


def test_nothing_but_live_streaming_imports_the_sdk():
    # The writer, the loop's side and every command module load without it, so a plain
    # `pip install .` runs dry-run, replay and the log commands as before.
    code = ("import sys\n"
            "import umac_ctrl.logs.writer, umac_ctrl.runtime.session, umac_ctrl.config\n"
            "import umac_ctrl.commands.dry_run, umac_ctrl.commands.run\n"
            "import umac_ctrl.commands.replay, umac_ctrl.commands.log\n"
            "assert 'foxglove' not in sys.modules, 'imported'\n")
    proc = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=60)
    assert proc.returncode == 0, proc.stderr


@pytest.mark.parametrize(("args", "words"), [
    (["dry-run", "--live", "host:port"], "--live: expected [HOST:]PORT"),
    (["dry-run", "--live", "70000"], "--live: expected [HOST:]PORT"),
    (["log", "serve", "x.mcap", "--speed", "0"], "--speed: expected a positive factor"),
    (["replay", "x.mcap", "--live", "--json"], "--live plays the log as it is"),
    (["replay", "x.mcap", "--speed", "2"], "--speed is the pace of --live"),
])
def test_bad_live_usage_is_one_line_exit_2(tmp_path, args, words):
    proc = _cli(*args, tmp_path=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert words in proc.stderr


def test_a_log_less_live_run_is_refused_and_another_host_is_warned_of(tmp_path):
    config = Path(__file__).parents[2] / "config"
    cfg = tmp_path / "nolog.yaml"
    cfg.write_text((config / "emulator.yaml").read_text().replace(
        "  enabled: true ", "  enabled: false", 1))
    proc = _cli("dry-run", "--config", str(cfg), "--live", tmp_path=tmp_path)
    assert proc.returncode == 2 and proc.stderr.count("\n") == 1, proc.stderr
    assert "logging.enabled is false" in proc.stderr
    # A TEST-NET host: warned of, then `run` stops at its confirmation (stdin is closed),
    # before any log or socket exists.
    proc = _cli("run", "--config", str(config / "prototype.yaml"), "--live", "192.0.2.1:0",
                tmp_path=tmp_path)
    assert proc.returncode == 2
    warning, refusal = proc.stderr.strip().splitlines()[0], proc.stderr.strip().splitlines()[-1]
    assert "warning: live stream on 192.0.2.1:0, not loopback" in warning
    assert "not confirmed" in refusal


def test_logging_live_is_validated_like_every_key(tmp_path):
    config = Path(__file__).parents[2] / "config"
    cfg = tmp_path / "bad.yaml"
    cfg.write_text((config / "emulator.yaml").read_text().replace(
        "  live: false", "  live: 'no such'", 1))
    proc = _cli("check-config", str(cfg), tmp_path=tmp_path)
    assert proc.returncode == 2
    assert proc.stderr.strip() == (
        f"{cfg}: logging.live: expected false, true (port 8765 on loopback) or [HOST:]PORT "
        "with PORT in 0..65535 (0: any free port), got 'no such'")
