"""Every transport against a small real peer: loopback TCP, UDP, a pseudo-terminal, in-process."""

from __future__ import annotations

import os
import struct
import threading
import time
import tty

import numpy as np
import pytest
from pmac_peer import TcpPeer

from umac_ctrl.pmac import (
    CycleExchange,
    Pmac,
    PmacCommError,
    PmacError,
    PmacTimeout,
    TransportUrlError,
    commands,
    open_transport,
)
from umac_ctrl.pmac.serial_link import SerialTransport

MOTORS = [1, 2, 3, 4, 5, 6]


@pytest.fixture(params=["tcp", "udp", "serial", "sim"])
def pmac(request, eth):
    """A Pmac over each transport, talking to the same MiniPmac."""
    kind = request.param
    if kind == "sim":
        url, server = "sim://", None
    else:
        fixture = {"tcp": "tcp_peer", "udp": "udp_peer", "serial": "pty_peer"}[kind]
        server = request.getfixturevalue(fixture)
        url = (f"serial://{server.path}?baud=115200" if kind == "serial"
               else f"{kind}://127.0.0.1:{server.port}")
    p = Pmac(open_transport(url, timeout_s=1.0, retries=1, sim_peer=eth))
    yield p
    p.close()


def test_identify_and_variables(pmac, mini):
    ident = pmac.identify()
    assert (ident.version, ident.cid, ident.type) == ("1.947", 602413, "TURBO2, PEER")
    pmac.set_var("P", 100, 12.5)
    assert mini.p[100] == 12.5
    assert pmac.get_var("P", 100) == 12.5
    assert pmac.command(commands.positions([1, 2])) == "1000.5\n2000.5"


def _armed(pmac: Pmac) -> CycleExchange:
    xch = CycleExchange(MOTORS, 1000, 1001)
    for cmd in xch.setup_commands():
        pmac.command(cmd)
    return xch


def test_exchange_is_one_round_trip(pmac, mini):
    xch = _armed(pmac)
    mini.p[1001] = 41
    c = pmac.transport.counters
    before = (c.requests, c.exchanges)
    r = pmac.exchange(xch, np.array([1.0, -2.0, 3.5, 0.0, 100.0, -100.0]), 42)
    assert (c.requests, c.exchanges) == (before[0] + 1, before[1] + 1)
    assert r.pos_counts == [1000.5 * 1 + 0, 2000.5, 3000.5, 4000.5, 5000.5, 6000.5]
    assert r.vel_counts == [-0.25 * m for m in MOTORS]
    assert r.amp_enabled == [True] * 6
    assert r.echo == 41 and mini.p[1000] == 42
    assert mini.outputs == {1: 1.0, 2: -2.0, 3: 3.5, 4: 0.0, 5: 100.0, 6: -100.0}
    assert r is xch.reading  # filled in place


def test_a_controller_side_kill_is_seen_although_the_line_re_enables(pmac, mini):
    xch = _armed(pmac)
    pmac.exchange(xch, np.zeros(6), 1)
    mini.killed.add(3)  # e.g. the watchdog PLC's CMD^K between two cycles
    r = pmac.exchange(xch, np.zeros(6), 2)
    assert r.amp_enabled == [True, True, False, True, True, True]
    assert not mini.killed  # this very line's #3O re-enabled it: read before, or never seen


def test_a_stale_reply_is_never_taken_for_the_current_one(pmac, mini):
    xch = _armed(pmac)
    pmac.exchange(xch, np.zeros(6), 1)
    mini.stale = True  # from now on every reply is the previous line's
    with pytest.raises(PmacCommError):  # skipped, and this cycle's own never comes in time
        pmac.exchange(xch, np.zeros(6), 2)
    assert pmac.transport.counters.stale_replies >= 1
    assert xch.reading.echo == 0 and all(xch.reading.amp_enabled)  # cycle 1's reading kept


def test_a_late_duplicate_of_the_last_reply_is_skipped(pmac, mini):
    xch = _armed(pmac)
    pmac.exchange(xch, np.zeros(6), 1)
    mini.duplicate = True  # cycle 1's reply arrives again, just before cycle 2's
    pmac.exchange(xch, np.zeros(6), 2)  # decode checked cycle 2's heartbeat read-back
    assert pmac.transport.counters.stale_replies == 1
    assert pmac.transport.counters.errors == 0


def test_exchange_without_setup_reads_every_amplifier_as_killed(pmac):
    r = pmac.exchange(CycleExchange(MOTORS, 1000, 1001), np.zeros(6), 1)
    assert not any(r.amp_enabled)


