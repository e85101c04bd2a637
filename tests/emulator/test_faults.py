"""Each fault knob does what it says, set at run time through the JSON-lines control socket."""

from __future__ import annotations

import json
import select
import socket

import pytest
from emu_bytes import address, ends_reply, getresponse, recv_until

from hil_sim.faults import FaultConfig, FaultConfigError
from umac_ctrl.pmac.tcp import TcpTransport


class Control:
    """A client of the control socket, written against its documented JSON-lines protocol."""

    def __init__(self, endpoint: str) -> None:
        self.sock = socket.create_connection(address(endpoint), timeout=5)
        self.file = self.sock.makefile("rb")

    def __call__(self, **req) -> dict:
        self.sock.sendall(json.dumps(req).encode() + b"\n")
        return json.loads(self.file.readline())

    def close(self) -> None:
        self.file.close()
        self.sock.close()


@pytest.fixture
def control(served):
    c = Control(served.endpoints["control"])
    yield c
    c.close()


@pytest.fixture
def udp(served):
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.settimeout(5)
        s.connect(address(served.endpoints["udp"]))
        yield s


def faults(control, **knobs) -> None:
    assert control(cmd="faults", set=knobs)["ok"]


def nothing_arrives(sock: socket.socket, wait_s: float = 0.3) -> bool:
    return not select.select([sock], [], [], wait_s)[0]


def test_drop(control, udp, emu):
    faults(control, drop=1.0)
    udp.send(getresponse("P40=1"))
    assert nothing_arrives(udp)
    assert emu.get_var("P", 40) == 1.0  # executed, reply lost
    faults(control, drop=0.0)
    udp.send(getresponse("P40"))
    assert udp.recv(64) == b"1\r\x06"


def test_delay_holds_the_reply_back(control, udp):
    faults(control, delay_ms=600.0)
    udp.send(getresponse("VER"))
    assert nothing_arrives(udp, 0.1)
    assert udp.recv(64) == b"1.947  \r\x06"


def test_latency_and_jitter_hold_the_reply_back(control, udp):
    faults(control, latency_us=400000.0, latency_jitter_us=200000.0, jitter_ms=1.0)
    udp.send(getresponse("VER"))
    assert nothing_arrives(udp, 0.1)
    assert udp.recv(64) == b"1.947  \r\x06"


def test_corrupt_flips_one_bit(control, udp):
    faults(control, corrupt=1.0)
    udp.send(getresponse("VER"))
    bad = udp.recv(64)
    good = b"1.947  \r\x06"
    assert len(bad) == len(good)
    flipped = [a ^ b for a, b in zip(bad, good, strict=True) if a != b]
    assert len(flipped) == 1 and bin(flipped[0]).count("1") == 1


