"""What stands in the way of real time on this PC: one finding per item, with what to change.

Each probe only reads (``/proc``, ``/sys``, resource limits); the SCHED_FIFO probe asks for
the policy in a throw-away thread, so the process itself is never changed.
"""

from __future__ import annotations

import os
import platform
import resource
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

from umac_ctrl.runtime.cpulatency import DEVICE
from umac_ctrl.runtime.realtime import RealtimeOptions, fifo_refusal
from umac_ctrl.runtime.timeslice import slice_ns

UNIT = "config/umac-ctrl.service"
CAP_IPC_LOCK = 14
CAP_SYS_NICE = 23
DEFAULT_SLACK_NS = 50_000


@dataclass(frozen=True)
class Finding:
    """One item: ``ok`` False when it stands in the way; ``text`` says what to change."""

    name: str
    ok: bool
    text: str


def _status(proc: Path) -> dict[str, str]:
    try:
        lines = (proc / "self" / "status").read_text().splitlines()
    except OSError:
        return {}
    return dict(ln.split(":\t", 1) for ln in lines if ":\t" in ln)


def has_capability(bit: int, proc: Path = Path("/proc")) -> bool:
    """Whether the effective capability set holds ``bit`` (CAP_SYS_NICE = 23, …)."""
    cap = _status(proc).get("CapEff", "0").strip()
    return bool(int(cap, 16) >> bit & 1)


