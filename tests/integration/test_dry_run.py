"""`umac-ctrl dry-run` as a real process against the emulator process it starts.

These are real-time smoke tests: one run per link, the signal stop, the command's output.
Runs that must complete use the ``smoke_config`` fixture (tests/conftest.py: the product's
config with relaxed safety limits, so that a loaded machine's stalls cannot abort them); their
bounds are physical. The logic of faults and limits is asserted in virtual time
(tests/runtime/test_stepped.py, tests/reliability/test_fault_matrix.py).
"""

from __future__ import annotations

import os
import select
import signal
import socket
import subprocess
import time
from pathlib import Path

import pytest
import yaml
from helpers import CLI, json_result, umac_ctrl

from umac_ctrl.config import load_config
from umac_ctrl.logs.reader import read_log
from umac_ctrl.runtime.emulator_process import EmulatorProcess

CONFIG_DIR = Path(__file__).resolve().parents[2] / "config"


def _check_completed(res: dict, log_path, cycles: int, config) -> None:
    loop = res["loop"]
    assert res["stop_reason"] == "completed"
    assert not res["diverged"]
    # Deadlines that the loop could not serve on a loaded machine are skipped, never lost.
    assert loop["cycles"] + loop["missed"] == cycles
    assert loop["round_trips_per_cycle"] == 1.0
    assert [j["name"] for j in res["joints"]][:3] == ["left_slider_1", "left_slider_2",
                                                      "left_wheel"]
    # Not a tracking figure (a loaded machine misses most cycles): a completed run never had
    # an error beyond the following-error limit, so neither has its RMSE.
    limits = load_config(config).safety.following_error_limit
    assert all(0 < j["rmse"] <= lim for j, lim in zip(res["joints"], limits, strict=True))
    log = read_log(log_path)
    assert log.complete and log.stop_reason == "completed"
    assert log.cycles == loop["cycles"]


