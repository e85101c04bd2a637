"""Security: the emulator binds loopback only unless told otherwise; the terminal sends nothing
the command guard refuses (proved by a relay that records every byte on the wire and by the
emulator's state); user strings of the config cannot become commands."""

from __future__ import annotations

import ipaddress
import json
import subprocess
import time

import pytest
import yaml
from reliability_helpers import (
    CLI,
    EMULATOR_CONFIG,
    RecordingRelay,
    address,
    bound_sockets,
    run_cli,
)

from umac_ctrl.config import load_config
from umac_ctrl.errors import ConfigError
from umac_ctrl.pmac.codec import encode_getresponse


def _is_loopback(host: str) -> bool:
    return ipaddress.ip_address(host).is_loopback


def test_emulator_endpoints_are_loopback_in_the_ready_file_and_the_kernel(emulator):
    eps = emulator.endpoints
    assert set(eps) == {"tcp", "udp", "pty", "control"}
    for name in ("tcp", "udp", "control"):
        assert _is_loopback(address(eps[name])[0]), eps
    bound = [s for s in bound_sockets(emulator.process.pid) if s.listening]
    ports = {(s.proto.rstrip("6"), s.port) for s in bound}
    for name, proto in (("tcp", "tcp"), ("udp", "udp"), ("control", "tcp")):
        assert (proto, address(eps[name])[1]) in ports, (name, bound)
    assert bound and all(_is_loopback(s.host) for s in bound), bound


def test_emulator_with_no_endpoint_options_binds_loopback(tmp_path):
    ready = tmp_path / "ready.json"
    proc = subprocess.Popen([*CLI, "emulator", "--ready-file", str(ready)],
                            stdout=subprocess.DEVNULL, stderr=subprocess.PIPE, text=True)
    try:
        deadline = time.monotonic() + 20.0
        while not ready.exists() and proc.poll() is None and time.monotonic() < deadline:
            time.sleep(0.02)
        if proc.poll() is not None:
            err = proc.stderr.read()
            if "in use" in err:
                pytest.skip(f"port 1025 is taken on this machine: {err.strip()}")
            pytest.fail(f"emulator exited {proc.returncode}: {err}")
        eps = json.loads(ready.read_text())
        assert eps["tcp"] == eps["udp"] == "127.0.0.1:1025"
        bound = [s for s in bound_sockets(proc.pid) if s.listening]
        assert len(bound) == 3 and all(_is_loopback(s.host) for s in bound), bound
    finally:
        proc.terminate()
        proc.wait(10)
        proc.stderr.close()
    assert proc.returncode == 0


# ---------------------------------------------------------------------------------------------
# The terminal and the guard.

# Each would change or wreck the controller if it were sent: reset, factory defaults, flash
# write, password, buffer deletion, and the same hidden behind spacing, case, comments, control
# characters, a second line, or a chain with harmless commands.
REFUSED = [
    "$$$", "$$$***", "$ $ $", "SAVE", "save", "S A V E", "PASSWORD=secret", "DELETE GATHER",
    "DELETE PLCC 1", "P1=1 SAVE", "#1K;SAVE", "P1=1;", "P1=1\rSAVE", "P1=1\nP2=2", "#1J+\x0b",
    "\x1b[A", "P77=nan", "P77=inf", "P77=1e400", "P77=12abc", "OPEN PLC 1 CLEAR", "#1J+",
    "CMD\"$$$\"", "I5=2 $$$***", "hello",
]
SENTINEL = 77  # a P-variable the refused lines would clear ($$$) or set (P77=…)


@pytest.fixture
def relay(emulator):
    with RecordingRelay(address(emulator.endpoints["tcp"])) as r:
        yield r


def _prepare(control) -> dict:
    control.command("I3=2 I6=1 P77=4242.5")
    control.command("#1J/")  # closed loop: $$$ would kill it
    return control.state([SENTINEL])


def _unchanged(before: dict, after: dict) -> None:
    assert after["p"] == before["p"]
    assert [m["mode"] for m in after["motors"]] == [m["mode"] for m in before["motors"]]
    assert after["plcs"] == before["plcs"] and after["events"] == before["events"]


def test_term_refuses_the_guard_table_and_sends_nothing_of_it(relay, control):
    before = _prepare(control)
    proc = run_cli("term", "--url", relay.url, *REFUSED, "VER", timeout=60)
    # The relay saw exactly one request: the VER that closes the list, as the terminal built it.
    assert bytes(relay.received) == encode_getresponse(b"VER")
    assert proc.returncode == 2, proc
    assert proc.stdout.strip() == "1.947"
    refusals = [ln for ln in proc.stderr.splitlines() if ln.startswith("not sent: ")]
    assert len(refusals) == len(REFUSED) and "Traceback" not in proc.stderr, proc.stderr
    _unchanged(before, control.state([SENTINEL]))


