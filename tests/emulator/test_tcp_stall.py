"""A TCP host that stops reading its replies holds the emulator up for TCP_SEND_STALL_S at
most, then loses its connection; the other hosts are still served (real loopback sockets)."""

from __future__ import annotations

import socket
import time

from emu_bytes import address, ends_reply, getresponse, recv_until

from hil_sim import servers


def test_a_host_that_stops_reading_is_dropped_and_the_others_still_served(served, tcp,
                                                                          monkeypatch):
    monkeypatch.setattr(servers, "TCP_SEND_STALL_S", 0.2)
    assert tcp.sendall(getresponse("P1")) is None and recv_until(tcp, ends_reply)
    deaf = socket.socket()
    deaf.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
    deaf.connect(address(served.endpoints["tcp"]))
    try:
        deadline = time.monotonic() + 5.0
        while len(served._tcp_conns) < 2 and time.monotonic() < deadline:
            time.sleep(0.01)
        conn = next(c for c in served._tcp_conns.values() if c.sock.getpeername()
                    == deaf.getsockname())
        conn.sock.setsockopt(socket.SOL_SOCKET, socket.SO_SNDBUF, 4096)
        # 1400-byte replies the deaf host never reads: both buffers fill, the emulator waits.
        deaf.sendall(getresponse("P1..700") * 200)
        time.sleep(0.05)
        start = time.monotonic()
        tcp.sendall(getresponse("P1"))
        assert recv_until(tcp, ends_reply) == b"0\r\x06"
        assert time.monotonic() - start < 5.0
        deadline = time.monotonic() + 5.0
        while conn.sock.fileno() >= 0 and time.monotonic() < deadline:
            time.sleep(0.01)
        assert conn.sock.fileno() < 0  # dropped
    finally:
        deaf.close()
