"""`umac-ctrl emulator` as a real subprocess: ready file, serving, SIGTERM → clean exit 0."""

from __future__ import annotations

import json
import os
import signal
import socket
import subprocess
import sys

import pytest
from emu_bytes import address, ends_reply, getresponse, recv_until
from emu_process import start, stop


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_serves_until_signalled_then_exits_cleanly(tmp_path, sig):
    proc, ends = start(tmp_path, "--tcp", "127.0.0.1:0", "--udp", "127.0.0.1:0", "--pty")
    try:
        assert set(ends) == {"tcp", "udp", "pty", "control"}
        with socket.create_connection(address(ends["tcp"]), timeout=5) as s:
            s.sendall(getresponse("I3=2 I6=1 TYPE"))
            assert b"EMULATED" in recv_until(s, ends_reply)
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.settimeout(5)
            u.sendto(getresponse("VER"), address(ends["udp"]))
            assert u.recv(64) == b"1.947  \r\x06"
        fd = os.open(ends["pty"], os.O_RDWR | os.O_NOCTTY)
        try:
            os.write(fd, b"VER\r")
            data = b""
            while not data.endswith(b"\x06"):
                data += os.read(fd, 64)
            assert data == b"1.947  \r\x06"
        finally:
            os.close(fd)
        with socket.create_connection(address(ends["control"]), timeout=5) as c:
            c.sendall(b'{"cmd": "state"}\n')
            state = json.loads(recv_until(c, lambda d: d.endswith(b"\n")))
            assert state["ok"] and state["all_killed"] and state["ticks"] > 0
    finally:
        code, err = stop(proc, sig)
    assert code == 0, err.decode()
    assert not (tmp_path / "ready.json").exists()


def test_the_plant_starts_at_the_trajectory_start_plus_the_initial_error(tmp_path, cfg):
    proc, ends = start(tmp_path, "--udp", "127.0.0.1:0")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.settimeout(5)
            u.sendto(getresponse("I3=2 #1P"), address(ends["udp"]))
            counts = float(u.recv(64).split(b"\r")[0])
    finally:
        assert stop(proc)[0] == 0
    q1 = 0.21033813 + cfg.trajectory.initial_error[0]  # docs/PLANT.md top pose + 5 mm
    assert counts / cfg.machine.joints[0].counts_per_unit == pytest.approx(q1, abs=1e-3)


def test_faults_from_the_command_line(tmp_path):
    proc, ends = start(tmp_path, "--udp", "127.0.0.1:0", "--stall")
    try:
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.settimeout(0.5)
            u.sendto(getresponse("VER"), address(ends["udp"]))
            with pytest.raises(TimeoutError):
                u.recv(64)
    finally:
        assert stop(proc)[0] == 0


@pytest.mark.parametrize(
    "args",
    [["--tcp", "nohost"], ["--udp", "127.0.0.1:99999"], ["--drop", "2"],
     ["--config", "/nonexistent.yaml"], ["--ready-file", "/nonexistent/dir/r.json"],
     ["--udp", "127.0.0.1:0", "--cpu", "4096"]],
)  # fmt: skip
def test_bad_usage_is_one_line_and_exit_2(args):
    proc = subprocess.run(
        [sys.executable, "-m", "umac_ctrl.cli", "emulator", *args], capture_output=True, timeout=60
    )
    assert proc.returncode == 2
    lines = proc.stderr.decode().strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in lines[0]


def test_port_in_use_is_a_usage_error():
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        s.listen()
        port = s.getsockname()[1]
        proc = subprocess.run(
            [sys.executable, "-m", "umac_ctrl.cli", "emulator", "--tcp", f"127.0.0.1:{port}"],
            capture_output=True, timeout=60,
        )  # fmt: skip
    assert proc.returncode == 2 and b"cannot open endpoint" in proc.stderr


def test_on_one_cpu_every_thread_runs_there_and_it_serves(tmp_path):
    cpu = max(os.sched_getaffinity(0))
    proc, ends = start(tmp_path, "--udp", "127.0.0.1:0", "--cpu", str(cpu))
    try:
        for tid in os.listdir(f"/proc/{proc.pid}/task"):
            assert os.sched_getaffinity(int(tid)) == {cpu}
        with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as u:
            u.settimeout(5)
            u.sendto(getresponse("VER"), address(ends["udp"]))
            assert u.recv(64) == b"1.947  \r\x06"
    finally:
        assert stop(proc)[0] == 0


def test_its_serving_thread_wakes_with_no_timer_slack(tmp_path):
    # The servo clock is the I/O thread's select timeout: with the default 50 us of slack its
    # ticks ran about 70 us late, into the host's next request.
    proc, _ends = start(tmp_path, "--udp", "127.0.0.1:0")
    try:
        tids = sorted(int(t) for t in os.listdir(f"/proc/{proc.pid}/task"))
        # The main thread, and the serving one it started last (numpy's start earlier).
        for tid in (proc.pid, tids[-1]):
            with open(f"/proc/{tid}/timerslack_ns") as f:  # /proc/TID: that thread
                assert int(f.read()) == 1
        assert tids[-1] != proc.pid
    finally:
        assert stop(proc)[0] == 0