def test_truncate_cuts_the_terminator(control, udp):
    faults(control, truncate=1.0)
    udp.send(getresponse("VER"))
    good = b"1.947  \r\x06"
    assert udp.recv(64) == good[: len(good) // 2]


def test_duplicate_sends_twice(control, udp):
    faults(control, duplicate=1.0)
    udp.send(getresponse("VER"))
    assert udp.recv(64) == udp.recv(64) == b"1.947  \r\x06"


def test_stale_answers_with_the_previous_reply(control, udp):
    udp.send(getresponse("VER"))
    assert udp.recv(64) == b"1.947  \r\x06"
    faults(control, stale=1.0)
    udp.send(getresponse("P41=3 P41"))
    assert udp.recv(64) == b"1.947  \r\x06"
    udp.send(getresponse("P41"))
    assert udp.recv(64) == b"3\r\x06"


def test_stall_executes_but_never_answers(control, udp, emu):
    faults(control, stall=True)
    udp.send(getresponse("P42=8"))
    assert nothing_arrives(udp)
    assert emu.get_var("P", 42) == 8.0
    faults(control, stall=False)
    udp.send(getresponse("P42"))
    assert udp.recv(64) == b"8\r\x06"


def test_close_after_n_requests(control, served):
    faults(control, close_after=2)
    with socket.create_connection(address(served.endpoints["tcp"]), timeout=5) as s:
        for _ in range(2):
            s.sendall(getresponse("VER"))
            assert recv_until(s, ends_reply) == b"1.947  \r\x06"
        assert s.recv(64) == b""  # closed by the emulator


def test_a_reply_before_a_close_arrives_with_the_end_of_the_stream(control, served):
    # The host's next request goes out the moment the reply is read: had the close come after
    # the reply, that request would meet a reset. Corked, the end of the stream is already
    # there, so the transport reconnects for every request and none of them fails.
    faults(control, close_after=1)
    host, port = address(served.endpoints["tcp"])
    with TcpTransport(host, port, timeout_s=2.0) as t:
        for _ in range(50):
            assert t.query("VER").lines == ["1.947  "]
        assert t.counters.errors == 0


def test_state_reports_motors_and_p_variables(control, emu):
    emu.command("P1000=17 #1J/")
    state = control(cmd="state", p=[1000])
    assert state["ok"] and state["p"] == {"1000": 17.0}
    assert [m["mode"] for m in state["motors"][:2]] == ["closed_loop", "killed"]
    assert not state["all_killed"]
    emu.command("#1K")
    assert control(cmd="state")["all_killed"]
    assert "missed_ticks" in state


def test_push_and_offset_move_the_joint(control, emu):
    emu.command("#1J/#2J/#3J/#4J/#5J/#6J/")
    emu.advance(0.3)
    before = emu.motor(3)["counts"]
    assert control(cmd="offset", joint=2, delta=0.01)["ok"]
    emu.advance_ticks(1)
    assert emu.motor(3)["counts"] - before == pytest.approx(0.01 * 13350884.29, rel=0.01)
    assert control(cmd="push", joint=2, force=100.0)["ok"]
    emu.advance(0.2)
    assert emu.motor(3)["output_pct"] < -30.0  # the loop pushes back against +100 N·m


def test_command_over_control(control):
    assert control(cmd="command", line="VER")["reply"] == "1.947  \r\x06"


def test_lines_over_control_run_back_to_back_with_a_reply_each(control, udp):
    lines = ["OPEN PLC 9 CLEAR", "P77=5", "CLOSE", "LIST PLC 9", "P77"]
    replies = control(cmd="command", lines=lines)["replies"]
    assert len(replies) == 5 and all(not r.startswith("\x07") for r in replies)
    assert "P77=5" in replies[3] and replies[4] == "0\r\x06"  # stored in the PLC, not run
    # The buffer is closed again for every port: a host's line runs as a command.
    udp.send(getresponse("P77=3"))
    recv_until(udp, ends_reply)
    assert control(cmd="command", line="P77")["reply"] == "3\r\x06"


def test_a_host_line_during_a_line_by_line_download_goes_into_the_open_buffer(control, udp):
    """Why downloads over the control link come in one piece: the buffer is the PMAC's."""
    control(cmd="command", line="OPEN PLC 9 CLEAR")
    udp.send(getresponse("P78=4"))
    recv_until(udp, ends_reply)
    control(cmd="command", line="CLOSE")
    assert "P78=4" in control(cmd="command", line="LIST PLC 9")["reply"]
    assert control(cmd="command", line="P78")["reply"] == "0\r\x06"


def test_lines_stop_at_the_first_refused_one(control):
    replies = control(cmd="command", lines=["P79=1", "NOSUCHCOMMAND", "P79=2"])["replies"]
    assert len(replies) == 2 and replies[1].startswith("\x07ERR")
    assert control(cmd="command", line="P79")["reply"] == "1\r\x06"


@pytest.mark.parametrize("req", [{"lines": "VER"}, {"lines": ["VER"], "line": "VER"}])
def test_lines_must_be_a_list_and_alone(control, req):
    answer = control(cmd="command", **req)
    assert answer["ok"] is False and "lines (a list)" in answer["error"]


@pytest.mark.parametrize(
    "req",
    [{"cmd": "nope"}, {"cmd": "faults", "set": {"drop": 2}}, {"cmd": "faults", "set": {"x": 1}},
     {"cmd": "push", "joint": 99, "force": 1}, {"cmd": "push"}, [1, 2]],
)  # fmt: skip
def test_bad_control_requests_are_answered_not_fatal(control, req):
    control.sock.sendall(json.dumps(req).encode() + b"\n")
    answer = json.loads(control.file.readline())
    assert answer["ok"] is False and answer["error"]
    assert control(cmd="state")["ok"]


def test_control_rejects_non_json(control):
    control.sock.sendall(b"{not json\n")
    assert json.loads(control.file.readline())["ok"] is False


@pytest.mark.parametrize(
    "changes",
    [{"drop": -0.1}, {"corrupt": 1.5}, {"delay_ms": -1}, {"close_after": 1.5}, {"stall": 1},
     {"drop": "a"}, {"bogus": 1}],
)  # fmt: skip
def test_fault_config_validation(changes):
    with pytest.raises(FaultConfigError):
        FaultConfig().update(changes)
