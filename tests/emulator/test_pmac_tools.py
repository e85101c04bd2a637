"""The PMAC tools people already run, against a real `umac-ctrl emulator` process on loopback.

Diamond's dls-pmacanalyse reads a controller's whole configuration for a backup; dls-pmaclib
is the library under it and under other tools. Both run unchanged here: the emulator is a
second process on a free 127.0.0.1 port with firmware_programs/ downloaded by our own client,
and every request the tools send is recorded with its reply (docs/emulator-factory-state.md).

The backup drives dls-pmacanalyse's own read-out (``Pmac.readHardware``, what its ``--backup``
runs); its comparison and web pages only re-read local files (and take tens of seconds), so
the factory comparison is made here against the tool's listing directly.
"""

from __future__ import annotations

import re
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import pytest
from emu_process import start, stop
from factory_differences import (
    FACTORY_DIFFERENCES,
    FACTORY_LISTING,
    SAVED_SETUP,
    TIMERS,
    analyse_pmac,
    listing_ivars,
)

from hil_sim.state import N_CS
from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.pmac import Pmac, open_transport, watchdog_defines
from umac_ctrl.pmac.programs import preprocess_file

PmacEthernetInterface = pytest.importorskip("dls_pmaclib.dls_pmacremote").PmacEthernetInterface

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware_programs"
DOWNLOAD_ORDER = ("mvars.pmc", "cs_setup.pmc", "watchdog.pmc", "pvt_template.pmc")
DOWNLOADED = {"plc": {1}, "program": {10}}  # the buffers of DOWNLOAD_ORDER
KINEMATICS = {  # kinematic buffers of &1, sent line by line as a terminal would
    "forward": ["Q7=P100+1", "Q8=P101*2"],
    "inverse": ["P100=Q7-1"],
}
ERR = re.compile(r"ERR\d{3}")
LIST_PIECE = re.compile(r"(&\d+)?list (plc \d+|program \d+|forward|inverse),(\d+),80")


def _download(url: str) -> None:
    """firmware_programs/ in the README's order, with the packaged config's #define values."""
    s = load_config(default_config_path()).safety
    defines = watchdog_defines(plc=s.watchdog_plc, heartbeat_var=s.heartbeat_var,
                               echo_var=s.heartbeat_echo_var, timeout_ms=s.watchdog_timeout_ms)
    with Pmac(open_transport(url, timeout_s=2.0)) as pmac:
        for name in DOWNLOAD_ORDER:
            pmac.download_lines(preprocess_file(FIRMWARE / name, defines))
        for kind, lines in KINEMATICS.items():
            for line in (f"&1 OPEN {kind.upper()} CLEAR", *lines, "CLOSE"):
                pmac.transport.query(line)


@contextmanager
def served_emulator(tmp_path: Path) -> Iterator[int]:
    """A fresh emulator process with firmware_programs/ downloaded; yields its TCP port."""
    proc, ends = start(tmp_path, "--tcp", "127.0.0.1:0")
    try:
        host, port = ends["tcp"].rsplit(":", 1)
        assert host == "127.0.0.1"
        _download(f"tcp://127.0.0.1:{port}")
        yield int(port)
    finally:
        code, err = stop(proc)
        assert code == 0, err.decode()


