"""Program preprocessing, PVT generation (golden files), download packets, listing checks,
and the download/term commands against a real loopback peer."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from umac_ctrl.cli import main
from umac_ctrl.pmac import programs
from umac_ctrl.pmac.programs import ProgramError, ProgramLine, PvtSpec

GOLDEN = Path(__file__).parent / "golden"
FIRMWARE = Path(__file__).resolve().parents[2] / "firmware_programs"


class Sine:
    """A two-joint trajectory: a slider (m) and a wheel (rad)."""

    duration = 0.25

    def sample(self, t):
        q = np.array([0.3 + 0.01 * math.sin(2 * math.pi * t), 0.5 * t * t])
        dq = np.array([0.02 * math.pi * math.cos(2 * math.pi * t), t])
        return q, dq, np.zeros(2)


SPEC = PvtSpec(motors=(1, 3), counts_per_unit=(419430400.0, 13350629.15), axes=("X", "Z"))


def test_pvt_golden():
    text = programs.pvt_from_trajectory(10, SPEC, Sine(), segment_ms=100)
    assert text == (GOLDEN / "pvt_sine.pmc").read_text()
    assert "PVT100" in text and "PVT50" in text  # 100 + 100 + 50 ms


def test_pvt_velocity_unit_follows_isx90():
    q, dq = np.array([[0.0]]), np.array([[1.0]])
    spec = PvtSpec(motors=(1,), counts_per_unit=(1000.0,), axes=("X",), isx90_ms=500.0)
    assert "X0:500" in programs.pvt_program(1, spec, 10, q, dq)


def test_watchdog_preprocessed_golden():
    lines = programs.preprocess_file(FIRMWARE / "watchdog.pmc", programs.watchdog_defines(
        plc=2, heartbeat_var=1500, echo_var=1501, timeout_ms=25))
    assert "\n".join(x.text for x in lines) + "\n" == (GOLDEN / "watchdog_plc2.pmc").read_text()
    assert [b.kind for b in programs.buffers(lines)] == ["PLC"]


def test_every_firmware_file_preprocesses():
    for f in FIRMWARE.glob("*.pmc"):
        assert programs.preprocess_file(f), f


def test_preprocessor(tmp_path):
    (tmp_path / "inc").mkdir()
    (tmp_path / "inc" / "vars.pmc").write_text("#define ECHO P11 ; the echo\nECHO = 0\n")
    main_file = tmp_path / "main.pmc"
    main_file.write_text('#define HB P10\n#include "inc/vars.pmc"\n\n  HB = ECHO + 1 ; x\n'
                         'CMD"#1J+;" ; quoted ; kept\nP1 = 1 + \\\n 2\nHBX = 1\n')
    lines = programs.preprocess_file(main_file, {"HB": "P20"})
    assert [x.text for x in lines] == ["P11 = 0", "P20 = P11 + 1", 'CMD"#1J+;"', "P1 = 1 + 2",
                                       "HBX = 1"]
    assert lines[0].where == f"{tmp_path / 'inc' / 'vars.pmc'}:2"
    assert lines[3].lineno == 6


@pytest.mark.parametrize("text", ["#include \"nope.pmc\"", "#ifdef X", "SAVE", "OPEN PLC 1\n",
                                  "CLOSE", "#define"])
def test_preprocessor_errors(text, tmp_path):
    with pytest.raises(ProgramError):
        programs.buffers(programs.preprocess(text, base_dir=tmp_path))


def test_include_cycle(tmp_path):
    (tmp_path / "a.pmc").write_text('#include "a.pmc"\n')
    with pytest.raises(ProgramError, match="cycle"):
        programs.preprocess_file(tmp_path / "a.pmc")


def test_writebuffer_packets_stay_within_1024_bytes():
    lines = [ProgramLine("X" + "1" * 99, "f", i) for i in range(1, 30)]
    packets = programs.writebuffer_packets(lines)
    assert all(len(data) <= 1024 for data, _ in packets)
    assert sum(len(m) for _, m in packets) == 29
    assert packets[0][0].split(b"\0")[0] == lines[0].text.encode()


def test_listing_comparison_is_lenient_on_whitespace_case_and_return():
    block = programs.buffers(programs.preprocess("OPEN PLC 1 CLEAR\nif (p1 = 0)\nENDIF\nCLOSE"))[0]
    assert programs.listing_mismatch(block, ["IF(P1=0)", "ENDIF", "RETURN"]) is None
    assert programs.listing_mismatch(block, ["IF(P1=0)ENDIF"]) is None
    assert "<text>:2" in programs.listing_mismatch(block, ["IF(P1=1)", "ENDIF"])


def test_download_command(tcp_peer, mini, tmp_path, capsys):
    assert main(["download", str(FIRMWARE / "watchdog.pmc"),
                 "--url", f"tcp://127.0.0.1:{tcp_peer.port}"]) == 0
    out = capsys.readouterr().out
    assert "PLC 1 (verified)" in out
    assert mini.buffers[("PLC", 1)][0] == "IF(P1004=0)"


def test_download_command_reports_the_failing_line(tcp_peer, tmp_path, capsys):
    f = tmp_path / "bad.pmc"
    f.write_text("OPEN PLC 5 CLEAR\nP1 = 1\nBAD\nCLOSE\n")
    assert main(["download", str(f), "--url", f"tcp://127.0.0.1:{tcp_peer.port}"]) == 1
    assert f"{f}:3: ERR003" in capsys.readouterr().err


def test_download_command_bad_file_is_usage(tmp_path, capsys):
    assert main(["download", str(tmp_path / "none.pmc"), "--url", "tcp://127.0.0.1:1"]) == 2
    assert "cannot read" in capsys.readouterr().err


def test_term_command(udp_peer, mini, capsys):
    url = f"udp://127.0.0.1:{udp_peer.port}"
    assert main(["term", "--url", url, "P7=3", "P7 #2P", "VER"]) == 0
    assert [x.strip() for x in capsys.readouterr().out.splitlines()] == ["3", "2000.5", "1.947"]
    assert main(["term", "--url", url, "SAVE", "#1K;", "P7"]) == 2
    captured = capsys.readouterr()
    assert captured.out.splitlines() == ["3"]
    assert captured.err.count("not sent") == 2
    assert "SAVE" not in mini.lines_seen and "#1K;" not in mini.lines_seen


def test_term_bad_url_and_unreachable(capsys):
    assert main(["term", "--url", "ftp://x", "VER"]) == 2
    assert main(["term", "--url", "tcp://127.0.0.1:1", "VER"]) == 1
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 2 and "Traceback" not in "".join(err)
