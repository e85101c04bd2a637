"""The shipped configs load into the agreed attribute paths; the API others use."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from config_helpers import DELETE, EMULATOR, PROTOTYPE, edit, emulator_data, prototype_data, write

from umac_ctrl.config import (
    CONTROLLERS,
    Endpoint,
    config_from_text,
    controller_kwargs,
    default_config_path,
    load_config,
    override,
)
from umac_ctrl.errors import ConfigError, UsageError


def test_emulator_config_loads_with_key_paths_as_attributes():
    cfg = load_config(EMULATOR)
    assert cfg.source == EMULATOR
    assert cfg.text == EMULATOR.read_text(encoding="utf-8")
    assert cfg.n_joints == 6
    assert [j.name for j in cfg.machine.joints][:3] == ["left_slider_1", "left_slider_2",
                                                        "left_wheel"]
    wheel = cfg.machine.joints[2]
    assert (wheel.kind, wheel.motor, wheel.limits, wheel.max_velocity) == ("wheel", 3,
                                                                           (-1.0, 20.0), 6.0)
    assert cfg.machine.geometry.link1 == 0.495
    assert cfg.machine.masses.load == 25.0
    assert cfg.controller.name == "iftstsmc"
    assert cfg.controller.iftstsmc.k4 == 229.54
    assert cfg.controller.iftstsmc.centres is None
    assert cfg.loop.rate_hz == 1000.0
    assert cfg.loop.realtime.sched_fifo is False
    assert cfg.transport.url == "udp://127.0.0.1:0"
    assert cfg.transport.endpoint == Endpoint("udp", host="127.0.0.1", port=0)
    assert cfg.plant.coupling.k_lin == 5.0e4
    assert cfg.plant.friction.slider_viscous == 80.0
    assert cfg.plant.disturbance.slider_amp == (10.0, 5.0)
    assert cfg.plant.bath.slam == 150.0
    assert cfg.plant.model_error.load == 0.05
    assert cfg.plant.drives.dac_bits == 16
    assert cfg.plant.encoders.bits == 22


def test_per_joint_lists_of_one_side_expand_to_both_sides():
    cfg = load_config(EMULATOR)
    assert cfg.trajectory.initial_error == (0.005, 0.005, 0.02) * 2
    assert cfg.trajectory.convergence_threshold == (1.0e-3, 1.0e-3, 5.0e-3) * 2
    assert cfg.safety.following_error_limit == (0.02, 0.02, 0.2) * 2
    assert cfg.safety.max_initial_error == (0.02, 0.02, 0.1) * 2


def test_prototype_config_targets_the_umac_without_a_plant():
    cfg = load_config(PROTOTYPE)
    assert cfg.transport.target == "umac"
    assert cfg.transport.endpoint == Endpoint("udp", host="192.168.0.200", port=1025)
    assert cfg.plant is None
    assert cfg.loop.rate_hz == 500.0
    rt = cfg.loop.realtime
    assert (rt.sched_fifo, rt.gc_freeze, rt.mlockall) == (True, True, True)
    assert cfg.trajectory.initial_error == (0.0,) * 6


def test_default_config_path_is_the_packaged_emulator_config():
    path = default_config_path()
    assert path.read_bytes() == EMULATOR.read_bytes()
    assert load_config(path).machine == load_config(EMULATOR).machine


def test_config_is_frozen():
    cfg = load_config(EMULATOR)
    with pytest.raises(dataclasses.FrozenInstanceError):
        cfg.loop.rate_hz = 10.0  # type: ignore[misc]


def test_omitted_optional_keys_take_their_defaults(tmp_path):
    data = emulator_data()
    for dotted in ("loop.spin_us", "loop.realtime", "transport.timeout_ms", "safety.heartbeat_var",
                   "logging", "trajectory.t_ss", "controller.pd", "plant.command_latency_us"):
        edit(data, dotted, DELETE)
    data["logging"] = {}
    cfg = load_config(write(tmp_path, data))
    assert cfg.loop.spin_us == 200
    assert cfg.loop.realtime.priority == 80
    assert cfg.transport.timeout_ms == 20.0
    assert cfg.safety.heartbeat_var == 1000
    assert cfg.logging.queue_size == 8192
    assert cfg.trajectory.t_ss == 3.0
    assert cfg.controller.pd.kp is None
    assert cfg.plant.command_latency_us == 0.0


def test_exponent_without_a_dot_is_a_number():
    text = EMULATOR.read_text(encoding="utf-8").replace("eps: 1.0e-4}", "eps: 1e-4}", 1)
    assert "eps: 1e-4" in text
    assert config_from_text(text, "x.yaml").controller.ftsmc.eps == 1e-4


def test_controller_kwargs_fill_rbf_scaling_from_the_joints():
    cfg = load_config(EMULATOR)
    kwargs = controller_kwargs(cfg)
    assert kwargs["k1"] == 3.0 and kwargs["w_law"] == "paper" and kwargs["use_bias"] is True
    assert "centres" not in kwargs and "w0" not in kwargs
    np.testing.assert_allclose(kwargs["q_center"], [0.36, 0.36, 9.5] * 2)
    np.testing.assert_allclose(kwargs["q_span"], [0.21, 0.21, 10.5] * 2)
    np.testing.assert_allclose(kwargs["v_span"], [0.3, 0.3, 6.0] * 2)


def test_controller_kwargs_turn_lists_into_arrays_and_keep_given_scaling(tmp_path):
    data = emulator_data()
    edit(data, "controller.iftstsmc.k1", [1.0, 2.0, 3.0])
    edit(data, "controller.iftstsmc.q_span", [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    edit(data, "controller.iftstsmc.centres", [[0, 0], [1, 1]])
    edit(data, "controller.iftstsmc.w0", [[0.5, 0.25]] * 6)
    kwargs = controller_kwargs(load_config(write(tmp_path, data)))
    assert isinstance(kwargs["k1"], np.ndarray)
    np.testing.assert_array_equal(kwargs["k1"], [1.0, 2.0, 3.0, 1.0, 2.0, 3.0])
    np.testing.assert_array_equal(kwargs["q_span"], [1.0, 2.0, 3.0, 4.0, 5.0, 6.0])
    assert kwargs["centres"].shape == (2, 2)
    assert kwargs["w0"].shape == (6, 2)


@pytest.mark.parametrize("name", CONTROLLERS)
def test_controller_kwargs_of_every_law_are_its_configured_gains(name):
    cfg = load_config(EMULATOR)
    kwargs = controller_kwargs(cfg, name)
    gains = getattr(cfg.controller, name)
    for key, value in kwargs.items():
        if key not in ("q_center", "q_span", "v_span"):
            assert value == getattr(gains, key)


def test_controller_kwargs_of_an_unknown_law_is_a_usage_error():
    with pytest.raises(UsageError, match="unknown controller 'lqr'"):
        controller_kwargs(load_config(EMULATOR), "lqr")


def test_override_returns_a_validated_copy():
    cfg = load_config(EMULATOR)
    changed = override(cfg, "plant.uncertainty_scale", np.float64(10.0))
    assert changed.plant.uncertainty_scale == 10.0
    assert cfg.plant.uncertainty_scale == 1.0
    assert changed.source == cfg.source
    assert changed.text.startswith("# override: plant.uncertainty_scale = ")
    twice = override(changed, "machine.joints[2].motor", 9)
    assert twice.machine.joints[2].motor == 9 and twice.plant.uncertainty_scale == 10.0
    assert twice.text.count("# override:") == 2
    # The effective text reloads to the same configuration.
    assert config_from_text(twice.text, str(EMULATOR)) == twice


def test_override_can_add_an_omitted_key_and_section():
    cfg = load_config(PROTOTYPE)
    assert override(cfg, "loop.realtime.cpu", 1).loop.realtime.cpu == 1
    assert cfg.loop.realtime.cpu == "auto"
    assert override(cfg, "loop.realtime.cpu", None).loop.realtime.cpu is None
    with pytest.raises(ConfigError) as info:
        override(cfg, "plant.seed", 3)
    assert info.value.problems[0].startswith(f"{PROTOTYPE}: plant.uncertainty_scale: missing")


@pytest.mark.parametrize(
    ("dotted", "value", "line"),
    [
        ("plant.uncertainty_scale", -1.0,
         "plant.uncertainty_scale: expected a non-negative number, got -1.0"),
        ("loop.rate_hz", math.inf, "loop.rate_hz: expected a number in (0, 10000], got inf"),
        ("plant.seeed", 1, "plant.seeed: unknown key (did you mean 'seed'?)"),
        ("machine.joints[7].motor", 1,
         "machine.joints: expected a list with an item [7], got a list of 6"),
        ("loop.rate_hz.x", 1, "loop.rate_hz: expected a mapping, got 1000.0"),
        ("loop..rate", 1, "expected a key path like plant.uncertainty_scale or "
         "machine.joints[2].motor, got 'loop..rate'"),
        ("loop.rate_hz", object(), "loop.rate_hz: expected a YAML value, got object"),
        ("loop.realtime.cpu", "atuo", "loop.realtime.cpu: expected auto, null or an integer in "
         "0..1023, got 'atuo'"),
        ("loop.realtime.cpu", -1, "loop.realtime.cpu: expected auto, null or an integer in "
         "0..1023, got -1"),
    ],
)
def test_bad_override_is_one_config_error_line(dotted, value, line):
    with pytest.raises(ConfigError) as info:
        override(load_config(EMULATOR), dotted, value)
    assert info.value.problems == [f"{EMULATOR}: {line}"]


def test_csv_path_is_relative_to_the_config_file(tmp_path):
    (tmp_path / "traj").mkdir()
    (tmp_path / "traj" / "cycle.csv").write_text("t,q1\n0,0\n", encoding="utf-8")
    data = emulator_data()
    edit(data, "trajectory.kind", "csv")
    edit(data, "trajectory.csv_path", "traj/cycle.csv")
    cfg = load_config(write(tmp_path, data))
    assert cfg.trajectory.csv_path == tmp_path / "traj" / "cycle.csv"


def test_serial_url_parses_device_and_baud(tmp_path):
    data = prototype_data()
    edit(data, "transport.url", "serial:///dev/ttyS0?baud=115200")
    assert load_config(write(tmp_path, data)).transport.endpoint == Endpoint(
        "serial", device="/dev/ttyS0", baud=115200)
    edit(data, "transport.url", "serial:///dev/ttyUSB1")
    assert load_config(write(tmp_path, data)).transport.endpoint.baud == 38400
