"""`umac-ctrl check-config` as a user runs it: a real child process, exit codes, one-line errors."""

from __future__ import annotations

import subprocess
import sys

import pytest
from config_helpers import EMULATOR, PROTOTYPE, edit, emulator_data, write


def check_config(*args: str) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "umac_ctrl.cli", "check-config", *args],
                          capture_output=True, text=True, timeout=60)


@pytest.mark.parametrize(
    ("path", "summary"),
    [
        (EMULATOR, "controller iftstsmc, 6 joints, loop 1000 Hz, transport udp://127.0.0.1:0 "
                   "(target emulator), trajectory electrocoating"),
        (PROTOTYPE, "controller iftstsmc, 6 joints, loop 500 Hz, transport "
                    "udp://192.168.0.200:1025 (target umac), trajectory electrocoating"),
    ],
)
def test_valid_config_prints_ok_and_a_summary(path, summary):
    result = check_config(str(path))
    assert result.returncode == 0, result.stderr
    assert result.stdout.splitlines() == [f"ok: {path}", summary]
    assert result.stderr == ""


def test_bad_config_prints_each_problem_and_exits_2(tmp_path):
    data = emulator_data()
    edit(data, "controller.iftstsmc.k1", "abc")
    edit(data, "loop.rate_hz", -5)
    path = write(tmp_path, data)
    result = check_config(str(path))
    assert result.returncode == 2
    assert result.stdout == ""
    assert result.stderr.splitlines() == [
        f"{path}: controller.iftstsmc.k1: expected a positive number, got 'abc'",
        f"{path}: loop.rate_hz: expected a number in (0, 10000], got -5",
    ]


@pytest.mark.parametrize(
    ("name", "content", "line"),
    [
        ("absent.yaml", None, "expected a config file, got no such file"),
        ("tag.yaml", "a: !!python/object/new:os.system [true]\n",
         "line 1: expected plain YAML, got tag !!python/object/new:os.system "
         "(tags that construct objects are refused)"),
        ("syntax.yaml", "a: [1\n", "line 2: invalid YAML: while parsing a flow sequence, "
         "expected ',' or ']', but got '<stream end>' (column 1)"),
        ("empty.yaml", "", "expected a mapping of sections (machine, controller, trajectory, "
         "loop, transport, safety, logging, plant), got an empty document"),
    ],
)
def test_unusable_file_is_one_line_without_traceback(tmp_path, name, content, line):
    path = tmp_path / name
    if content is not None:
        path.write_text(content, encoding="utf-8")
    result = check_config(str(path))
    assert result.returncode == 2
    assert "Traceback" not in result.stderr
    assert result.stderr.splitlines() == [f"{path}: {line}"]


def test_directory_is_one_line_without_traceback(tmp_path):
    result = check_config(str(tmp_path))
    assert result.returncode == 2
    assert result.stderr.splitlines() == [f"{tmp_path}: expected a config file, got a directory"]