def test_term_refuses_the_same_lines_read_from_stdin(relay, control):
    before = _prepare(control)
    lines = [t for t in REFUSED if "\r" not in t and "\n" not in t]
    proc = run_cli("term", "--url", relay.url, stdin="\n".join([*lines, "P77"]) + "\n",
                   timeout=60)
    assert bytes(relay.received) == encode_getresponse(b"P77")
    assert proc.returncode == 2 and proc.stdout.strip() == "4242.5", proc
    assert proc.stderr.count("not sent: ") == len(lines)
    _unchanged(before, control.state([SENTINEL]))


def test_relay_records_what_the_terminal_does_send(relay, control):
    # The proof above is only as good as the relay: an accepted assignment must show up.
    _prepare(control)
    proc = run_cli("term", "--url", relay.url, "P77=5", timeout=60)
    assert proc.returncode == 0, proc
    assert bytes(relay.received) == encode_getresponse(b"P77=5")
    assert control.state([SENTINEL])["p"] == {str(SENTINEL): 5.0}


# ---------------------------------------------------------------------------------------------
# Config strings: joint names go to logs and reports, never to the wire; anything that could
# be read as a command is refused by the loader.

@pytest.mark.parametrize("name", ["a;SAVE", "$$$", "a b", "x\rSAVE", "#1K", "P1=1", "é", "",
                                  "x" * 65])
def test_joint_names_that_could_carry_commands_are_refused(tmp_path, name):
    text = EMULATOR_CONFIG.read_text().replace("name: left_slider_1,",
                                               f"name: {json.dumps(name)},", 1)
    path = tmp_path / "cfg.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert any("machine.joints[0].name" in line for line in info.value.problems)


def _requests(stream: bytes) -> list[tuple[int, bytes]]:
    """The (request code, data) of every request in a recorded TCP stream."""
    from hil_sim.ethernet import request_size
    from umac_ctrl.pmac.wire import HEADER, HEADER_SIZE

    out, buf = [], bytearray(stream)
    while buf:
        size = request_size(buf)
        assert size is not None and len(buf) >= size, "the client sent a broken request"
        out.append((HEADER.unpack_from(buf)[1], bytes(buf[HEADER_SIZE:size])))
        del buf[:size]
    return out


DANGEROUS_NAMES = ["SAVE", "DELETE", "PASSWORD", "zzj4", "zzj5", "zzj6"]


def test_a_whole_run_sends_only_guarded_lines_and_never_a_joint_name(emulator, relay, tmp_path,
                                                                   smoke_config):
    from umac_ctrl.pmac import guard
    from umac_ctrl.pmac.wire import Request
    from umac_ctrl.runtime.session import run_session

    # The smoke limits: what goes on the wire is under test, not whether this machine keeps
    # the product's 20-ms timeout and 50-ms watchdog for the whole run (tests/conftest.py).
    doc = yaml.safe_load(smoke_config.read_text())
    for joint, name in zip(doc["machine"]["joints"], DANGEROUS_NAMES, strict=True):
        joint["name"] = name
    path = tmp_path / "names.yaml"
    path.write_text(yaml.safe_dump(doc, sort_keys=False))
    cfg = load_config(path)  # the loader accepts them: they are plain identifiers
    assert [j.name for j in cfg.machine.joints] == DANGEROUS_NAMES
    result = run_session(cfg, relay.url, expect_emulator=True, duration=0.5,
                         log_path=tmp_path / "run.mcap")
    assert result.completed, result.stop_reason
    requests = _requests(bytes(relay.received))
    # Everything went through the relay: the watchdog download and every cycle's line.
    assert any(code == Request.WRITEBUFFER for code, _ in requests)
    assert sum(b" P1000=" in data for _, data in requests) >= result.loop["cycles"] > 0
    for code, data in requests:
        if code == Request.WRITEBUFFER:
            lines = [ln for ln in data.decode("ascii").split("\0") if ln]
        elif code in (Request.GETRESPONSE, Request.SENDLINE):
            lines = [data.decode("ascii")]
        else:
            assert data == b"", (code, data)  # control characters, FLUSH: no text
            continue
        for line in lines:
            guard.check_line(line)
    for name in DANGEROUS_NAMES:
        assert name.encode() not in relay.received, name
