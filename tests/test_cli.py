"""The dispatcher: help, unknown commands, and a reader that goes away early."""

import subprocess
import sys

from umac_ctrl.cli import COMMANDS

CLI = [sys.executable, "-m", "umac_ctrl.cli"]


def test_help_lists_every_command():
    out = subprocess.run([*CLI, "--help"], capture_output=True, text=True, check=True).stdout
    for name in COMMANDS:
        assert name in out


def test_unknown_command_is_a_usage_error():
    result = subprocess.run([*CLI, "frobnicate"], capture_output=True, text=True)
    assert result.returncode == 2
    assert "invalid choice" in result.stderr and "Traceback" not in result.stderr


def test_reader_closing_the_pipe_early_is_not_a_traceback():
    # `bounds` prints a long table; the reader closes its end before reading any of it.
    proc = subprocess.Popen([*CLI, "bounds", "--controller", "ftstsmc"],
                            stdout=subprocess.PIPE, stderr=subprocess.PIPE)
    proc.stdout.close()
    _, err = proc.communicate(timeout=60)
    proc.stderr.close()
    assert b"Traceback" not in err
    assert proc.returncode == 0