def test_err_reply(pmac):
    with pytest.raises(PmacError) as info:
        pmac.unsafe("BAD", reason="test an ERR reply")
    assert info.value.code == 3


def test_control_character(pmac, mini, eth, request):
    counters = pmac.transport.counters
    before = counters.exchanges
    pmac.kill_all()  # ^K, answered with a bare ACK
    assert counters.exchanges == before + 1 and counters.errors == 0
    assert "\x0b" not in "".join(mini.lines_seen)  # never sent as (part of) a command line
    if isinstance(pmac.transport, SerialTransport):
        # The raw character itself, without the CR that ends a command line.
        assert request.getfixturevalue("pty_peer").received.endswith(b"\x0b")
    else:
        # docs/PMAC.md: CTRL_RESPONSE (0xC4), the character in wValue, no data.
        _, req, value, _, length = struct.unpack(">BBHHH", eth.packets[-1][:8])
        assert (req, value, length) == (0xC4, 0x0B, 0)


def test_download_and_verify(pmac, mini):
    text = "OPEN PLC 3 CLEAR\nP1 = P1 + 1 ; count scans\n\nCLOSE\n"
    summary = pmac.download(text, source="count.pmc")
    assert summary.buffers == ("PLC 3",) and summary.verified
    assert pmac.list_program("PLC", 3) == ["P1=P1+1"]


def test_download_error_names_the_file_line(pmac, tmp_path):
    f = tmp_path / "broken.pmc"
    f.write_text("OPEN PLC 3 CLEAR\n; comment\nP1 = 1\n\nBAD LINE\nCLOSE\n")
    with pytest.raises(PmacError) as info:
        pmac.download_file(f)
    assert f"{f}:5" in str(info.value) and info.value.code == 3


def test_urls():
    for url in ("ftp://x", "tcp://", "tcp://h:0", "tcp://h:99999", "serial://", "sim://",
                "serial:///dev/x?baud=fast", "serial:///dev/x?parity=E", "udp://h:1/path"):
        with pytest.raises(TransportUrlError):
            open_transport(url, timeout_s=0.1)


def test_tcp_refused_connection_is_a_comm_error():
    server = TcpPeer(None)
    port = server.port
    server.sock.close()
    with pytest.raises(PmacCommError, match="cannot connect"):
        open_transport(f"tcp://127.0.0.1:{port}", timeout_s=0.2)


def test_tcp_long_reply_via_readready_getbuffer(tcp_peer, mini, eth):
    mini.buffers[("PROG", 7)] = [f"X{i}:{i}" for i in range(400)]  # > 1400 bytes
    with Pmac(open_transport(f"tcp://127.0.0.1:{tcp_peer.port}", timeout_s=1.0)) as p:
        assert p.list_program("PROG", 7) == mini.buffers[("PROG", 7)]
    kinds = [pkt[1] for pkt in eth.packets]
    assert 0xC2 in kinds and 0xC5 in kinds


def test_tcp_split_reads(eth, mini):
    server = TcpPeer(eth, chunk=3).start()
    try:
        with Pmac(open_transport(f"tcp://127.0.0.1:{server.port}", timeout_s=1.0)) as p:
            r = p.exchange(CycleExchange(MOTORS, 1000, 1001), np.zeros(6), 7)
            assert r.pos_counts[5] == 6000.5
    finally:
        server.close()


def test_tcp_timeout_then_reconnect_and_flush(tcp_peer, eth):
    # A generous timeout: the peer's answers must not miss it on a loaded machine.
    t = open_transport(f"tcp://127.0.0.1:{tcp_peer.port}", timeout_s=0.5)
    with Pmac(t) as p:
        tcp_peer.silent = 1
        with pytest.raises(PmacTimeout):
            p.get_var("P", 1)
        assert t.counters.timeouts == 1 and t.counters.retries == 0  # TCP never retries
        assert p.get_var("P", 1) == 0.0
        assert tcp_peer.connections == 2
        # Two rounds asked for; the recovery FLUSH is on the wire but counted apart.
        assert (t.counters.exchanges, t.counters.resyncs, t.counters.requests) == (2, 1, 3)
        assert 0xB3 in [pkt[1] for pkt in eth.packets]  # FLUSH after the reconnect


