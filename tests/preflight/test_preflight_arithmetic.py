"""Preflight arithmetic without a controller: the wake-up statistics on an injected clock,
the verdict, the read-only line, the timed computation, the stored verdict, the PC probes."""

from __future__ import annotations

import json
import os
import resource

import numpy as np
import pytest

from umac_ctrl.config import default_config_path, load_config, override
from umac_ctrl.pmac.exchange import CycleExchange
from umac_ctrl.pmac.grammar import parse
from umac_ctrl.runtime.preflight import obstacles, store
from umac_ctrl.runtime.preflight.compute import CycleWork
from umac_ctrl.runtime.preflight.link import read_only_line, writes_wire_us
from umac_ctrl.runtime.preflight.verdict import Verdict, judge, max_rate
from umac_ctrl.runtime.preflight.wakeups import measure_wakeups
from umac_ctrl.runtime.realtime import RealtimeOptions

MS = 1_000_000


class OversleepingClock:
    """Time moves only by sleeping (and by ``advance``); each sleep overshoots its deadline by
    the next value of ``late_ns`` (0 once they are used up)."""

    def __init__(self, late_ns: list[int]) -> None:
        self.t = 0
        self.late = list(late_ns)

    def now_ns(self) -> int:
        return self.t

    def sleep_until(self, deadline_ns: int) -> None:
        self.t = max(self.t, deadline_ns) + (self.late.pop(0) if self.late else 0)

    def advance(self, ns: int) -> None:
        self.t += ns


def test_wakeups_count_lateness_and_skipped_deadlines():
    clock = OversleepingClock([0, 200_000, 2_500_000])  # the third wake-up 2.5 periods late

    def work(k: int) -> int:
        clock.advance(5_000)
        return 5_000

    run = measure_wakeups(1000.0, clock, 0.010, work)
    # Deadlines 0..9: the 2.5-period oversleep skips deadlines 2 and 3 and serves 4 500 us late.
    assert (run.deadlines, run.cycles, run.missed) == (10, 8, 2)
    s = run.summary()
    assert s["lateness_us"]["max"] == pytest.approx(500.0)
    assert s["lateness_us"]["p99"] == pytest.approx(500.0)
    assert s["lateness_us"]["p50"] < 1.0  # most wake-ups were on time
    assert s["compute_us"]["p99"] == pytest.approx(5.0)
    assert run.work_us.total == 8


def test_wakeups_without_work_record_no_computation():
    run = measure_wakeups(500.0, OversleepingClock([]), 0.1)
    assert (run.cycles, run.missed) == (50, 0)
    assert "compute_us" not in run.summary()
    assert run.summary()["lateness_us"]["max"] == 0.0


def test_max_rate_is_the_budget_over_the_cycle_cost():
    assert max_rate(3000.0, 100.0) == 258.0  # 0.8 / 3.1 ms = 258.06 Hz
    assert max_rate(700.0, 100.0) == 1000.0  # exactly 80 % of 1 ms
    with pytest.raises(ValueError):
        max_rate(0.0, 0.0)


def test_verdict_ok_and_not_ok():
    ok = judge(1000.0, 700.0, 100.0)
    assert ok.ok and ok.max_rate_hz == 1000.0
    assert ok.line().startswith("ok at 1000 Hz: ")
    slow = judge(1000.0, 3000.0, 100.0)
    assert not slow.ok and slow.max_rate_hz == 258.0
    assert slow.line().startswith("not ok at 1000 Hz: round trip p99 3000 us + computation "
                                  "p99 100 us = 3100 us > 80 % of the 1000-us period (800 us)")
    assert "loop.rate_hz" in slow.reason and "258" in slow.reason
    assert judge(250.0, 3000.0, 100.0).ok


def test_serial_links_count_the_wire_time_of_the_writes_not_sent():
    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    # The worst cycle line is 170 bytes, its reads 79: 91 bytes of 10 bits at 38400 baud.
    assert xch.request_bytes() - len(read_only_line(xch).text) == 91
    assert writes_wire_us(xch, 38400) == pytest.approx(91 * 10 / 38400 * 1e6)
    v = judge(20.0, 20_000.0, 300.0, writes_us=writes_wire_us(xch, 38400))
    assert not v.ok and v.max_rate_hz == 18.0  # 0.8 / (20 + 23.7 + 0.3 ms)
    assert "round trip p99 20000 us + the writes' wire time 23698 us + computation" in v.reason


def test_verdict_names_missed_wakeups_without_changing_the_figures():
    v = judge(1000.0, 300.0, 100.0, missed_fraction=0.031)
    assert v.ok and v.max_rate_hz == 2000.0
    assert v.reason.endswith("; note: this PC missed 3.1 % of its wake-ups at 1000 Hz (the "
                             "loop's target is 0.5 %)")
    assert "note" not in judge(1000.0, 300.0, 100.0, missed_fraction=0.004).reason


