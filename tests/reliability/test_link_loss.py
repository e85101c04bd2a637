"""A link lost in the middle of a request ends in PmacCommError on every transport, never in
a bare OSError (which the loop would not count as a communication failure: a traceback)."""

from __future__ import annotations

import os
import socket
import threading
import tty

import numpy as np
import pytest

from umac_ctrl.pmac import CycleExchange, Pmac, PmacCommError, open_transport

MOTORS = [1, 2, 3, 4, 5, 6]


def _exchange(url: str) -> None:
    with Pmac(open_transport(url, timeout_s=0.5)) as pmac:
        pmac.exchange(CycleExchange(MOTORS, 1000, 1001), np.zeros(6), 1)


def test_tcp_peer_closing_after_the_request():
    server = socket.create_server(("127.0.0.1", 0))

    def serve() -> None:
        conn, _ = server.accept()
        conn.recv(4096)
        conn.close()

    t = threading.Thread(target=serve)
    t.start()
    try:
        with pytest.raises(PmacCommError):
            _exchange(f"tcp://127.0.0.1:{server.getsockname()[1]}")
    finally:
        t.join()
        server.close()


def test_udp_peer_gone():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    port = sock.getsockname()[1]
    sock.close()  # nothing listens: ICMP port unreachable, or silence
    with pytest.raises(PmacCommError):
        _exchange(f"udp://127.0.0.1:{port}")


def test_serial_line_hung_up_after_the_request():
    master, slave = os.openpty()
    tty.setraw(slave)
    path = os.ttyname(slave)  # kept open until the end, so the master reads only the request

    def hang_up() -> None:
        os.read(master, 4096)  # the request arrived; now the controller goes away
        os.close(master)

    t = threading.Thread(target=hang_up)
    t.start()
    try:
        with pytest.raises(PmacCommError):
            _exchange(f"serial://{path}")
    finally:
        t.join()
        os.close(slave)
