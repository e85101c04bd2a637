"""A `umac-ctrl dry-run` child process with a fault injected into the emulator it started.

The dry-run starts its emulator as its own child; the harness finds it through /proc (its
command line names the ready file, which lists the control endpoint), waits until the loop is
running (the heartbeat P-variable advancing), applies the fault, then watches the emulator's
state until the dry-run exits — the last snapshot read shows whether the motors were killed
before the dry-run stopped its emulator.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from reliability_helpers import CLI, Control

from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.logs.reader import RunLog, read_log

CFG = load_config(default_config_path())
HEARTBEAT = CFG.safety.heartbeat_var
SERIAL_ARGS = ("--rate", "200", "--controller", "pd")  # a serial line cannot carry 1 kHz


def children(pid: int) -> list[int]:
    try:
        text = Path(f"/proc/{pid}/task/{pid}/children").read_text()
    except OSError:
        return []
    return [int(p) for p in text.split()]


def cmdline(pid: int) -> list[str]:
    try:
        return Path(f"/proc/{pid}/cmdline").read_bytes().decode().split("\0")
    except OSError:
        return []


@dataclass
class Outcome:
    """What one faulted dry-run did."""

    exit_code: int
    result: dict | None  # the --json object
    stderr: str
    log: RunLog | None
    inject_cycle: int  # the heartbeat (= loop cycle) when the fault was applied
    last_state: dict | None  # the emulator's last snapshot before it went away
    states: list[dict] = field(default_factory=list)

    @property
    def stop_reason(self) -> str:
        return self.result["stop_reason"] if self.result else ""

    @property
    def motors_killed(self) -> bool | None:
        return None if self.last_state is None else bool(self.last_state["all_killed"])

    def cycles_to_stop(self, since: int | None = None) -> int:
        """Logged cycles from the injection (or from cycle ``since``) to the last of the run."""
        cycles = self.log.state["cycle"]
        return int((cycles >= (self.inject_cycle if since is None else since)).sum())

    def first_failure_cycle(self) -> int | None:
        """The first logged cycle from the injection on whose exchange failed (None: none)."""
        cycles = self.log.state["cycle"]
        failed = cycles[(cycles >= self.inject_cycle) & (self.log.loop["comm_fail"] > 0)]
        return int(failed[0]) if len(failed) else None

    def comm_failures_after_injection(self) -> int:
        cycles = self.log.state["cycle"]
        return int(self.log.loop["comm_fail"][cycles >= self.inject_cycle].sum())


class FaultedDryRun:
    """One dry-run over ``transport`` (``config``: the default one unless given) with
    ``inject(control, emulator_pid)`` applied once the loop has run ``warmup_cycles`` cycles."""

    def __init__(self, tmp_path: Path, transport: str, duration: float,
                 config: Path | None = None) -> None:
        self.log_path = tmp_path / f"{transport}.mcap"
        args = ["dry-run", "--json", "--transport", transport, "--duration", str(duration),
                "--log", str(self.log_path)]
        if config is not None:
            args += ["--config", str(config)]
        if transport == "serial":
            args += SERIAL_ARGS
        self.proc = subprocess.Popen([*CLI, *args], stdout=subprocess.PIPE,
                                     stderr=subprocess.PIPE, text=True, cwd=tmp_path,
                                     stdin=subprocess.DEVNULL)

    def _emulator(self, timeout_s: float = 30.0) -> tuple[int, dict]:
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            for pid in children(self.proc.pid):
                argv = cmdline(pid)
                if "emulator" in argv and "--ready-file" in argv:
                    ready = Path(argv[argv.index("--ready-file") + 1])
                    if ready.exists():
                        return pid, json.loads(ready.read_text())
            if self.proc.poll() is not None:
                raise AssertionError(f"dry-run ended before its emulator was found: "
                                     f"{self.proc.communicate()}")
            time.sleep(0.01)
        raise AssertionError("the dry-run's emulator never became ready")

    def run(self, inject: Callable[[Control, int], None], warmup_cycles: int,
            timeout_s: float = 90.0) -> Outcome:
        try:
            emu_pid, endpoints = self._emulator()
            ctl = Control(endpoints["control"])
            try:
                inject_cycle, states = self._inject(ctl, emu_pid, inject, warmup_cycles)
                states += self._watch(ctl)
            finally:
                ctl.close()
            out, err = self.proc.communicate(timeout=timeout_s)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.communicate()
        lines = [ln for ln in out.splitlines() if ln.strip()]
        result = json.loads(lines[-1]) if lines else None
        log = read_log(self.log_path) if self.log_path.exists() else None
        return Outcome(self.proc.returncode, result, err, log, inject_cycle,
                       states[-1] if states else None, states)

    def _inject(self, ctl: Control, emu_pid: int, inject, warmup_cycles: int):
        while True:
            try:
                state = ctl.state([HEARTBEAT])
            except (OSError, ValueError):
                state = None  # the dry-run stopped its emulator: it ended by itself
            if state is None or self.proc.poll() is not None:
                self.proc.wait(30)
                raise AssertionError(f"the dry-run ended before the fault: "
                                     f"{self.proc.communicate()}")
            if state["p"][str(HEARTBEAT)] >= warmup_cycles:
                break
            time.sleep(0.01)
        assert not state["all_killed"]
        inject(ctl, emu_pid)
        try:
            after = ctl.state([HEARTBEAT])
        except (OSError, ValueError):  # the fault took the emulator away
            return int(state["p"][str(HEARTBEAT)]), [state]
        return int(after["p"][str(HEARTBEAT)]), [after]

    def _watch(self, ctl: Control) -> list[dict]:
        """Snapshots until the emulator's control link goes away or the dry-run ends."""
        states = []
        while True:
            try:
                states.append(ctl.state([HEARTBEAT]))
            except (OSError, ValueError):
                return states
            if self.proc.poll() is not None:
                return states
            time.sleep(0.002)


# ---------------------------------------------------------------------------------------------
# The faults


def set_faults(**knobs) -> Callable[[Control, int], None]:
    return lambda ctl, _pid: ctl.faults(**knobs)


def pulse_faults(seconds: float, **knobs) -> Callable[[Control, int], None]:
    """Switch knobs on for ``seconds``, then back to their previous values."""

    def inject(ctl: Control, _pid: int) -> None:
        before = ctl.faults()
        ctl.faults(**knobs)
        time.sleep(seconds)
        ctl.faults(**{k: before[k] for k in knobs})

    return inject


def kill_emulator(_ctl: Control, pid: int) -> None:
    os.kill(pid, signal.SIGKILL)


def plc_kill(ctl: Control, _pid: int) -> None:
    """A PLC on the controller kills every motor on its own (CMD^K), once.

    Downloaded in one piece: the open buffer is the controller's, so line by line it would
    take in the host's cycle lines arriving meanwhile (and refuse them, ERR003).
    """
    lines = ["OPEN PLC 9 CLEAR", "CMD^K", "DISABLE PLC 9", "CLOSE", "ENABLE PLC 9"]
    replies = ctl.commands(lines)
    assert len(replies) == len(lines) and not any("ERR" in r for r in replies), replies
