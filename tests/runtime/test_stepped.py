"""The full stack in stepped mode: client, codec and emulator in-process behind sim://.

Deterministic and fast; each abort cause the emulator can provoke in-process is provoked here
and must end with every motor killed in the emulator and the log closed with the reason.
"""

from __future__ import annotations

import math
import os
import signal
import tracemalloc

import numpy as np
import pytest

from hil_sim.emulator import Emulator
from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.logs.reader import read_log
from umac_ctrl.pmac import codec
from umac_ctrl.runtime import service as service_module
from umac_ctrl.runtime.service import TargetMismatch
from umac_ctrl.runtime.stepped import SteppedLink, make_emulator, stepped_run
from umac_ctrl.simulation import simulate_run
from umac_ctrl.trajectory import trajectory_from_config


@pytest.fixture(scope="module")
def cfg():
    return load_config(default_config_path())


# Pushes are applied once the loop has written this heartbeat (0.2 s into the run): the first
# cycle that can see them is AFTER + 1.
AFTER = 200


def _run(cfg, tmp_path, duration, push=None, **kw):
    """A stepped run; ``push(emulator)`` is applied once, after cycle AFTER."""
    link = SteppedLink(make_emulator(cfg), heartbeat_var=cfg.safety.heartbeat_var)
    if push is not None:
        link.at_cycle(AFTER, lambda lk: push(lk.emulator))
    log = tmp_path / "run.mcap"
    result = stepped_run(cfg, link=link, duration=duration, log_path=log, **kw)
    return result, link.emulator, read_log(log)


def _assert_safe_end(result, emu, log):
    assert emu.snapshot()["all_killed"]
    assert log.complete
    assert log.stop_reason == result.stop_reason


# Tolerance of the stepped full stack against `simulate --hardware-model`: both quantise the
# encoders and the DAC and apply outputs on servo ticks, but the loop writes cycle k's outputs
# with the exchange of cycle k+1 (one period later), which simulate does not model. RMSE is
# dominated by the start transient and agrees within 1 % (measured 0.1–0.7 % over 4 s); MASSE,
# a maximum over the steady state where the errors are a tenth of a millimetre, is where the
# extra period shows (measured 0.16 vs 0.08 mm on slider 1): it is held to 0.2 mm / 0.2 mrad.
RMSE_TOL = 0.03
MASSE_ABS_TOL = 2e-4


def test_full_stack_matches_the_in_process_simulation(cfg, tmp_path):
    result, emu, log = _run(cfg, tmp_path, 4.0)
    assert result.completed and result.stop_reason == "completed"
    assert result.exit_code == 0
    assert result.loop["cycles"] == 4000
    assert result.loop["missed"] == 0
    assert result.loop["round_trips_per_cycle"] == 1.0
    assert result.loop["comm_failures"] == 0
    _assert_safe_end(result, emu, log)
    assert log.cycles == 4000
    sim = simulate_run(cfg, duration=4.0, hardware_model=True, seed=cfg.plant.seed)
    for ours, ref in zip(result.joints, sim.metrics, strict=True):
        assert ours["name"] == ref["name"]
        assert ours["rmse"] == pytest.approx(ref["rmse"], rel=RMSE_TOL)
        assert ours["masse"] == pytest.approx(ref["masse"], abs=MASSE_ABS_TOL)


def test_same_seed_is_bit_identical(cfg, tmp_path):
    a, _, log_a = _run(cfg, tmp_path / "a", 0.5)
    b, _, log_b = _run(cfg, tmp_path / "b", 0.5)
    assert np.array_equal(log_a.state["q"], log_b.state["q"])
    assert np.array_equal(log_a.control["u_raw"], log_b.control["u_raw"])
    assert [j["rmse"] for j in a.joints] == [j["rmse"] for j in b.joints]


