"""The loop's PM QoS CPU-latency request: the kernel's binary form, held while the run lasts,
withdrawn by restore or by the process ending, refused with a reason where not permitted."""

from __future__ import annotations

import os
import signal
import struct
import subprocess
import sys

import pytest

from umac_ctrl.runtime import cpulatency
from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime

LATENCY = RealtimeOptions(cpu_latency_us=0, gc_freeze=False)
writable = pytest.mark.skipif(not os.access(cpulatency.DEVICE, os.W_OK),
                              reason=f"{cpulatency.DEVICE} is not writable here (not root)")


def test_the_request_is_a_native_s32_held_until_released(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    request = cpulatency.LatencyRequest(25, device)
    fd = request._fd
    os.fstat(fd)  # open while held
    assert device.read_bytes() == struct.pack("=i", 25)
    request.release()
    request.release()
    with pytest.raises(OSError):
        os.fstat(fd)


def test_apply_reports_and_restore_withdraws(tmp_path):
    device = tmp_path / "cpu_dma_latency"
    device.write_bytes(b"")
    setup = apply_realtime(LATENCY, device)
    assert setup.applied == ["CPU wake-up latency 0 us"] and setup.refused == []
    assert device.read_bytes() == struct.pack("=i", 0)
    before = len(os.listdir("/proc/self/fd"))
    setup.restore()
    assert len(os.listdir("/proc/self/fd")) == before - 1


def test_no_access_is_refused_with_a_reason_not_raised(tmp_path):
    setup = apply_realtime(LATENCY, tmp_path / "absent" / "cpu_dma_latency")
    assert setup.applied == []
    assert setup.refused[0].startswith("CPU wake-up latency 0 us: ")
    assert "needs write access to" in setup.refused[0]


@writable
def test_the_kernel_holds_the_request_while_applied():
    before = cpulatency.current_us()
    if before == 0:
        pytest.skip("another process already holds 0 us")
    setup = apply_realtime(LATENCY)
    assert cpulatency.current_us() == 0
    setup.restore()
    assert cpulatency.current_us() == before


@writable
def test_a_killed_process_leaves_no_request_behind():
    before = cpulatency.current_us()
    if before == 0:
        pytest.skip("another process already holds 0 us")
    child = subprocess.Popen(
        [sys.executable, "-c",
         "import sys, time\n"
         "from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime\n"
         "apply_realtime(RealtimeOptions(cpu_latency_us=0, gc_freeze=False))\n"
         "print('held', flush=True)\n"
         "time.sleep(60)\n"],
        stdout=subprocess.PIPE, text=True)
    try:
        assert child.stdout.readline() == "held\n"
        assert cpulatency.current_us() == 0
    finally:
        child.send_signal(signal.SIGKILL)
        child.wait(timeout=10)
    assert cpulatency.current_us() == before