# ---------------------------------------------------------------------- dls-pmacanalyse
def test_dls_pmacanalyse_backup_reads_everything_without_an_error(tmp_path, monkeypatch):
    log: list[tuple[str, str, bool]] = []
    send = analyse_pmac.Pmac.sendCommand

    def recording(self, text):
        reply, ok = send(self, text)
        log.append((text, reply, ok))
        return reply, ok

    monkeypatch.setattr(analyse_pmac.Pmac, "sendCommand", recording)
    with served_emulator(tmp_path) as port:
        tool = analyse_pmac.Pmac("emulator")
        tool.setProtocol("127.0.0.1", port, False)
        t0 = time.monotonic()
        tool.readHardware(str(tmp_path), False, False, False, False)  # raises on a failed read
        elapsed = time.monotonic() - t0
    print(f"dls-pmacanalyse backup: {len(log)} requests in {elapsed:.1f} s")

    assert log[0][0] == "cid" and log[-1][0] == "m5000..5031"  # first and last read
    assert all(ok for _q, _r, ok in log)
    assert tool.numCoordSystems == N_CS  # I68 = 15
    # The only ERR replies are the tool's end-of-listing signals: LIST of a buffer never
    # opened, or past the end of one that was (it reads buffers in 80-word pieces).
    last_offset: dict[tuple[str | None, ...], int] = {}  # per buffer, the last line seen
    for text, reply, _ok in log:
        piece = LIST_PIECE.fullmatch(text)
        if not ERR.search(reply):
            if piece:
                offsets = re.findall(r"(?:^|\r)(\d+):", reply)
                last_offset[piece.group(1, 2)] = int(offsets[-1])
            continue
        assert piece is not None, (text, reply)
        seen = last_offset.get(piece.group(1, 2))
        if seen is None:  # a buffer never opened, probed at its start
            assert (piece.group(3), reply) == ("0", "\x07ERR015\r"), text
        else:  # past the end of one that was read
            assert int(piece.group(3)) > seen and reply == "\x07ERR003\r", text
    listed = {key for key in last_offset if key[0] is None}
    assert listed == {(None, f"{kind} {n}") for kind, ns in DOWNLOADED.items() for n in ns}

    backup = (tmp_path / "emulator.pmc").read_text()
    for kind, numbers in DOWNLOADED.items():
        found = {int(n) for n in re.findall(rf"^open {kind} (\d+)", backup, re.I | re.M)}
        assert found == numbers, kind
    for kind, lines in KINEMATICS.items():
        block = re.search(rf"^&1 open {kind}.*?^close", backup, re.I | re.M | re.S)
        assert block is not None, kind
        assert [ln.replace(" ", "") for ln in block.group().splitlines()[1:-1]] == lines

    # The factory I-variables, read back: the listing's, except the documented differences
    # (factory_differences.py) and the saved set-up a freshly started emulator runs with.
    got = listing_ivars(tmp_path / "emulator.pmc")
    assert set(got) == set(range(8192))
    want = listing_ivars(FACTORY_LISTING) | FACTORY_DIFFERENCES
    differing = {n for n in got if got[n] != want[n]}
    assert differing <= SAVED_SETUP | TIMERS, sorted(differing - SAVED_SETUP - TIMERS)
    assert differing & SAVED_SETUP  # the commissioned loop is there, and read back


# ---------------------------------------------------------------------- dls-pmaclib
@pytest.fixture(scope="module")
def pmaclib_port(tmp_path_factory) -> Iterator[int]:
    with served_emulator(tmp_path_factory.mktemp("pmaclib")) as port:
        yield port


@pytest.fixture
def remote(pmaclib_port) -> Iterator[PmacEthernetInterface]:
    # dls-pmaclib counts axes from MACRO ICs (I20–I23) on all but a Geo Brick; the UMAC's axes
    # are on local Servo ICs (I20–I23 = $0), so it must be told the eight motors.
    r = PmacEthernetInterface(numAxes=8, timeout=3.0)
    r.setConnectionParams("127.0.0.1", pmaclib_port)
    assert r.connect() is None
    yield r
    r.disconnect()


def _wait_position(remote: PmacEthernetInterface, motor: int, target: float) -> None:
    deadline = time.monotonic() + 20.0  # a 1000-count jog takes about 0.5 s of servo time
    while float(remote.sendCommand(f"#{motor}P")[0][:-2]) != target:
        assert time.monotonic() < deadline, f"motor {motor} never reached {target}"
        time.sleep(0.02)


def test_get_ivars_answers_in_the_controllers_formats(remote):
    assert remote.getIVars(0, [10, 20, 21, 22, 23, 68]) == ["3714074", "$0", "$0", "$0", "$0", "15"]
    assert remote.getAxisSetupIVars(7, [0, 2, 8, 25, 30, 83]) == [
        "1", "$78312", "96", "$78310", "2000", "$78311"]  # fmt: skip
    assert remote.getIVars(900, [0, 2, 24]) == ["0", "$35E5", "$40001"]  # unconfigured motor 9
    assert remote.getNumberOfAxes() == 8


