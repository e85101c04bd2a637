"""Where the loop runs and what is kept on or off its CPU (umac_ctrl.runtime.affinity), on real
processes: the affinity each thread ends up with is read back from the kernel."""

from __future__ import annotations

import os
import subprocess
import sys

import pytest

from umac_ctrl.runtime.affinity import AUTO, allowed_cpus, pin_process, resolve_cpu, threads_of
from umac_ctrl.runtime.emulator_process import beside_loop
from umac_ctrl.runtime.realtime import (
    RealtimeOptions,
    RealtimeSetup,
    apply_realtime,
    fifo_granted,
    fifo_refusal,
    loop_cpu,
)

TWO_CPUS = pytest.mark.skipif(len(os.sched_getaffinity(0)) < 2, reason="needs 2 CPUs")


@pytest.mark.parametrize(("setting", "allowed", "cpu"), [
    (AUTO, {0, 1}, 1),
    (AUTO, {0, 2, 5}, 5),
    (AUTO, {3}, None),   # one CPU: nothing to keep apart, so no pinning
    (None, {0, 1}, None),
    (0, {0, 1}, 0),
    (7, {0, 1}, 7),      # an explicit CPU is taken as given (refused when applied)
])
def test_resolve_cpu(setting, allowed, cpu):
    assert resolve_cpu(setting, allowed) == cpu


THREADS = "import threading, time; [threading.Thread(target=time.sleep, args=(30,), " \
          "daemon=True).start() for _ in range(2)]; print('up', flush=True); time.sleep(30)"


@TWO_CPUS
def test_pin_process_pins_every_thread_of_a_running_process():
    child = subprocess.Popen([sys.executable, "-c", THREADS], stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline() == "up\n"
        cpu = max(allowed_cpus())
        pin_process(child.pid, {cpu})
        tids = threads_of(child.pid)
        assert len(tids) == 3
        assert all(os.sched_getaffinity(tid) == {cpu} for tid in tids)
    finally:
        child.kill()
        child.wait()


def test_pin_process_to_no_cpu_is_refused():
    with pytest.raises(OSError, match="no CPU left"):
        pin_process(os.getpid(), set())


@TWO_CPUS
def test_the_loop_pinned_by_auto_reports_its_cpu_and_is_put_back():
    before = os.sched_getaffinity(0)
    setup = apply_realtime(RealtimeOptions(cpu=resolve_cpu(AUTO), gc_freeze=False))
    try:
        assert setup.cpu == max(before)
        assert os.sched_getaffinity(0) == {max(before)}
        assert f"CPU affinity {max(before)}" in setup.applied
    finally:
        setup.restore()
    assert os.sched_getaffinity(0) == before


class _Realtime:
    """The keys of config ``loop.realtime`` that placement reads."""

    def __init__(self, cpu, sched_fifo=False, priority=10) -> None:
        self.cpu, self.sched_fifo, self.priority = cpu, sched_fifo, priority


@TWO_CPUS
def test_auto_pins_a_loop_without_sched_fifo_and_puts_its_emulator_beside_it():
    cpu = max(allowed_cpus())
    assert loop_cpu(_Realtime(AUTO)) == cpu
    assert beside_loop(_Realtime(AUTO)) == cpu
    # Priority 0 is refused whatever the privileges: the loop runs without SCHED_FIFO.
    assert loop_cpu(_Realtime(AUTO, sched_fifo=True, priority=0)) == cpu
    assert beside_loop(_Realtime(AUTO, sched_fifo=True, priority=0)) == cpu


@TWO_CPUS
def test_a_loop_that_gets_sched_fifo_is_left_to_the_scheduler_and_so_is_its_emulator():
    granted = fifo_refusal(10) is None  # root or CAP_SYS_NICE
    cpu = max(allowed_cpus())
    assert fifo_granted(_Realtime(AUTO, sched_fifo=True)) == granted
    assert loop_cpu(_Realtime(AUTO, sched_fifo=True)) == (None if granted else cpu)
    assert beside_loop(_Realtime(AUTO, sched_fifo=True)) == (None if granted else cpu)
    # A CPU given by number pins the loop in any case; the emulator still keeps off it.
    assert loop_cpu(_Realtime(0, sched_fifo=True)) == 0
    assert beside_loop(_Realtime(0, sched_fifo=True)) == (None if granted else 0)


@pytest.fixture
def service_with_a_log(tmp_path):
    """A service (sim:// emulator, no real-time measures of its own) logging to a real writer
    process."""
    from umac_ctrl.config import default_config_path, load_config
    from umac_ctrl.logs import RunLogger
    from umac_ctrl.pmac import Pmac, open_transport
    from umac_ctrl.runtime.clock import VirtualClock
    from umac_ctrl.runtime.service import ControlService
    from umac_ctrl.runtime.session import controller_from_config
    from umac_ctrl.runtime.stepped import make_emulator
    from umac_ctrl.trajectory import trajectory_from_config

    cfg = load_config(default_config_path())
    logger = RunLogger.start(tmp_path / "run.mcap", n_joints=cfg.n_joints,
                             joint_names=[j.name for j in cfg.machine.joints], metadata={})
    pmac = Pmac(open_transport("sim://", timeout_s=0.02, sim_peer=make_emulator(cfg)))
    service = ControlService(cfg, pmac, controller_from_config(cfg), trajectory_from_config(cfg),
                             clock=VirtualClock(), logger=logger, expect_emulator=True,
                             realtime=False)
    yield service
    logger.close("test over")
    pmac.close()


def test_a_writer_that_cannot_leave_the_loops_cpu_is_a_refused_measure_not_an_error(
        service_with_a_log):
    service = service_with_a_log
    cpu = min(allowed_cpus())
    pin_process(service.logger.writer_pid, {cpu})
    setup = RealtimeSetup(cpu=cpu)
    service._keep_writer_off(setup)
    assert setup.applied == []
    assert len(setup.refused) == 1
    assert setup.refused[0].startswith(f"log writer kept off CPU {cpu}: no CPU left")


@TWO_CPUS
def test_a_writer_kept_off_the_loops_cpu_is_an_applied_measure(service_with_a_log):
    service = service_with_a_log
    cpu = max(allowed_cpus())
    setup = RealtimeSetup(cpu=cpu)
    service._keep_writer_off(setup)
    assert setup.applied == [f"log writer kept off CPU {cpu}"] and setup.refused == []
    assert cpu not in allowed_cpus(service.logger.writer_pid)