@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_dry_run_over_ethernet(tmp_path, smoke_config, transport):
    log = tmp_path / "run.mcap"
    proc = umac_ctrl("dry-run", "--config", str(smoke_config), "--duration", "2",
                     "--transport", transport, "--json", "--log", str(log), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    res = json_result(proc)
    assert res["controller"] == "iftstsmc"
    assert res["log"] == str(log)
    _check_completed(res, log, 2000, smoke_config)
    if len(os.sched_getaffinity(0)) >= 2:  # loop.realtime.cpu: auto
        cpu = max(os.sched_getaffinity(0))
        applied = res["realtime"]["applied"]
        assert f"CPU affinity {cpu}" in applied and f"log writer kept off CPU {cpu}" in applied


@pytest.mark.realtime
@pytest.mark.parametrize("transport", ["tcp", "udp"])
def test_dry_run_completes_with_the_product_limits(tmp_path, transport):
    # The default config's 20-ms timeout, 50-ms watchdog and following-error limits, and
    # millimetre tracking: what an idle machine keeps at 1 kHz.
    log = tmp_path / "run.mcap"
    proc = umac_ctrl("dry-run", "--duration", "3", "--transport", transport, "--json",
                     "--log", str(log), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    res = json_result(proc)
    _check_completed(res, log, 3000, CONFIG_DIR / "emulator.yaml")
    assert all(j["rmse"] < 0.02 for j in res["joints"])


def test_dry_run_over_the_pty_serial_link_at_a_lower_rate(tmp_path, smoke_config):
    log = tmp_path / "run.mcap"
    proc = umac_ctrl("dry-run", "--config", str(smoke_config), "--duration", "2",
                     "--transport", "serial", "--rate", "200", "--controller", "pd", "--json",
                     "--log", str(log), cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    res = json_result(proc)
    assert res["controller"] == "pd" and res["loop"]["rate_hz"] == 200.0
    _check_completed(res, log, 400, smoke_config)


def test_emulator_args_reach_the_emulator(tmp_path, smoke_config):
    # A 3-ms command latency: every reply comes after the next 1-ms deadline.
    proc = umac_ctrl("dry-run", "--config", str(smoke_config), "--duration", "0.5",
                     "--transport", "udp", "--json",
                     "--log", str(tmp_path / "r.mcap"), "--emulator-arg=--latency-us=3000",
                     cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    loop = json_result(proc)["loop"]
    # Each exchange takes at least 3 ms: at most a third of the 500 cycles can run.
    assert loop["cycles"] <= 500 // 3 + 1
    assert loop["cycles"] + loop["missed"] == 500


def test_human_output_status_line_and_default_log_location(tmp_path, smoke_config):
    master, slave = os.openpty()
    try:
        proc = subprocess.run([*CLI, "dry-run", "--config", str(smoke_config),
                               "--duration", "2.2", "--transport", "udp"], cwd=tmp_path,
                              stdout=subprocess.PIPE, stderr=slave, stdin=subprocess.DEVNULL,
                              text=True, timeout=60)
        os.close(slave)
        slave = -1
        seen = b""
        while select.select([master], [], [], 0.5)[0]:
            try:
                chunk = os.read(master, 4096)
            except OSError:  # EIO: the writer side is gone
                break
            if not chunk:
                break
            seen += chunk
    finally:
        os.close(master)
        if slave >= 0:
            os.close(slave)
    assert proc.returncode == 0
    status = seen.decode()
    assert status.count("\r") >= 2 and " cycles " in status and "late p99" in status
    assert "cycles" not in proc.stdout.splitlines()[0]  # the table, not the status, on stdout
    assert "left_slider_1" in proc.stdout and "round trips per cycle 1.000" in proc.stdout
    logs = list((tmp_path / "runs").glob("*-iftstsmc.mcap"))
    assert len(logs) == 1 and read_log(logs[0]).complete


def test_a_signal_stops_the_run_and_closes_the_log(tmp_path, smoke_config):
    # SIGTERM (systemctl stop) through the command; both signals, with every motor checked
    # killed in the emulator, in test_dry_run_faults.py.
    sig = signal.SIGTERM
    log = tmp_path / "run.mcap"
    proc = subprocess.Popen([*CLI, "dry-run", "--config", str(smoke_config), "--duration", "20",
                             "--transport", "udp", "--json", "--log", str(log)], cwd=tmp_path,
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 30
        while not log.exists() and time.monotonic() < deadline:
            time.sleep(0.05)
        time.sleep(1.5)  # well into the run
        proc.send_signal(sig)
        out, err = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.communicate()
    assert proc.returncode == 1, err
    res = json_result(out)
    assert res["stop_reason"] == f"signal {sig.name}"
    assert 0 < res["loop"]["cycles"] < 20000
    closed = read_log(log)
    assert closed.complete and closed.stop_reason == f"signal {sig.name}"


@pytest.mark.parametrize(
    ("args", "words"),
    [
        (["--config", "missing.yaml"], "missing.yaml"),
        (["--duration", "-1"], "--duration"),
        (["--config", "umac.yaml"], "transport.target is 'umac'"),
        (["--emulator-arg=--udp=127.0.0.1:9"], "--emulator-arg: --udp is set by dry-run"),
        (["--emulator-arg=--cpu=0"], "--emulator-arg: --cpu is set by dry-run"),
    ],
)
def test_bad_usage_is_one_line_and_exit_2(tmp_path, args, words):
    prototype = (CONFIG_DIR / "prototype.yaml").read_text()
    (tmp_path / "umac.yaml").write_text(prototype)
    proc = umac_ctrl("dry-run", *args, cwd=tmp_path)
    assert proc.returncode == 2
    assert words in proc.stderr and "Traceback" not in proc.stderr
    assert len(proc.stderr.strip().splitlines()) == 1, proc.stderr


def test_run_refuses_an_emulator_config(tmp_path):
    proc = umac_ctrl("run", "--config", str(CONFIG_DIR / "emulator.yaml"), "--yes", cwd=tmp_path)
    assert proc.returncode == 2
    assert "transport.target is 'emulator'" in proc.stderr and "Traceback" not in proc.stderr


def test_run_against_an_unreachable_controller_fails_cleanly(tmp_path):
    with socket.socket() as s:  # a port that nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    text = (CONFIG_DIR / "prototype.yaml").read_text()
    text = text.replace("url: udp://192.168.0.200:1025", f"url: tcp://127.0.0.1:{port}")
    (tmp_path / "unreachable.yaml").write_text(text)
    proc = umac_ctrl("run", "--config", "unreachable.yaml", "--yes", "--json", "--log", "r.mcap",
                     cwd=tmp_path)
    assert proc.returncode == 1 and "Traceback" not in proc.stderr
    assert json_result(proc)["stop_reason"].startswith("cannot reach the controller")
    assert read_log(tmp_path / "r.mcap").stop_reason.startswith("cannot reach the controller")


def test_run_asks_for_confirmation(tmp_path):
    proc = umac_ctrl("run", "--config", str(CONFIG_DIR / "prototype.yaml"), cwd=tmp_path)
    assert proc.returncode == 2  # stdin is closed: not confirmed, nothing sent
    assert "Type 'yes'" in proc.stderr and "not confirmed" in proc.stderr


def test_run_refuses_a_controller_that_says_it_is_emulated(tmp_path, smoke_config):
    with EmulatorProcess(CONFIG_DIR / "emulator.yaml", tcp=False, udp=True) as emu:
        doc = yaml.safe_load(smoke_config.read_text())  # its timeout: a loaded machine
        doc["transport"].update(url=f"udp://{emu.endpoints['udp']}", target="umac")
        (tmp_path / "disguised.yaml").write_text(yaml.safe_dump(doc))
        proc = umac_ctrl("run", "--config", "disguised.yaml", "--yes", "--log", "r.mcap",
                         cwd=tmp_path)
        assert emu.control({"cmd": "state"})["all_killed"]  # nothing was enabled
    assert proc.returncode == 2, proc.stderr
    assert "EMULATED" in proc.stderr and "Traceback" not in proc.stderr
    assert read_log(tmp_path / "r.mcap").stop_reason == "refused: wrong target"


def test_dry_run_with_sched_fifo_makes_both_sides_real_time(tmp_path, smoke_config):
    text = smoke_config.read_text()
    assert "sched_fifo: false" in text
    (tmp_path / "fifo.yaml").write_text(text.replace("sched_fifo: false", "sched_fifo: true"))
    proc = umac_ctrl("dry-run", "--config", "fifo.yaml", "--duration", "1", "--json", cwd=tmp_path)
    assert proc.returncode == 0, proc.stderr
    rt = json_result(proc)["realtime"]
    fifo = [a for a in rt["applied"] if a.startswith("SCHED_FIFO")]
    refused = [r for r in rt["refused"] if r.startswith("SCHED_FIFO")]
    assert len(fifo) + len(refused) == 1  # applied when permitted, else reported
    assert ("warning: emulator SCHED_FIFO" in proc.stderr) == bool(refused)


def test_the_emulator_process_can_be_made_real_time():
    with EmulatorProcess(CONFIG_DIR / "emulator.yaml", tcp=True, udp=False) as emu:
        refused = emu.make_realtime(10)
        tids = [int(t) for t in os.listdir(f"/proc/{emu.process.pid}/task")]
        policies = {os.sched_getscheduler(t) for t in tids}
    if refused is None:
        assert policies == {os.SCHED_FIFO}
    else:  # not permitted here: said so, nothing changed
        assert "SCHED_FIFO" in refused and os.SCHED_FIFO not in policies
