"""A reply reflects the servo state at its request's arrival, stamped by the kernel
(hil_sim.stamps): ticks that came due between the arrival and the read run after the reply."""

from __future__ import annotations

import socket
import struct
import time

from emu_bytes import getresponse

from hil_sim import stamps
from hil_sim.emulator import Emulator


def test_a_datagram_is_stamped_between_its_send_and_its_read():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(("127.0.0.1", 0))
        assert stamps.enable(rx)
        # The kernel turns stamping on in deferred work: until then it stamps at the read.
        time.sleep(0.1)
        before = time.monotonic()
        tx.sendto(b"x", rx.getsockname())
        time.sleep(0.05)
        _data, ancdata, _flags, _addr = rx.recvmsg(16, stamps.ANCILLARY_SIZE)
        after = time.monotonic()
    arrived = stamps.arrival(ancdata)
    # The stamp is on the wall clock, turned into monotonic time: allow a millisecond for that.
    assert before - 1e-3 <= arrived <= after - 0.04


def test_a_tcp_read_is_stamped_too():
    server = socket.create_server(("127.0.0.1", 0))
    with server, socket.create_connection(server.getsockname()) as tx:
        rx, _ = server.accept()
        with rx:
            assert stamps.enable(rx)
            time.sleep(0.1)
            tx.sendall(b"x")
            time.sleep(0.05)
            _data, ancdata, _flags, _addr = rx.recvmsg(16, stamps.ANCILLARY_SIZE)
            assert stamps.arrival(ancdata) <= time.monotonic() - 0.04


def test_where_the_kernel_cannot_stamp_a_read_carries_no_stamp(monkeypatch):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as rx, \
            socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as tx:
        rx.bind(("127.0.0.1", 0))
        monkeypatch.setattr(stamps.sys, "platform", "darwin")
        assert not stamps.enable(rx)
        assert rx.getsockopt(socket.SOL_SOCKET, stamps.SO_TIMESTAMPNS) == 0
        tx.sendto(b"x", rx.getsockname())
        _data, ancdata, _flags, _addr = rx.recvmsg(16, stamps.ANCILLARY_SIZE)
    assert stamps.arrival(ancdata) is None  # handle_on then answers from the present


def test_a_socket_that_refuses_the_option_is_not_stamped():
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.close()  # setsockopt then fails (EBADF), as on a kernel without SO_TIMESTAMPNS
    assert not stamps.enable(sock)


def test_no_stamp_and_a_stamp_from_the_future():
    assert stamps.arrival([]) is None
    assert stamps.arrival([(socket.SOL_SOCKET, 99, bytes(16))]) is None
    ahead = time.time() + 3600.0  # the wall clock was stepped back since
    data = struct.pack("qq", int(ahead), 0)
    assert stamps.arrival([(socket.SOL_SOCKET, stamps.SO_TIMESTAMPNS, data)]) <= time.monotonic()


def test_a_reply_waits_only_for_the_ticks_due_at_its_arrival(cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    emu.start(thread=False)  # this test drives the clock
    try:
        session = emu.ethernet_session()
        period = 1.0 / emu.servo_hz
        t0 = emu._clock.t0
        time.sleep(40 * period)
        emu.handle_on(session, getresponse("I3=2"), arrived=t0 + 5.5 * period)
        assert emu.ticks == emu._clock.done == 5  # not the 40 due by now: they came after it
        emu.handle_on(session, getresponse("I3"))
        assert emu._clock.done >= 40  # now they are run (up to MAX_CATCHUP) or skipped
    finally:
        emu.stop()