@pytest.mark.slow  # tracemalloc slows the emulator down about 25×
def test_the_loop_keeps_no_memory_per_cycle(cfg, tmp_path):
    runtime_dir = os.path.dirname(service_module.__file__)  # src/umac_ctrl/runtime
    snaps = []

    def at_second(emu, n):
        if n == 1:
            tracemalloc.start()
        if n in (2, 3):  # both after start(), so the same objects are traced in each
            snaps.append(tracemalloc.take_snapshot())

    emu, seconds = make_emulator(cfg), []

    def on_stats(_snap):
        seconds.append(1)
        at_second(emu, len(seconds))

    try:
        stepped_run(cfg, emulator=emu, duration=3.1, log_path=tmp_path / "run.mcap",
                    on_stats=on_stats)
    finally:
        tracemalloc.stop()
    grown = [
        d for d in snaps[1].compare_to(snaps[0], "lineno")
        if d.size_diff > 0 and d.traceback[0].filename.startswith(runtime_dir)
    ]
    # 1000 cycles ran between the snapshots: anything kept per cycle would be at least
    # 24 kB (one float each); what remains are counters that became larger ints.
    assert sum(d.size_diff for d in grown) < 2048, [(str(d.traceback), d.size_diff)
                                                    for d in grown]


@pytest.mark.parametrize(
    ("push", "cause"),
    [
        (lambda emu: emu.offset(0, 0.4), "joint_limit"),  # slider 1 at ~0.21 m → 0.61 > 0.57
        (lambda emu: emu.offset(2, 0.5), "following_error"),  # wheel: |e| 0.5 > 0.2 rad
        (lambda emu: emu.command("DISABLE PLC 1"), "heartbeat_echo"),  # echo stops
        # A NaN in the plant never reaches the controller as NaN: the emulated encoder turns
        # it into an absurd count (as a broken encoder would), which the limit check refuses.
        (lambda emu: emu.offset(1, math.nan), "joint_limit"),
    ],
)
def test_abort_causes_end_with_motors_killed(cfg, tmp_path, push, cause):
    result, emu, log = _run(cfg, tmp_path, 1.0, push)
    assert result.aborted and result.abort_cause == cause, result.stop_reason
    assert result.exit_code == 1
    assert result.stop_reason.startswith(f"abort: {cause}: ")
    _assert_safe_end(result, emu, log)


def _plc_kill(emu):
    for line in ("OPEN PLC 9 CLEAR", "CMD^K", "DISABLE PLC 9", "CLOSE", "ENABLE PLC 9"):
        assert emu.command(line) == b"\x06", line


@pytest.mark.parametrize(
    ("kill", "first_seen"),
    [
        (_plc_kill, 2),  # a PLC's CMD^K, once
        (lambda emu: emu.serial_feed(b"\x0b"), 1),  # ^K typed at a terminal on the serial port
        (lambda emu: emu.set_var("P", 1003, 1), 2),  # the watchdog's trip latched (P1003)
    ],
    ids=["plc", "terminal", "watchdog"],
)
def test_a_kill_by_the_controller_aborts_the_run(cfg, tmp_path, kill, first_seen):
    result, emu, log = _run(cfg, tmp_path, 1.0, kill)
    assert result.abort_cause == "motors_killed", result.stop_reason
    assert result.stop_reason.startswith(
        "abort: motors_killed: motor #1 (left_slider_1) killed by the controller")
    assert result.exit_code == 1
    # The amplifier bits are read before the line's #nO writes: the first line after the kill
    # reads it (AFTER + 1 for a kill at once, AFTER + 2 when a PLC scan after that line's
    # request does it), and that cycle is the last.
    assert result.loop["cycles"] == AFTER + first_seen + 1
    _assert_safe_end(result, emu, log)


class LossyLink:
    """The emulator behind a link that loses replies: every reply while ``lose_all`` is set,
    and the reply to the first ``lose_kills`` ^K requests."""

    KILL_ALL = codec.encode_ctrl_response(0x0B)

    def __init__(self, emu, lose_kills: int = 0) -> None:
        self.emu = emu
        self.lose_all = False
        self.lose_kills = lose_kills
        self.kills_sent = 0

    def handle_request(self, packet: bytes) -> bytes:
        reply = self.emu.handle_request(packet)  # the controller executes it either way
        if packet == self.KILL_ALL:
            self.kills_sent += 1
            if self.kills_sent <= self.lose_kills:
                return b""
        return b"" if self.lose_all else reply

    def advance(self, seconds: float) -> int:
        return self.emu.advance(seconds)

    def get_var(self, letter: str, n: int) -> float:
        return self.emu.get_var(letter, n)


