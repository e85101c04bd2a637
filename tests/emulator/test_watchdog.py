"""The watchdog PLC of firmware_programs/watchdog.pmc, downloaded unchanged over TCP, in
stepped time: a live heartbeat keeps the motors enabled; a stopped one kills them all within
the timeout + 10 ms of emulator time, and keeps them killed until the host re-arms it."""

from __future__ import annotations

import socket
from pathlib import Path

import pytest
from emu_bytes import address, packet, recv_until

from umac_ctrl.pmac.programs import preprocess_file  # the host-side #define expansion only

WATCHDOG = Path(__file__).resolve().parents[2] / "firmware_programs" / "watchdog.pmc"
TIMEOUT_MS = 50.0  # WD_TIMEOUT_MS in the file
HEARTBEAT, ECHO, TRIPPED = 1000, 1001, 1003
WRITEBUFFER = 0xC6


@pytest.fixture
def armed(emu, served):
    """The watchdog downloaded with WRITEBUFFER, all six loops closed, PLC 1 enabled."""
    lines = [line.text for line in preprocess_file(WATCHDOG)]
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        data = b"".join(x.encode() + b"\x00" for x in lines)
        assert len(data) <= 1024
        s.sendall(packet(WRITEBUFFER, data))
        assert recv_until(s, lambda d: len(d) >= 4) == b"\x00\x00\x00\x00"
    assert emu.command("I5=2 #1J/#2J/#3J/#4J/#5J/#6J/ ENABLE PLC 1") == b"\x06"
    assert emu.command("LIST PLC 1").count(b"\r") == 21  # the body between OPEN and CLOSE
    return emu


def beat(emu, seconds: float, start: int = 1) -> int:
    """Advance the heartbeat once per ~1 ms of emulator time for ``seconds``."""
    k = start
    end = emu.time + seconds
    while emu.time < end:
        emu.set_var("P", HEARTBEAT, k)
        emu.advance_ticks(2)
        k += 1
    return k


def wired_modes(emu) -> set[str]:
    return {emu.motor(n)["mode"] for n in range(1, 7)}


def test_heartbeat_running_keeps_the_motors_enabled(armed):
    k = beat(armed, 1.0)
    assert wired_modes(armed) == {"closed_loop"}
    assert armed.get_var("P", TRIPPED) == 0
    assert armed.get_var("P", ECHO) == k - 1  # the PLC echoes the heartbeat


def test_heartbeat_stopped_kills_all_motors_within_timeout(armed):
    beat(armed, 0.3)
    stopped_at = armed.time
    while wired_modes(armed) != {"killed"}:
        armed.advance_ticks(1)
        assert armed.time - stopped_at < 1.0
    elapsed_ms = (armed.time - stopped_at) * 1000.0
    assert TIMEOUT_MS - 2.0 <= elapsed_ms <= TIMEOUT_MS + 10.0
    assert all(armed.motor(n)["killed"] for n in range(1, 9))
    assert armed.get_var("P", TRIPPED) == 1


def test_a_tripped_watchdog_kills_again_what_a_host_reenables(armed):
    k = beat(armed, 0.1)
    armed.advance(0.2)
    assert wired_modes(armed) == {"killed"}
    # A host that comes back writes outputs (and the heartbeat) as if nothing had happened.
    assert armed.command(f"#1O10#2O-10#3J/ P{HEARTBEAT}={k}") == b"\x06"
    assert armed.motor(1)["mode"] == "open_loop" and armed.motor(3)["mode"] == "closed_loop"
    armed.advance_ticks(1)  # one servo tick = one scan of the background PLC
    assert wired_modes(armed) == {"killed"}
    assert armed.get_var("P", TRIPPED) == 1
    assert armed.get_var("P", ECHO) < k  # the echo stays stopped: the host sees the trip


def test_watchdog_does_not_run_without_background_plcs(armed):
    armed.command("I5=1")
    beat(armed, 0.1)
    armed.advance(0.5)
    assert wired_modes(armed) == {"closed_loop"}


def test_rearming_after_a_trip(armed):
    beat(armed, 0.1)
    armed.advance(0.2)
    assert wired_modes(armed) == {"killed"}
    assert armed.command("P1004=0 #1J/#2J/#3J/#4J/#5J/#6J/") == b"\x06"
    beat(armed, 0.5, start=5000)
    assert wired_modes(armed) == {"closed_loop"}
    assert armed.get_var("P", TRIPPED) == 0
