"""A real-time emulator behind EmulatorServer: the I/O thread drives the servo clock, and a
reply reflects the servo state at the request's arrival, idle batches included."""

from __future__ import annotations

import socket
import threading
import time

import pytest
from emu_bytes import address, getresponse

from hil_sim.emulator import IDLE_BATCH_S, Emulator
from hil_sim.servers import EmulatorServer


@pytest.fixture
def live(cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    server = EmulatorServer(emu, udp=("127.0.0.1", 0))
    server.start()
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(5)
        s.connect(address(server.endpoints["udp"]))
        yield emu, s
    server.stop()


def ask(s: socket.socket, line: str) -> tuple[bytes, float, float]:
    """The reply, and the monotonic times just before sending and just after receiving."""
    sent = time.monotonic()
    s.send(getresponse(line))
    reply = s.recv(2048)
    return reply, sent, time.monotonic()


def timer_ticks(emu: Emulator, s: socket.socket, idle_s: float) -> tuple[int, float, float]:
    """Ticks the emulator ran between two requests ``idle_s`` apart, read from the countdown
    timer I5111 (one count per servo tick), with the widest and narrowest wall-clock windows
    the two requests' handling can have been apart."""
    emu.command("I3=2 I6=1")
    _r, sent_a, got_a = ask(s, "I5111=0")
    time.sleep(idle_s)
    reply, sent_b, got_b = ask(s, "I5111")
    return -int(reply.split(b"\r")[0]), sent_b - got_a, got_b - sent_a


def test_the_io_thread_drives_the_clock(live):
    emu, s = live
    assert not any(t.name == "pmac-servo" for t in threading.enumerate())
    ticks, _lo, _hi = timer_ticks(emu, s, 0.2)
    assert ticks > 0.1 * emu.servo_hz  # it runs (at least half the ticks of 0.2 s)


@pytest.mark.parametrize("motors_on", [False, True])
def test_a_reply_reflects_every_tick_due_at_its_arrival(live, motors_on):
    emu, s = live
    if motors_on:
        emu.command("#1O0 #7J/")  # not quiescent: ticks run at their deadlines
    for _ in range(3):
        missed = emu.snapshot()["missed_ticks"]
        ticks, lo, hi = timer_ticks(emu, s, 4 * IDLE_BATCH_S)
        missed = emu.snapshot()["missed_ticks"] - missed
        # Idle, up to IDLE_BATCH_S of ticks wait for a batch: a reply without them would read
        # up to 22 ticks short of the time elapsed.
        assert lo * emu.servo_hz - 1 - missed <= ticks <= hi * emu.servo_hz + 1


def test_stopping_the_server_stops_the_clock_it_drove(cfg):
    emu = Emulator(cfg.machine, cfg.plant, realtime=True)
    server = EmulatorServer(emu, udp=("127.0.0.1", 0))
    server.start()
    time.sleep(0.05)
    server.stop()
    ticks = emu.ticks
    time.sleep(0.05)
    assert emu.snapshot()["ticks"] == ticks