def test_verdict_fails_when_the_link_gave_up():
    v = judge(100.0, 20_000.0, 50.0, gave_up_after=5)
    assert not v.ok and v.max_rate_hz == 0.0
    assert "5 exchanges in a row" in v.reason and "abort" in v.reason


def test_read_only_line_is_the_cycle_line_without_its_writes():
    xch = CycleExchange([1, 2, 3, 4, 5, 6], 1000, 1001)
    line = read_only_line(xch)
    cycle = xch.encode(np.full(6, 12.5), 7).split(" ")
    writes = [w for w in cycle if "O" in w or "=" in w]
    assert writes == ["#1O12.5000#2O12.5000#3O12.5000#4O12.5000#5O12.5000#6O12.5000",
                      "P1000=7"]
    assert line.text == " ".join(w for w in cycle if w not in writes)
    assert line.expect_lines == xch.expect_lines and line.idempotent
    assert all(cmd.idempotent for cmd in parse(line.text))


def _cfg(tmp_path, **overrides):
    cfg = override(load_config(default_config_path()), "logging.dir", str(tmp_path / "runs"))
    for key, value in overrides.items():
        cfg = override(cfg, key.replace("__", "."), value)
    return cfg


def test_cycle_work_times_codec_and_step_but_not_its_setup(tmp_path):
    ticks = iter(range(0, 10**9, 1000))
    work = CycleWork(_cfg(tmp_path), 2258.6, clock=lambda: next(ticks))
    # Four clock reads per cycle, 1 us apart: codec (t0..t1) + step (t2..t3), not t1..t2.
    assert [work(k) for k in range(3)] == [2000, 2000, 2000]


def test_cycle_work_steps_the_controller_every_cycle(tmp_path):
    work = CycleWork(_cfg(tmp_path), 2258.6)
    times = [work(k) for k in range(300)]
    assert work.aborts == 0 and min(times) > 0
    assert np.all(np.isfinite(work.cycle.pct)) and np.any(work.cycle.u_raw != 0.0)


def test_stored_verdict_warns_above_its_rate_only(tmp_path):
    cfg = _cfg(tmp_path)
    assert store.rate_warning(cfg, "emulator udp") is None  # nothing stored yet
    path = store.save(cfg, "emulator udp", Verdict(False, 1000.0, 258.0, "slow"))
    assert path == tmp_path / "runs" / "preflight.json"
    warning = store.rate_warning(cfg, "emulator udp")
    assert "loop.rate_hz 1000 Hz is above the 258 Hz" in warning and "emulator udp" in warning
    assert store.rate_warning(cfg, "emulator tcp") is None  # another link
    assert store.rate_warning(_cfg(tmp_path, loop__rate_hz=250.0), "emulator udp") is None
    store.save(cfg, "emulator tcp", Verdict(True, 1000.0, 2000.0, "fast"))
    assert set(json.loads(path.read_text())) == {
        f"{cfg.source.resolve()}|emulator udp", f"{cfg.source.resolve()}|emulator tcp"}
    path.write_text("{not json")
    assert store.rate_warning(cfg, "emulator udp") is None


def test_store_does_not_fail_on_an_unwritable_run_directory(tmp_path):
    (tmp_path / "runs").write_text("a file where the directory should be")
    assert store.save(_cfg(tmp_path), "x", Verdict(True, 1.0, 2.0, "")) is None


def test_emulator_link_names_the_scheme_and_arguments():
    assert store.emulator_link("udp") == "emulator udp"
    assert store.emulator_link("tcp", ("--latency-us=3000",)) == "emulator tcp --latency-us=3000"


# -- the PC probes, on made-up /proc and /sys trees -------------------------------------------

def _write(path, text):
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text)


def test_governor_other_than_performance_says_cpupower(tmp_path):
    cpus = tmp_path / "devices/system/cpu"
    _write(cpus / "cpu0/cpufreq/scaling_governor", "powersave\n")
    _write(cpus / "cpu1/cpufreq/scaling_governor", "performance\n")
    f = obstacles.governor(tmp_path)
    assert not f.ok and "cpu0" in f.text and "cpu1" not in f.text
    assert "cpupower frequency-set -g performance" in f.text
    _write(cpus / "cpu0/cpufreq/scaling_governor", "performance\n")
    assert obstacles.governor(tmp_path).ok
    assert obstacles.governor(tmp_path / "none").ok  # no cpufreq: nothing to set


def test_swap_without_locked_memory_is_an_obstacle(tmp_path):
    header = "Filename\tType\tSize\tUsed\tPriority\n"
    _write(tmp_path / "swaps", header + "/dev/sda2\tpartition\t2097148\t0\t-2\n")
    f = obstacles.swap(RealtimeOptions(mlockall=False), tmp_path)
    assert not f.ok and "2047 MiB" in f.text and "mlockall" in f.text and "swapoff" in f.text
    assert obstacles.swap(RealtimeOptions(mlockall=True), tmp_path).ok
    _write(tmp_path / "swaps", header)
    assert obstacles.swap(RealtimeOptions(), tmp_path).text == "off"


