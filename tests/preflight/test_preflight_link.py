"""Preflight against small real peers over loopback: a recording peer proves that only reads
are sent; a silent peer, a refused connection and a bad URL each give one line."""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time

import pytest
from pmac_peer import EthernetPeer, MiniPmac, TcpPeer, UdpPeer

from umac_ctrl.cli import main
from umac_ctrl.pmac import CycleExchange, Pmac, open_transport
from umac_ctrl.pmac.grammar import parse
from umac_ctrl.pmac.wire import Request
from umac_ctrl.runtime.clock import MonotonicClock
from umac_ctrl.runtime.preflight.link import measure_link
from umac_ctrl.runtime.preflight.verdict import judge

CLI = [sys.executable, "-m", "umac_ctrl.cli", "preflight"]
# Requests that only fetch replies or drop pending output: nothing the controller executes.
READ_REQUESTS = {Request.GETRESPONSE, Request.READREADY, Request.GETBUFFER, Request.FLUSH}


@pytest.fixture
def mini():
    return MiniPmac()


@pytest.fixture
def tcp_peer(mini):
    server = TcpPeer(EthernetPeer(mini)).start()
    yield server
    server.close()


def _preflight(*args, cwd):
    return subprocess.run([*CLI, *args], cwd=cwd, capture_output=True, text=True, timeout=60,
                          stdin=subprocess.DEVNULL)


def test_only_reads_reach_the_controller(tcp_peer, mini, tmp_path, smoke_config):
    # The smoke limits' 100-ms timeout: which requests are sent is under test, not whether
    # every one of them is answered within 20 ms on this machine.
    proc = _preflight("--config", str(smoke_config), "--url", f"tcp://127.0.0.1:{tcp_peer.port}",
                      "--rate", "200", "--duration", "0.3", "--json", cwd=tmp_path)
    assert proc.returncode in (0, 1), proc.stderr
    report = json.loads(proc.stdout)
    assert report["link"]["identity"]["type"] == "TURBO2, PEER"
    assert report["link"]["exchanges"] >= 10
    # Every line the peer saw parses into commands the grammar classes as pure reads ...
    sent = list(mini.lines_seen)
    assert "VER" in sent and report["link"]["command"] in sent
    for line in sent:
        assert all(cmd.idempotent for cmd in parse(line)), line
    # ... over requests that only ask for replies (no WRITEBUFFER, no control character) ...
    kinds = {struct.unpack(">BBHHH", p[:8])[1] for p in tcp_peer.peer.packets}
    assert kinds <= READ_REQUESTS, kinds
    # ... and nothing on the peer changed: no output, no variable, no M-definition, no buffer.
    assert (mini.outputs, mini.p, mini.m_defs, mini.buffers) == ({}, {}, {}, {})


def test_a_silent_controller_is_one_line_within_the_timeout(tcp_peer, capsys):
    tcp_peer.silent = 10**9
    t0 = time.monotonic()
    code = main(["preflight", "--url", f"tcp://127.0.0.1:{tcp_peer.port}", "--duration", "0.2"])
    elapsed = time.monotonic() - t0
    err = capsys.readouterr().err.strip()
    assert code == 1
    assert err.splitlines() == [f"umac-ctrl preflight: the controller at tcp://127.0.0.1:"
                                f"{tcp_peer.port} does not answer: no reply to VER within 20 ms "
                                "(transport.timeout_ms)"]
    assert elapsed < 2.0  # one 20-ms timeout, plus loading the config


def test_a_silent_udp_controller_too(mini, capsys):
    server = UdpPeer(EthernetPeer(mini)).start()
    try:
        server.silent = 10**9
        code = main(["preflight", "--url", f"udp://127.0.0.1:{server.port}"])
    finally:
        server.close()
    assert code == 1
    assert "does not answer" in capsys.readouterr().err


@pytest.mark.parametrize("scheme", ["tcp", "udp"])
def test_a_refused_connection_is_one_line(scheme, capsys):
    kind = socket.SOCK_STREAM if scheme == "tcp" else socket.SOCK_DGRAM
    with socket.socket(socket.AF_INET, kind) as s:  # a port nobody listens on
        s.bind(("127.0.0.1", 0))
        port = s.getsockname()[1]
    assert main(["preflight", "--url", f"{scheme}://127.0.0.1:{port}"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith(
        f"umac-ctrl preflight: cannot reach the controller at {scheme}://127.0.0.1:{port}: ")


@pytest.mark.parametrize("url", ["tcp://127.0.0.1", "ftp://x:1", "sim://"])
def test_a_bad_url_is_one_line_exit_2(url, capsys):
    assert main(["preflight", "--url", url]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("umac-ctrl preflight: ")


def test_emulator_args_need_the_started_emulator(tcp_peer, capsys):
    code = main(["preflight", "--url", f"tcp://127.0.0.1:{tcp_peer.port}",
                 "--emulator-arg=--latency-us=10"])
    assert code == 2 and "--emulator-arg" in capsys.readouterr().err


def _link(port: int, timeout_s: float = 0.02) -> Pmac:
    return Pmac(open_transport(f"tcp://127.0.0.1:{port}", timeout_s=timeout_s))


def test_the_read_only_line_is_decoded_by_the_cycle_parser(tcp_peer, mini):
    xch = CycleExchange([1, 2, 3], 1000, 1001)
    mini.p[1000], mini.p[1001] = 41.0, 40.0  # someone else's heartbeat and its echo
    with _link(tcp_peer.port, timeout_s=1.0) as pmac:
        run = measure_link(pmac, xch, 200.0, MonotonicClock(spin_ns=0), 0.1, max_failures=5)
    assert run.exchanges == 20 - run.missed and run.failures == 0 and not run.gave_up
    assert run.reading.pos_counts == [1000.5, 2000.5, 3000.5]
    assert run.reading.vel_counts == [-0.25, -0.5, -0.75]
    assert run.reading.echo == 40 and not any(run.reading.amp_enabled)  # Mn39 undefined
    assert mini.p == {1000: 41.0, 1001: 40.0}  # read, never written


def test_a_link_that_falls_silent_is_given_up_as_the_loop_would(tcp_peer):
    xch = CycleExchange([1, 2], 1000, 1001)
    with _link(tcp_peer.port) as pmac:
        tcp_peer.silent = 10**9
        run = measure_link(pmac, xch, 100.0, MonotonicClock(spin_ns=0), 5.0, max_failures=3)
    assert run.gave_up and run.exchanges == 3 and run.timeouts == 3 == run.worst_run
    assert run.rtt_us.percentile(0.5) >= 20_000 * 0.99  # each failure lasted its timeout
    assert "PmacTimeout" in run.last_error
    assert not judge(100.0, run.rtt_us.percentile(0.99), 50.0, gave_up_after=run.worst_run).ok