def test_disable_limits_round_trip_leaves_ixx24_as_it_was(remote):
    for motor, before in ((1, "$1"), (2, "$40001")):
        remote.setVar(f"i{motor}24", before)
        remote.disableLimits(motor, True)
        assert remote.getIVars(100 * motor, [24]) == [f"${int(before[1:], 16) | 0x20000:X}"]
        remote.disableLimits(motor, False)
        assert remote.getIVars(100 * motor, [24]) == [before]
    remote.setVar("i224", "$1")


def test_send_series_reports_each_line_and_the_one_refused(remote):
    series = [(1, "P1=5"), (2, "P2=P1*2"), (3, "P2 I124"), (4, "#9P#9?"), (5, "XYZZY")]
    results = list(remote.sendSeries(series))
    assert [(ok, n) for ok, n, _cmd, _reply in results] == [
        (True, 1), (True, 2), (True, 3), (True, 4), (False, 5)]  # fmt: skip
    assert [reply for *_x, reply in results] == [
        "\x06", "\x06", "10\r$1\r\x06", "0\r000000000000\r\x06", "\x07ERR003\r"]  # fmt: skip


def test_jogs_move_the_motor_and_stop(remote):
    motor = 7  # servoed but not wired to the plant: it follows its commanded position
    start_pos = float(remote.sendCommand(f"#{motor}P")[0][:-2])
    for call, target in ((lambda: remote.jogInc(motor, "pos", 1000), start_pos + 1000),
                         (lambda: remote.jogInc(motor, "neg", 400), start_pos + 600),
                         (lambda: remote.jogTo(motor, start_pos), start_pos)):  # fmt: skip
        _cmd, reply, ok = call()
        assert (reply, ok) == ("\x06", True)
        _wait_position(remote, motor, target)
    remote.jogContinous(motor, "pos")
    deadline = time.monotonic() + 20.0
    while float(remote.sendCommand(f"#{motor}P")[0][:-2]) <= start_pos + 100:
        assert time.monotonic() < deadline, "J+ did not move the motor"
        time.sleep(0.02)
    assert remote.jogStop(motor)[1:] == ("\x06", True)
    deadline = time.monotonic() + 20.0
    while remote.sendCommand(f"#{motor}V")[0] != "0\r\x06":
        assert time.monotonic() < deadline, "J/ did not stop the motor"
        time.sleep(0.02)
    assert remote.homeCommand(motor)[1:] == ("\x06", True)
    status = remote.sendCommand(f"#{motor}?")[0][:-2]
    assert int(status[6:], 16) & (1 << 10)  # home complete
    assert remote.sendCommand(f"#{motor}K#{motor}?")[0] == "842000000400\r\x06"  # killed, home kept


# dls-pmacanalyse 3.0.0's console script refuses every option (its __main__ puts an argparse
# parser that knows only -h and -v in front of the tool's own getopt parsing), so the command
# is run through that inner entry point, dls_pmacanalyse.dls_pmacanalyse.main.
ANALYSE_MAIN = "import sys; from dls_pmacanalyse.dls_pmacanalyse import main; sys.exit(main())"


@pytest.mark.slow  # the tool's own comparison parses its factory listings: ~40 s on 2 cores
def test_the_dls_pmacanalyse_command_backs_up_and_compares(tmp_path):
    with served_emulator(tmp_path) as port:
        run = subprocess.run(
            [sys.executable, "-c", ANALYSE_MAIN, f"--backup={tmp_path}/b",
             f"--resultsdir={tmp_path}/r", "--pmac=emulator", f"--tcpip=127.0.0.1:{port}"],
            capture_output=True, text=True, timeout=600, check=False,
        )  # fmt: skip
    assert run.returncode == 0, run.stderr
    assert "FAILED TO CONNECT" not in run.stderr and "Warning" not in run.stderr, run.stderr
    backup = (tmp_path / "b" / "emulator.pmc").read_text()
    assert re.search(r"^open plc 1 clear$", backup, re.M)
    assert re.search(r"^open program 10 clear$", backup, re.M)
    assert (tmp_path / "r" / "index.htm").exists()