def test_timer_slack_left_at_its_default_is_an_obstacle(tmp_path):
    _write(tmp_path / "self/timerslack_ns", "50000\n")
    f = obstacles.timer_slack(RealtimeOptions(timer_slack_ns=None), tmp_path)
    assert not f.ok and "50000 ns" in f.text and "timer_slack_ns: 1" in f.text
    assert obstacles.timer_slack(RealtimeOptions(timer_slack_ns=1), tmp_path).ok


def test_memlock_limit_below_the_process_says_limitmemlock(tmp_path):
    # CapEff without CAP_IPC_LOCK, and a resident size far above any ordinary limit.
    _write(tmp_path / "self/status", "VmRSS:\t99999999 kB\nCapEff:\t0000000000000000\n")
    f = obstacles.memlock(RealtimeOptions(mlockall=True), tmp_path)
    if resource.getrlimit(resource.RLIMIT_MEMLOCK)[0] == resource.RLIM_INFINITY:
        assert f.ok and "unlimited" in f.text
    else:
        assert not f.ok and "LimitMEMLOCK=infinity" in f.text


def test_sched_fifo_probe_leaves_the_process_as_it_was():
    policy = os.sched_getscheduler(0)
    f = obstacles.sched_fifo(RealtimeOptions(sched_fifo=True, priority=10))
    assert os.sched_getscheduler(0) == policy
    assert f.ok or ("umac-ctrl.service" in f.text and "CAP_SYS_NICE" in f.text)


def test_every_probe_gives_one_line():
    found = obstacles.find_obstacles(RealtimeOptions())
    assert [f.name for f in found][1:] == ["memory locking", "CPU frequency", "cores",
                                            "timer slack", "time slice", "CPU idle", "swap",
                                            "kernel"]
    assert all(f.text and "\n" not in f.text for f in found)


def test_time_slice_finding():
    asked, left = RealtimeOptions(slice_us=100), RealtimeOptions(slice_us=None)
    assert obstacles.time_slice(asked, lambda: 1_400_000) == obstacles.Finding(
        "time slice", True, "1400 us now; the loop sets 100 us")
    f = obstacles.time_slice(left, lambda: 1_400_000)
    assert not f.ok and "1400 us, left as is" in f.text and "slice_us: 100" in f.text
    for old_kernel in (lambda: 0, lambda: (_ for _ in ()).throw(OSError("ENOSYS"))):
        f = obstacles.time_slice(left, old_kernel)
        assert f.ok and "Linux >= 6.12" in f.text


def _idle_states(root, *states):
    for i, (name, latency) in enumerate(states):
        d = root / f"devices/system/cpu/cpu0/cpuidle/state{i}"
        d.mkdir(parents=True)
        (d / "name").write_text(name + "\n")
        (d / "latency").write_text(f"{latency}\n")
    return root


def test_cpu_idle_finding(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    halting = _idle_states(tmp_path / "vm", ("POLL", 0), ("haltpoll idle", 1))
    f = obstacles.cpu_idle(RealtimeOptions(cpu_latency_us=0), halting, device)
    assert f == obstacles.Finding("CPU idle", True, "deepest idle state haltpoll idle (exit "
                                  "latency 1 us); the loop requests 0 us while it runs")
    f = obstacles.cpu_idle(RealtimeOptions(cpu_latency_us=None), halting, device)
    assert not f.ok and "left as is" in f.text and "cpu_latency_us: 0" in f.text
    f = obstacles.cpu_idle(RealtimeOptions(cpu_latency_us=1), halting, device)
    assert not f.ok and "still allows" in f.text
    f = obstacles.cpu_idle(RealtimeOptions(cpu_latency_us=0), halting, tmp_path / "missing")
    assert not f.ok and "would be refused" in f.text and "umac-ctrl.service" in f.text
    for polling in (_idle_states(tmp_path / "poll", ("POLL", 0)), tmp_path / "none"):
        assert obstacles.cpu_idle(RealtimeOptions(cpu_latency_us=None), polling, device).ok


@pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")
def test_an_unpinned_loop_is_an_obstacle_and_a_pinned_one_says_what_shares_its_cpu(tmp_path):
    f = obstacles.cores(RealtimeOptions(cpu=None), tmp_path)
    assert not f.ok and "loop.realtime.cpu: null" in f.text and "auto" in f.text
    f = obstacles.cores(RealtimeOptions(cpu=1), tmp_path)
    assert f.ok and "pinned to CPU 1, not isolated" in f.text and "log writer" in f.text
    _write(tmp_path / "devices/system/cpu/isolated", "1\n")
    assert "pinned to CPU 1, isolated (1)" in obstacles.cores(RealtimeOptions(cpu=1), tmp_path).text
