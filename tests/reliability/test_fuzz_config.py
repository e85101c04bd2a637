"""Fuzzing config files: every broken file gives ConfigError with one line per problem (never a
traceback, in-process or through the real CLI), and loading a config never executes anything.

Structural mutations of the parsed document are covered by tests/config; here the file itself
is mutated byte by byte, and the CLI is run as a child process.
"""

from __future__ import annotations

import random
from pathlib import Path

import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st
from reliability_helpers import EMULATOR_CONFIG, run_cli

from umac_ctrl.config import Config, config_from_text, load_config
from umac_ctrl.errors import ConfigError

VALID = EMULATOR_CONFIG.read_bytes()
# Bytes YAML gives meaning to, weighted up so that mutations break structure, not only values.
YAML_BYTES = b":-[]{},#&*!|>'\"%@` \n\t0123456789.eE"
mutation = st.tuples(st.integers(0, len(VALID)), st.integers(0, 40),
                     st.lists(st.sampled_from(YAML_BYTES) | st.integers(0, 255), max_size=8))


def mutate(data: bytes, edits: list[tuple[int, int, list[int]]]) -> bytes:
    """Replace ``cut`` bytes at ``at`` with ``new`` for each edit."""
    out = bytearray(data)
    for at, cut, new in edits:
        at %= len(out) + 1
        out[at:at + cut] = bytes(new)
    return bytes(out)


def assert_clean_outcome(path: Path) -> Config | None:
    """The config, or None after checking that every problem line names the file."""
    try:
        return load_config(path)
    except ConfigError as exc:
        assert exc.problems
        for line in exc.problems:
            assert line.startswith(f"{path}: "), line
            assert "\n" not in line and "\r" not in line, line
        return None


def _check_mutations(tmp_path_factory, edits) -> None:
    path = tmp_path_factory.mktemp("fuzz") / "cfg.yaml"
    path.write_bytes(mutate(VALID, edits))
    assert_clean_outcome(path)


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(mutation, min_size=1, max_size=5))
def test_byte_mutations_of_the_emulator_config(tmp_path_factory, edits):
    _check_mutations(tmp_path_factory, edits)


@pytest.mark.slow
@settings(max_examples=5000, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(st.lists(mutation, min_size=1, max_size=12))
def test_byte_mutations_of_the_emulator_config_long(tmp_path_factory, edits):
    _check_mutations(tmp_path_factory, edits)


def test_alias_bomb_is_cheap_and_reported(tmp_path):
    # Ten levels of ten aliases each would be 10^8 numbers if anything expanded them.
    levels = ["c0: &c0 [1, 1, 1, 1, 1, 1, 1, 1, 1, 1]"]
    levels += [f"c{i}: &c{i} [" + ", ".join([f"*c{i - 1}"] * 10) + "]" for i in range(1, 10)]
    text = "\n".join(levels) + "\n" + VALID.decode().replace("    w0: null", "    w0: *c9")
    path = tmp_path / "bomb.yaml"
    path.write_text(text)
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert any("w0" in line for line in info.value.problems)
    assert all(len(line) < 300 for line in info.value.problems)


# ---------------------------------------------------------------------------------------------
# Through the CLI: a few child processes, each a different kind of breakage.

CLI_CASES = 6


def _cli_inputs() -> list[bytes]:
    """Seeded: three hand-picked breakages, then random mutations that the loader refuses."""
    rng = random.Random(20240601)
    out = [b"\xff\xfe not utf-8", b"machine: [unclosed", b"- a list\n- not a mapping\n"]
    while len(out) < CLI_CASES:
        edits = [(rng.randrange(len(VALID)), rng.randrange(20),
                  [rng.choice(YAML_BYTES) for _ in range(rng.randrange(6))]) for _ in range(3)]
        candidate = mutate(VALID, edits)
        try:
            config_from_text(candidate.decode("utf-8", "replace"), "probe")
        except ConfigError:
            out.append(candidate)
    return out


@pytest.mark.parametrize("case", range(CLI_CASES))
def test_cli_check_config_reports_problems_in_one_line_each(tmp_path, case):
    path = tmp_path / f"broken{case}.yaml"
    path.write_bytes(_cli_inputs()[case])
    proc = run_cli("check-config", str(path))
    assert proc.returncode == 2, proc
    assert "Traceback" not in proc.stderr and proc.stdout == ""
    lines = proc.stderr.splitlines()
    assert lines and all(line.startswith(f"{path}: ") for line in lines), proc.stderr


def test_cli_dry_run_with_a_broken_config_exits_2_before_starting_anything(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_bytes(VALID.replace(b"rate_hz: 1000.0", b"rate_hz: fast"))
    proc = run_cli("dry-run", "--config", str(path), "--json")
    assert proc.returncode == 2 and proc.stdout == ""
    assert proc.stderr == f"{path}: loop.rate_hz: expected a number in (0, 10000], got 'fast'\n"


# ---------------------------------------------------------------------------------------------
# Loading never executes anything: Python tags must be refused, and the side effect the
# document asks for must not happen.

PAYLOADS = [
    '!!python/object/apply:os.system ["touch {marker}"]',
    '!!python/object/apply:subprocess.call [["touch", "{marker}"]]',
    '!!python/object/new:subprocess.Popen [["touch", "{marker}"]]',
    '!!python/object/apply:builtins.exec ["open(\'{marker}\', \'w\').close()"]',
]
PLACES = [
    ("top level", lambda text, p: p + "\n"),
    ("a joint name", lambda text, p: text.replace("{name: left_slider_1,", f"{{name: {p},", 1)),
    ("a gain", lambda text, p: text.replace("k1: 3.00", f"k1: {p}", 1)),
    ("the log dir", lambda text, p: text.replace("dir: runs", f"dir: {p}", 1)),
]


@pytest.mark.parametrize("payload", PAYLOADS)
@pytest.mark.parametrize(("where", "place"), PLACES, ids=[w for w, _ in PLACES])
def test_python_tags_never_run_in_process(tmp_path, payload, where, place):
    marker = tmp_path / "PWNED"
    path = tmp_path / "evil.yaml"
    path.write_text(place(VALID.decode(), payload.format(marker=marker)))
    with pytest.raises(ConfigError) as info:
        load_config(path)
    assert all(line.startswith(f"{path}: ") for line in info.value.problems)
    assert not marker.exists(), f"loading a config in {where} executed code"


@pytest.mark.parametrize("command", [["check-config"], ["dry-run", "--config"],
                                     ["simulate", "--duration", "0.01", "--config"]])
def test_python_tags_never_run_through_the_cli(tmp_path, command):
    marker = tmp_path / "PWNED"
    path = tmp_path / "evil.yaml"
    path.write_text(PLACES[1][1](VALID.decode(), PAYLOADS[0].format(marker=marker)))
    proc = run_cli(*command, str(path))
    assert proc.returncode == 2, proc
    assert "Traceback" not in proc.stderr
    assert all(line.startswith(f"{path}: ") for line in proc.stderr.splitlines()), proc.stderr
    assert not marker.exists()