def test_udp_retries_reads_once_but_never_writes(udp_peer, mini):
    t = open_transport(f"udp://127.0.0.1:{udp_peer.port}", timeout_s=0.5, retries=1)
    with Pmac(t) as p:
        udp_peer.silent = 1
        assert p.get_var("P", 5) == 0.0
        assert t.counters.retries == 1
        udp_peer.silent = 1
        n = len(mini.lines_seen)
        with pytest.raises(PmacTimeout):
            p.set_var("P", 5, 1.0)
        # A retry would have been sent before the timeout was raised; the answer to one more
        # request shows the peer has read everything sent before it.
        assert p.get_var("P", 6) == 0.0
        assert [x for x in mini.lines_seen[n:] if x.startswith("P5")] == ["P5=1"]


def test_udp_late_reply_is_never_taken_for_the_current_one(udp_peer, mini):
    # Each later request has the whole time-out, 1 s, to be answered by the peer's thread:
    # a 0.3-s one failed once in a full run (a pause of the test process, not of the link).
    t = open_transport(f"udp://127.0.0.1:{udp_peer.port}", timeout_s=1.0, retries=0)
    with Pmac(t) as p:
        mini.p[1] = 111.0
        mini.p[2] = 222.0
        udp_peer.late, udp_peer.late_s = 1, 1.5
        start = time.monotonic()
        with pytest.raises(PmacTimeout):
            p.get_var("P", 1)
        # The late "111" is sent 1.5 s after its request, while the next requests wait; it
        # must never be their answer. Ask until well after it was due.
        while time.monotonic() < start + 2.0:
            assert p.get_var("P", 2) == 222.0
        assert len(set(udp_peer.sources)) >= 2  # a fresh port after the timeout


def test_serial_bytes_on_the_wire(pty_peer):
    with Pmac(open_transport(f"serial://{pty_peer.path}", timeout_s=1.0)) as p:
        p.get_var("P", 7)
        p.kill_all()  # answered: the peer has read it
    assert pty_peer.received.startswith(b"P7\r\x0b")


def test_serial_late_reply_is_never_taken_for_the_next_one(pty_peer, mini):
    mini.p[1], mini.p[2] = 111.0, 222.0
    t = open_transport(f"serial://{pty_peer.path}", timeout_s=0.4)
    with Pmac(t) as p:
        # "111" comes 0.2 s after the timeout, in the middle of the resync's 0.4-s quiet wait:
        # 0.2 s of slack either way for a loaded machine.
        pty_peer.late, pty_peer.late_s = 1, 0.6
        with pytest.raises(PmacTimeout):
            p.get_var("P", 1)
        assert p.get_var("P", 2) == 222.0
        assert t.counters.discarded_bytes >= len(b"111\r\x06")
        assert (t.counters.exchanges, t.counters.resyncs) == (2, 1)


def test_serial_line_that_never_goes_quiet_fails_the_resync(pty_peer):
    # The quiet period is the timeout: 0.2 s, 40 times the chatter's, so that a loaded
    # machine's pauses of the chatter thread do not make the line quiet.
    t = open_transport(f"serial://{pty_peer.path}", timeout_s=0.2)
    stop = threading.Event()

    def chatter() -> None:  # a controller stuck printing
        while not stop.is_set():
            os.write(pty_peer.master, b"x")
            time.sleep(0.005)

    with Pmac(t) as p:
        pty_peer.silent = 1
        talker = threading.Thread(target=chatter)
        talker.start()
        try:
            with pytest.raises(PmacCommError):
                p.get_var("P", 1)
        finally:
            stop.set()
            talker.join()
        assert t.counters.resyncs == 1 and t.counters.errors == 2  # the request, the resync


def test_serial_port_errors_are_comm_errors():
    master, slave = os.openpty()
    tty.setraw(slave)
    try:
        t = open_transport(f"serial://{os.ttyname(slave)}", timeout_s=0.1)
        with Pmac(t) as p:
            os.close(master)  # the far end hangs up: EIO on every use of the port
            master = -1
            for _ in range(2):  # the request, and again after the failed resync
                with pytest.raises(PmacCommError):
                    p.get_var("P", 1)
    finally:
        os.close(slave)
        if master >= 0:
            os.close(master)


def test_serial_timeout_resyncs_with_cancel(pty_peer):
    t = open_transport(f"serial://{pty_peer.path}", timeout_s=0.5)
    with Pmac(t) as p:
        pty_peer.silent = 1
        with pytest.raises(PmacTimeout):
            p.get_var("P", 7)
        assert p.get_var("P", 7) == 0.0
    assert b"\x18" in pty_peer.received


def test_closed_transport_refuses():
    from pmac_peer import EthernetPeer, MiniPmac

    t = open_transport("sim://", timeout_s=0.1, sim_peer=EthernetPeer(MiniPmac()))
    t.close()
    t.close()
    with pytest.raises(PmacCommError):
        t.query("P1")