def cpu_model(proc: Path = Path("/proc")) -> str:
    """The CPU's model name (``platform.processor()`` when /proc/cpuinfo has none)."""
    try:
        for line in (proc / "cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or platform.machine()


def sched_fifo(opts: RealtimeOptions) -> Finding:
    refused = fifo_refusal(opts.priority)
    name = f"SCHED_FIFO priority {opts.priority}"
    how = (f"run as the unit {UNIT} does (AmbientCapabilities=CAP_SYS_NICE, LimitRTPRIO=99) "
           "or as root")
    if refused is not None:
        return Finding(name, False, f"refused ({refused}): {how}")
    if not opts.sched_fifo:
        return Finding(name, False, "permitted, but loop.realtime.sched_fifo is false: set it "
                                    "true")
    return Finding(name, True, "permitted and asked for (loop.realtime.sched_fifo)")


def memlock(opts: RealtimeOptions, proc: Path = Path("/proc")) -> Finding:
    soft, _ = resource.getrlimit(resource.RLIMIT_MEMLOCK)
    rss_kb = int(_status(proc).get("VmRSS", "0 kB").split()[0])
    unlimited = soft == resource.RLIM_INFINITY or has_capability(CAP_IPC_LOCK, proc)
    limit = "unlimited" if unlimited else f"{soft // 1024} kB"
    if not unlimited and soft // 1024 < 2 * rss_kb:
        return Finding("memory locking", False,
                       f"limit {limit}, below twice this process's {rss_kb} kB: mlockall would "
                       f"be refused; set LimitMEMLOCK=infinity (as {UNIT} does) or "
                       "`ulimit -l unlimited`")
    if not opts.mlockall:
        return Finding("memory locking", True,
                       f"permitted (limit {limit}); loop.realtime.mlockall is false, so a "
                       "page fault can stall a cycle: set it true")
    return Finding("memory locking", True, f"permitted (limit {limit}) and asked for")


def governor(sys_root: Path = Path("/sys")) -> Finding:
    files = sorted((sys_root / "devices/system/cpu").glob("cpu[0-9]*/cpufreq/scaling_governor"))
    if not files:
        return Finding("CPU frequency", True,
                       "no cpufreq driver (a VM or a fixed clock): nothing to set")
    found = {}
    for f in files:
        try:
            found[f.parent.parent.name] = f.read_text().strip()
        except OSError:
            continue
    slow = sorted(cpu for cpu, g in found.items() if g != "performance")
    if not slow:
        return Finding("CPU frequency", True, "governor performance on every core")
    return Finding("CPU frequency", False,
                   f"governor {found[slow[0]]} on {', '.join(slow)}: the clock drops when idle "
                   "and wakes late; `sudo cpupower frequency-set -g performance`")


def cores(opts: RealtimeOptions, sys_root: Path = Path("/sys")) -> Finding:
    usable = len(os.sched_getaffinity(0))
    try:
        isolated = (sys_root / "devices/system/cpu/isolated").read_text().strip()
    except OSError:
        isolated = ""
    if usable < 2:
        return Finding("cores", False, f"{usable} usable core: the loop shares it with "
                                       "everything else; use a PC with 2 or more cores")
    if opts.cpu is None:
        return Finding("cores", False, f"{usable} usable; the loop is not pinned "
                                       "(loop.realtime.cpu: null): set it to auto, so that "
                                       "the log writer stays off the loop's CPU")
    where = f"isolated ({isolated})" if isolated else "not isolated (isolcpus= unset)"
    return Finding("cores", True, f"{usable} usable; the loop is pinned to CPU {opts.cpu}, "
                                  f"{where}; the log writer is kept off it and a dry-run's "
                                  "emulator runs beside it")


def timer_slack(opts: RealtimeOptions, proc: Path = Path("/proc")) -> Finding:
    try:
        now = int((proc / "self" / "timerslack_ns").read_text())
    except (OSError, ValueError):
        now = DEFAULT_SLACK_NS
    if opts.timer_slack_ns is None:
        ok = now <= 1000
        return Finding("timer slack", ok, f"{now} ns, left as is"
                       + ("" if ok else ": every sleep may overshoot by that much; set "
                                        "loop.realtime.timer_slack_ns: 1"))
    return Finding("timer slack", True, f"{now} ns now; the loop sets {opts.timer_slack_ns} ns")


def time_slice(opts: RealtimeOptions, current: Callable[[], int] = slice_ns) -> Finding:
    """The EEVDF slice: with the default one a woken loop may wait that long for another
    process on its core (umac_ctrl.runtime.timeslice)."""
    try:
        now = current()
    except OSError:
        now = 0
    if now <= 0:
        return Finding("time slice", True, "this kernel keeps no slice per thread (Linux >= "
                                           "6.12 does): nothing to set")
    if opts.slice_us is None:
        return Finding("time slice", False, f"{now // 1000} us, left as is: a woken loop may "
                                            "wait that long for another process on its core; "
                                            "set loop.realtime.slice_us: 100")
    return Finding("time slice", True, f"{now // 1000} us now; the loop sets {opts.slice_us} us")


def _deepest_idle_state(sys_root: Path) -> tuple[str, int] | None:
    """The name and exit latency (µs) of CPU 0's deepest cpuidle state, None without any."""
    found = None
    for state in sorted((sys_root / "devices/system/cpu/cpu0/cpuidle").glob("state[0-9]*")):
        try:
            latency = int((state / "latency").read_text())
            name = (state / "name").read_text().strip()
        except (OSError, ValueError):
            continue
        if found is None or latency >= found[1]:
            found = name, latency
    return found


def cpu_idle(opts: RealtimeOptions, sys_root: Path = Path("/sys"),
             device: Path = DEVICE) -> Finding:
    """Whether an idle CPU may halt in a cycle (umac_ctrl.runtime.cpulatency): a VM's halted
    CPU waits for its host to run it again, a PC's for its C-state to exit."""
    deepest = _deepest_idle_state(sys_root)
    if deepest is None or deepest[0] == "POLL":
        return Finding("CPU idle", True, "no idle state but polling (or no cpuidle driver, "
                                         "whose halt no request changes; idle=poll would)")
    state = f"deepest idle state {deepest[0]} (exit latency {deepest[1]} us)"
    if opts.cpu_latency_us is None:
        return Finding("CPU idle", False, f"{state}, left as is: a wake-up may wait for it; "
                                          "set loop.realtime.cpu_latency_us: 0")
    if opts.cpu_latency_us >= deepest[1]:
        return Finding("CPU idle", False, f"{state}, which the loop's request of "
                                          f"{opts.cpu_latency_us} us still allows: set "
                                          "loop.realtime.cpu_latency_us: 0")
    if not os.access(device, os.W_OK):
        return Finding("CPU idle", False, f"{state}; the loop's request of "
                                          f"{opts.cpu_latency_us} us would be refused: grant "
                                          f"write access to {device} (as {UNIT} does)")
    return Finding("CPU idle", True, f"{state}; the loop requests {opts.cpu_latency_us} us "
                                     "while it runs")


def swap(opts: RealtimeOptions, proc: Path = Path("/proc")) -> Finding:
    try:
        devices = (proc / "swaps").read_text().splitlines()[1:]
    except OSError:
        devices = []
    if not devices:
        return Finding("swap", True, "off")
    kb = sum(int(d.split()[2]) for d in devices if len(d.split()) > 2)
    if opts.mlockall:
        return Finding("swap", True, f"on ({kb // 1024} MiB); the loop locks its memory")
    return Finding("swap", False, f"on ({kb // 1024} MiB) and the loop's memory is not locked: "
                                  "a page-out stalls a cycle; set loop.realtime.mlockall: true "
                                  "or `sudo swapoff -a`")


def kernel(sys_root: Path = Path("/sys")) -> Finding:
    version = platform.uname().version
    try:
        rt = (sys_root / "kernel/realtime").read_text().strip() == "1"
    except OSError:
        rt = "PREEMPT_RT" in version
    release = platform.release()
    if rt:
        return Finding("kernel", True, f"{release}, PREEMPT_RT")
    model = next((m for m in ("PREEMPT_DYNAMIC", "PREEMPT") if m in version), "no preemption")
    return Finding("kernel", False, f"{release} ({model}), not PREEMPT_RT: the worst wake-up is "
                                    "not bounded; a PREEMPT_RT kernel (Debian: "
                                    "linux-image-rt-amd64) bounds it")


def find_obstacles(opts: RealtimeOptions) -> list[Finding]:
    """Every probe of this module, in the order printed."""
    return [sched_fifo(opts), memlock(opts), governor(), cores(opts), timer_slack(opts),
            time_slice(opts), cpu_idle(opts), swap(opts), kernel()]
