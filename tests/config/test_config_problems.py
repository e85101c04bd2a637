"""One rule per case: a bad config produces exactly the expected problem line(s)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest
from config_helpers import DELETE, edit, emulator_data, problems_of, prototype_data, write

# (edits to the valid emulator config, the one expected line after "FILE: ")
EMULATOR_CASES = {
    "wrong type": (
        {"controller.iftstsmc.k1": "abc"},
        "controller.iftstsmc.k1: expected a positive number, got 'abc'"),
    "bool is not a number": (
        {"loop.rate_hz": True}, "loop.rate_hz: expected a number in (0, 10000], got true"),
    "float is not an integer": (
        {"plant.drives.dac_bits": 3.5},
        "plant.drives.dac_bits: expected an integer in 2..32 (a signed DAC needs a sign bit), "
        "got 3.5"),
    "string is not a flag": (
        {"logging.enabled": "yes please"},
        "logging.enabled: expected true or false, got 'yes please'"),
    "not finite": (
        {"machine.geometry.link1": float("nan")},
        "machine.geometry.link1: expected a positive number, got nan"),
    "out of range": (
        {"loop.realtime.priority": 100},
        "loop.realtime.priority: expected an integer in 1..99 (SCHED_FIFO priority), got 100"),
    "alpha in (0, 1)": (
        {"controller.iftstsmc.alpha": 1.5},
        "controller.iftstsmc.alpha: expected a number in (0, 1) (docs/CONTROL.md: 0 < alpha < 1), "
        "got 1.5"),
    "ftstsmc beta > 1": (
        {"controller.ftstsmc.beta": 1.0},
        "controller.ftstsmc.beta: expected a number > 1 (docs/CONTROL.md: beta > 1 for fixed-time "
        "sliding), got 1.0"),
    "iftstsmc beta > 1": (
        {"controller.iftstsmc.beta": 1.0},
        "controller.iftstsmc.beta: expected a number > 1 (docs/CONTROL.md: beta > 1 for fixed-time "
        "sliding), got 1.0"),
    "ftsmc gamma in (0, 1)": (
        {"controller.ftsmc.gamma": 0.0},
        "controller.ftsmc.gamma: expected a number in (0, 1) (docs/CONTROL.md: 0 < gamma < 1), got "
        "0.0"),
    "gain per joint": (
        {"controller.pd.kp": [1.0, 2.0, -3.0]},
        "controller.pd.kp[2]: expected a positive number, got -3.0"),
    "rho non-negative": (
        {"controller.ftstsmc.rho": -0.1},
        "controller.ftstsmc.rho: expected a non-negative number, got -0.1"),
    "missing required key": (
        {"machine.joints[0].motor": DELETE},
        "machine.joints[0].motor: missing required key, expected an integer in 1..32 "
        "(a Turbo PMAC motor number)"),
    "missing required section": (
        {"safety": DELETE},
        "safety: missing required key, expected a mapping with keys following_error_limit, "
        "max_initial_error, max_comm_failures, heartbeat_var, heartbeat_echo_var, "
        "heartbeat_echo_max_lag, watchdog_timeout_ms, watchdog_plc, download_watchdog"),
    "plant required for the emulator": (
        {"plant": DELETE},
        "plant: missing required key for target emulator, expected a mapping with keys seed, "
        "uncertainty_scale, coupling, friction, disturbance, bath, model_error, drives, "
        "encoders, servo_hz, command_latency_us, command_jitter_us, asymmetry"),
    "section not a mapping": (
        {"loop": [1, 2]},
        "loop: expected a mapping with keys rate_hz, spin_us, realtime, got a list of 2 items"),
    "unknown key with a near miss": (
        {"controller.iftstsmc.gama": 1.0},
        "controller.iftstsmc.gama: unknown key (did you mean 'gamma'?)"),
    "unknown key far from any": (
        {"transport.zzz": 1},
        "transport.zzz: unknown key, expected one of url, target, timeout_ms, retries"),
    "non-string key": (
        {"logging.7": 1},
        "logging.7: unknown key, expected one of enabled, dir, queue_size, flush_interval_s, "
        "chunk_size, live"),
    "url without port": (
        {"transport.url": "tcp://pmac"}, "transport.url: expected tcp://host:port, got 'tcp://pmac'"),
    "url port out of range": (
        {"transport.url": "udp://127.0.0.1:70000"},
        "transport.url: expected udp://host:port with a port in 0..65535, "
        "got 'udp://127.0.0.1:70000'"),
    "url bad host": (
        {"transport.url": "tcp://a b:1025"},
        "transport.url: expected tcp://host:port, got 'tcp://a b:1025'"),
    "url unknown scheme": (
        {"transport.url": "http://127.0.0.1:80"},
        "transport.url: expected tcp://host:port, udp://host:port, serial:///dev/ttyX?baud=N or "
        "sim://, got 'http://127.0.0.1:80'"),
    "url bad baud": (
        {"transport.url": "serial:///dev/ttyS0?baud=12345"},
        "transport.url: expected a baud rate the PMAC supports (I54: 9600, 19200, 38400, 57600, "
        "115200, …), got 'serial:///dev/ttyS0?baud=12345'"),
    "url serial option": (
        {"transport.url": "serial:///dev/ttyS0?parity=N"},
        "transport.url: expected serial:///dev/ttyX?baud=N (baud is the only option), "
        "got 'serial:///dev/ttyS0?parity=N'"),
    "url serial relative device": (
        {"transport.url": "serial://ttyS0?baud=9600"},
        "transport.url: expected serial:///dev/ttyX?baud=N (an absolute device path), "
        "got 'serial://ttyS0?baud=9600'"),
    "url sim with a host": (
        {"transport.url": "sim://x"}, "transport.url: expected sim:// with nothing after it, got 'sim://x'"),
    "duplicate motor": (
        {"machine.joints[3].motor": 1},
        "machine.joints[3].motor: expected a unique motor, got 1 "
        "(already used by machine.joints[0])"),
    "duplicate name": (
        {"machine.joints[5].name": "left_wheel"},
        "machine.joints[5].name: expected a unique name, got 'left_wheel' "
        "(already used by machine.joints[2])"),
    "bad joint name": (
        {"machine.joints[0].name": "left slider"},
        "machine.joints[0].name: expected a name of letters, digits and '_' (at most 64, not "
        "starting with a digit), got 'left slider'"),
    "per-joint list of wrong length": (
        {"safety.following_error_limit": [0.1, 0.1, 0.1, 0.1]},
        "safety.following_error_limit: expected a positive number, or a list of 3 (one per joint "
        "of a side, for both sides) or 6 (one per joint), got a list of 4 items"),
    "per-joint list item": (
        {"trajectory.convergence_threshold": [1e-3, 0, 1e-3]},
        "trajectory.convergence_threshold[1]: expected a positive number, got 0"),
    "limits min < max": (
        {"machine.joints[1].limits": [0.5, 0.1]},
        "machine.joints[1].limits: expected [min, max] with min < max, got [0.5, 0.1]"),
    "limits not a pair": (
        {"machine.joints[1].limits": [0.5]},
        "machine.joints[1].limits: expected a list [min, max] with min < max, "
        "got a list of 1 item"),
    "enum kind": (
        {"machine.joints[0].kind": "slidr"},
        "machine.joints[0].kind: expected one of slider, wheel, got 'slidr' "
        "(did you mean 'slider'?)"),
    "enum controller": (
        {"controller.name": "iftstmc"},
        "controller.name: expected one of ftsmc, ftstsmc1, ftstsmc, iftstsmc, pd, got 'iftstmc' "
        "(did you mean 'iftstsmc'?)"),
    "enum w_law": (
        {"controller.ftstsmc.w_law": 2},
        "controller.ftstsmc.w_law: expected one of paper, uniform, got 2"),
    "enum adapt": (
        {"controller.iftstsmc.adapt": "gradiant"},
        "controller.iftstsmc.adapt: expected one of gradient, paper, got 'gradiant' "
        "(did you mean 'gradient'?)"),
    "enum trajectory kind": (
        {"trajectory.kind": "spline"},
        "trajectory.kind: expected one of electrocoating, csv, got 'spline'"),
    "enum target": (
        {"transport.target": "pmac"},
        "transport.target: expected one of emulator, umac, got 'pmac' (did you mean 'umac'?)"),
    "csv needs a path": (
        {"trajectory.kind": "csv"},
        "trajectory.csv_path: expected a CSV file path for kind csv, got null"),
    "spin inside the period": (
        {"loop.rate_hz": 5000.0, "loop.spin_us": 200},
        "loop.spin_us: expected less than the loop period (200 us), got 200"),
    "echo var differs": (
        {"safety.heartbeat_echo_var": 1000},
        "safety.heartbeat_echo_var: expected a P-variable other than heartbeat_var, got 1000"),
    "initial error within the start-up limit": (
        {"trajectory.initial_error": [0.005, 0.005, 0.5]},
        # A list of one side applies to both, so both sides are out of bounds.
        "trajectory.initial_error[2]: expected |e0| <= safety.max_initial_error (0.1), got 0.5\n"
        "trajectory.initial_error[5]: expected |e0| <= safety.max_initial_error (0.1), got 0.5"),
    "electrocoating needs its joints": (
        {"machine.joints[2].kind": "slider"},
        "trajectory.kind: expected csv unless machine.joints are "
        "slider/slider/wheel/slider/slider/wheel (the electro-coating cycle's), "
        "got electrocoating"),
    "w0 rows": (
        {"controller.iftstsmc.w0": [[0.0] * 5] * 5},
        "controller.iftstsmc.w0: expected 6 rows (one per joint), got 5"),
    "w0 columns follow centres": (
        {"controller.iftstsmc.centres": [[0, 0], [1, 1]],
         "controller.iftstsmc.w0": [[0.0, 0.0]] * 5 + [[0.0, 0.0, 0.0]]},
        "controller.iftstsmc.w0[5]: expected 2 weights (one per RBF centre), got 3"),
    "centre shape": (
        {"controller.iftstsmc.centres": [[0, 0], [1]]},
        "controller.iftstsmc.centres[1]: expected a centre [z_q, z_v] of 2 numbers, "
        "got a list of 1 item"),
    "one frequency per amplitude": (
        {"plant.disturbance.slider_freq": [2.0]},
        "plant.disturbance.slider_freq: expected 2 frequencies (one per slider_amp), got 1"),
    "relative model error above -1": (
        {"plant.model_error.load": -1.0},
        "plant.model_error.load: expected a number > -1 (a relative error; the true value must "
        "stay positive), got -1.0"),
    "flush at least every second": (
        {"logging.flush_interval_s": 2.0},
        "logging.flush_interval_s: expected a number in (0, 1] (a crash may lose at most one "
        "second), got 2.0"),
}


@pytest.mark.parametrize("case", EMULATOR_CASES, ids=str)
def test_each_rule_gives_exactly_its_line(tmp_path, case):
    edits, expected = EMULATOR_CASES[case]
    data = emulator_data()
    for dotted, value in edits.items():
        edit(data, dotted, value)
    path = write(tmp_path, data)
    assert problems_of(path) == [f"{path}: {line}" for line in expected.split("\n")]


PROTOTYPE_CASES = {
    "sim is not a umac": (
        {"transport.url": "sim://"},
        "transport.url: expected a tcp, udp or serial URL for target umac, got 'sim://'"),
    "port 0 is not a umac": (
        {"transport.url": "tcp://10.0.0.5:0"},
        "transport.url: expected a real port for target umac (0 means 'the emulator's'), "
        "got 'tcp://10.0.0.5:0'"),
}


@pytest.mark.parametrize("case", PROTOTYPE_CASES, ids=str)
def test_umac_target_rules(tmp_path, case):
    edits, expected = PROTOTYPE_CASES[case]
    data = prototype_data()
    for dotted, value in edits.items():
        edit(data, dotted, value)
    path = write(tmp_path, data)
    assert problems_of(path) == [f"{path}: {expected}"]


def _mapping_paths(node, path=""):
    """Every mapping in the document, as a dotted path ("" is the top level)."""
    if isinstance(node, dict):
        yield path
        for key, value in node.items():
            yield from _mapping_paths(value, f"{path}.{key}" if path else key)
    elif isinstance(node, list):
        for i, value in enumerate(node):
            yield from _mapping_paths(value, f"{path}[{i}]")


@pytest.mark.parametrize("where", list(_mapping_paths(emulator_data())))
def test_unknown_key_is_rejected_at_every_level(tmp_path, where):
    data = emulator_data()
    edit(data, f"{where}.no_such_key" if where else "no_such_key", 1)
    path = write(tmp_path, data)
    [line] = problems_of(path)
    key = f"{where}.no_such_key" if where else "no_such_key"
    assert line.startswith(f"{path}: {key}: unknown key, expected one of ")


def test_every_problem_is_reported_not_just_the_first(tmp_path):
    data = emulator_data()
    edit(data, "controller.iftstsmc.k1", "abc")
    edit(data, "machine.joints[1].limits", [0.5, 0.1])
    edit(data, "machine.joints[2].motor", 1)
    edit(data, "transport.url", "tcp://host")
    edit(data, "plant.bath.slamm", 1.0)
    path = write(tmp_path, data)
    assert problems_of(path) == [
        f"{path}: machine.joints[1].limits: expected [min, max] with min < max, got [0.5, 0.1]",
        f"{path}: machine.joints[2].motor: expected a unique motor, got 1 "
        "(already used by machine.joints[0])",
        f"{path}: controller.iftstsmc.k1: expected a positive number, got 'abc'",
        f"{path}: transport.url: expected tcp://host:port, got 'tcp://host'",
        f"{path}: plant.bath.slamm: unknown key (did you mean 'slam'?)",
    ]


def test_csv_path_must_exist(tmp_path):
    data = emulator_data()
    edit(data, "trajectory.kind", "csv")
    edit(data, "trajectory.csv_path", "nope.csv")
    path = write(tmp_path, data)
    assert problems_of(path) == [
        f"{path}: trajectory.csv_path: expected an existing CSV file, got 'nope.csv' "
        f"({tmp_path / 'nope.csv'} not found)"]


# ------------------------------------------------------------------ file-level problems

FILE_CASES = {
    "python object tag": (
        "machine: !!python/object/apply:os.system ['echo owned']\n",
        "line 1: expected plain YAML, got tag !!python/object/apply:os.system "
        "(tags that construct objects are refused)"),
    "custom tag": (
        "machine:\n  joints: !include joints.yaml\n",
        "line 2: expected plain YAML, got tag !include (tags that construct objects are refused)"),
    "syntax error": (
        "machine:\n  joints: [1, 2\nloop:\n  rate_hz: 1\n",
        "line 3: invalid YAML: while parsing a flow sequence, expected ',' or ']', but got ':' "
        "(column 5)"),
    "bad indentation": (
        "loop:\n  rate_hz: 1\n    spin_us: 3\n",
        "line 3: invalid YAML: mapping values are not allowed here (column 12)"),
    "duplicate key": (
        "loop:\n  rate_hz: 1\n  rate_hz: 2\n", "line 3: duplicate key 'rate_hz' (first at line 2)"),
    "two documents": (
        "a: 1\n---\nb: 2\n",
        "line 2: invalid YAML: expected a single document in the stream, but found another "
        "document (column 1)"),
    "control character": (
        "a: 1\x00\n", "position 4: expected printable text, got character #x0000"),
    "nested too deeply": ("[" * 5000 + "]" * 5000,
                          "expected a YAML document, got one nested too deeply"),
    "empty file": (
        "",
        "expected a mapping of sections (machine, controller, trajectory, loop, transport, safety, "
        "logging, plant), got an empty document"),
    "only comments": (
        "# nothing here\n",
        "expected a mapping of sections (machine, controller, trajectory, loop, transport, safety, "
        "logging, plant), got an empty document"),
    "top level not a mapping": (
        "- machine\n- loop\n",
        "expected a mapping with keys machine, controller, trajectory, loop, transport, safety, "
        "logging, plant, got a list of 2 items"),
    "top level scalar": (
        "just text\n",
        "expected a mapping with keys machine, controller, trajectory, loop, transport, safety, "
        "logging, plant, got 'just text'"),
}


@pytest.mark.parametrize("case", FILE_CASES, ids=str)
def test_file_level_problem_is_one_line(tmp_path, case):
    text, expected = FILE_CASES[case]
    path = tmp_path / "cfg.yaml"
    path.write_text(text, encoding="utf-8")
    assert problems_of(path) == [f"{path}: {expected}"]


def test_missing_file(tmp_path):
    path = tmp_path / "absent.yaml"
    assert problems_of(path) == [f"{path}: expected a config file, got no such file"]


def test_directory_instead_of_file(tmp_path):
    assert problems_of(tmp_path) == [f"{tmp_path}: expected a config file, got a directory"]


def test_not_utf8(tmp_path):
    path = tmp_path / "latin1.yaml"
    path.write_bytes(b"name: caf\xe9\n")
    assert problems_of(path) == [
        f"{path}: expected UTF-8 text, got an undecodable byte at offset 9"]


@pytest.mark.skipif(os.geteuid() == 0, reason="root reads any file")
def test_unreadable_file(tmp_path):
    path = write(tmp_path, emulator_data())
    path.chmod(0)
    assert problems_of(path) == [f"{path}: expected a readable file, got permission denied"]


def test_path_is_reported_as_given(tmp_path, monkeypatch):
    monkeypatch.chdir(tmp_path)
    write(tmp_path, {"loop": 1}, name="rel.yaml")
    lines = problems_of(Path("rel.yaml"))
    assert lines and all(line.startswith("rel.yaml: ") for line in lines)