def test_a_lost_kill_reply_is_retried(cfg, tmp_path):
    link = LossyLink(make_emulator(cfg), lose_kills=1)
    result = stepped_run(cfg, emulator=link, duration=0.3, log_path=tmp_path / "r.mcap")
    assert result.stop_reason == "completed"
    assert link.kills_sent == 2
    assert link.emu.snapshot()["all_killed"]


def test_a_dead_link_ends_with_bounded_kill_attempts(cfg, tmp_path):
    link = LossyLink(make_emulator(cfg))
    wire = SteppedLink(link, heartbeat_var=cfg.safety.heartbeat_var)
    wire.at_cycle(AFTER, lambda _: setattr(link, "lose_all", True))
    result = stepped_run(cfg, link=wire, duration=1.0, log_path=tmp_path / "r.mcap")
    assert result.abort_cause == "comm_failures"
    assert result.stop_reason.endswith(
        "; kill failed: ^K, #1K, #2K, #3K, #4K, #5K, #6K not acknowledged after 3 attempts "
        "(last: PmacTimeout: no reply from the in-process peer within 0.02 s), relying on the "
        "watchdog PLC")
    assert link.kills_sent == service_module.KILL_ATTEMPTS
    assert link.emu.snapshot()["all_killed"]  # the requests themselves got through


def test_emulator_time_follows_many_short_steps(cfg):
    emu = make_emulator(cfg)
    steps = [emu.advance(1e-3) for _ in range(1000)]
    assert set(steps) == {2, 3}  # 2.2586 ticks a step, the fraction carried over
    assert emu.ticks == round(emu.servo_hz)


@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT])
def test_a_signal_mid_run_stops_safely(cfg, tmp_path, sig):
    result, emu, log = _run(cfg, tmp_path, 1.0, lambda _: os.kill(os.getpid(), sig))
    assert result.stop_reason == f"signal {sig.name}"
    assert result.exit_code == 1 and not result.aborted
    # Sent during cycle AFTER + 1's exchange, seen before the next cycle starts.
    assert result.loop["cycles"] == AFTER + 2
    _assert_safe_end(result, emu, log)


def test_initial_error_too_large_refuses_to_start(cfg, tmp_path):
    q0, _, _ = trajectory_from_config(cfg).sample(0.0)
    q0[0] += 0.03  # slider 1 starts 30 mm off (limit 20 mm)
    emu = Emulator(cfg.machine, cfg.plant, realtime=False, q0=q0.tolist())
    result = stepped_run(cfg, emulator=emu, duration=1.0, log_path=tmp_path / "r.mcap")
    assert result.stop_reason.startswith("start-up check failed: left_slider_1: initial error")
    assert result.exit_code == 1 and result.loop == {}
    log = read_log(tmp_path / "r.mcap")
    assert emu.snapshot()["all_killed"] and log.complete and log.cycles == 0


def test_run_refuses_the_emulator(cfg, tmp_path):
    emu = make_emulator(cfg)
    with pytest.raises(TargetMismatch, match="EMULATED"):
        stepped_run(cfg, emulator=emu, duration=1.0, log_path=tmp_path / "r.mcap",
                    expect_emulator=False)
    log = read_log(tmp_path / "r.mcap")
    assert log.complete and log.stop_reason == "refused: wrong target"
    assert emu.snapshot()["all_killed"]


def test_without_download_the_watchdog_must_already_be_there(cfg, tmp_path):
    no_download = override(cfg, "safety.download_watchdog", False)
    emu = make_emulator(cfg)
    result = stepped_run(no_download, emulator=emu, duration=0.5, log_path=tmp_path / "a.mcap")
    assert result.stop_reason.startswith("start-up check failed: watchdog PLC 1 is not on")
    assert emu.snapshot()["all_killed"]
    # Once downloaded (here by a first run), a run without download uses it.
    assert stepped_run(cfg, emulator=emu, duration=0.2, log_path=tmp_path / "b.mcap").completed
    again = stepped_run(no_download, emulator=emu, duration=0.2, log_path=tmp_path / "c.mcap")
    assert again.completed, again.stop_reason


def test_logging_disabled_runs_without_a_log(cfg, tmp_path):
    result = stepped_run(override(cfg, "logging.enabled", False), duration=0.3,
                         log_path=tmp_path / "never.mcap")
    assert result.completed and result.log is None
    assert not (tmp_path / "never.mcap").exists()
