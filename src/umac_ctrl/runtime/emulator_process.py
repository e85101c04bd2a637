"""`umac-ctrl emulator` as a separate process on free loopback ports, for dry-run and tests.

The emulator is started with port 0 and ``--ready-file``; once serving it writes the endpoints
it opened (``{"tcp": "127.0.0.1:PORT", "udp": …, "pty": "/dev/pts/N", "control": …}``). The
``control`` endpoint (JSON lines, hil_sim.servers) sets faults and reports the motors' state.
"""

from __future__ import annotations

import contextlib
import ctypes
import json
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from umac_ctrl.runtime.affinity import threads_of
from umac_ctrl.runtime.realtime import fifo_granted, loop_cpu

_PR_SET_PDEATHSIG = 1


def _terminate_with_parent() -> None:
    """In the child before exec: SIGTERM when the parent dies (Linux prctl; a no-op elsewhere)."""
    with contextlib.suppress(OSError, AttributeError):
        ctypes.CDLL(None, use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)


def beside_loop(realtime: Any) -> int | None:
    """The CPU to start a loop's emulator on, for config ``loop.realtime``: the loop's, so that
    the two take turns on it — unless the loop gets SCHED_FIFO: then the emulator (SCHED_FIFO
    too, ``follow_loop``) is better off where the scheduler puts it; on the loop's CPU the two
    only waited for each other (2.4-4.4 % missed at 1 kHz, docs/benchmarks.md)."""
    return None if fifo_granted(realtime) else loop_cpu(realtime)


class EmulatorStartError(RuntimeError):
    """The emulator process exited or did not get ready in time."""


class EmulatorProcess:
    """Start, find and stop an emulator process. Use as a context manager."""

    def __init__(self, config: Path, *, tcp: bool = True, udp: bool = True, pty: bool = False,
                 extra_args: tuple[str, ...] = (), cpu: int | None = None) -> None:
        """``cpu``: the loop's CPU, to run the emulator beside it (``emulator --cpu``;
        umac_ctrl.runtime.affinity says why), or None to leave it to the scheduler."""
        self.config = Path(config)
        self.args = [sys.executable, "-m", "umac_ctrl.cli", "emulator", "--config",
                     str(self.config)]
        if tcp:
            self.args += ["--tcp", "127.0.0.1:0"]
        if udp:
            self.args += ["--udp", "127.0.0.1:0"]
        if pty:
            self.args.append("--pty")
        if cpu is not None:
            self.args += ["--cpu", str(cpu)]
        self.args += list(extra_args)
        self.endpoints: dict[str, str] = {}
        self.process: subprocess.Popen | None = None
        self._dir: tempfile.TemporaryDirectory | None = None

    def start(self, timeout_s: float = 30.0) -> dict[str, str]:
        """Start the process and return its endpoints once it serves."""
        self._dir = tempfile.TemporaryDirectory(prefix="umac-emulator-")
        ready = Path(self._dir.name) / "ready.json"
        self._output = open(Path(self._dir.name) / "output.txt", "wb")  # noqa: SIM115
        # Its own session: a Ctrl-C at the terminal reaches the loop, which stops the run and
        # then this process, in that order. If the loop dies without stopping it (SIGKILL), the
        # kernel sends it SIGTERM, so no emulator is left running on its own.
        self.process = subprocess.Popen([*self.args, "--ready-file", str(ready)],
                                        stdin=subprocess.DEVNULL, stdout=self._output,
                                        stderr=subprocess.STDOUT, start_new_session=True,
                                        preexec_fn=_terminate_with_parent)
        deadline = time.monotonic() + timeout_s
        while not ready.exists():
            if self.process.poll() is not None:
                out = self.output()
                self.stop()
                raise EmulatorStartError(f"the emulator exited with status "
                                         f"{self.process.returncode}: {out}")
            if time.monotonic() > deadline:
                self.stop()
                raise EmulatorStartError(f"the emulator was not ready within {timeout_s:g} s")
            time.sleep(0.02)
        self.endpoints = json.loads(ready.read_text())
        return self.endpoints

    def follow_loop(self, realtime: Any) -> str | None:
        """SCHED_FIFO just below the loop's when ``loop.realtime`` asks for it for the loop.

        Below the loop, so that the loop's deadlines win; the emulator stands in for a
        controller that is hard real-time, so measuring the loop needs it not to lag.
        Returns why not when refused, else None.
        """
        return self.make_realtime(max(1, realtime.priority - 10)) if realtime.sched_fifo else None

    def make_realtime(self, priority: int) -> str | None:
        """SCHED_FIFO at ``priority`` for every thread of the serving emulator (its servo clock
        and its I/O thread), as the controller it stands for runs in hard real time.

        Returns None when applied, else why not (the emulator then runs as it was).
        """
        if self.process is None:
            return "the emulator is not running"
        try:
            for tid in threads_of(self.process.pid):
                os.sched_setscheduler(tid, os.SCHED_FIFO, os.sched_param(priority))
        except (OSError, ValueError) as exc:
            return f"emulator SCHED_FIFO {priority}: {exc}"
        return None

    def control(self, request: dict, timeout_s: float = 5.0) -> dict:
        """One request on the emulator's JSON-lines control endpoint (faults, state, pushes).

        Raises RuntimeError when the emulator answers ``{"ok": false, …}``.
        """
        host, _, port = self.endpoints["control"].rpartition(":")
        with socket.create_connection((host, int(port)), timeout=timeout_s) as sock:
            sock.sendall(json.dumps(request).encode() + b"\n")
            with sock.makefile("rb") as answers:
                answer = json.loads(answers.readline())
        if not answer.get("ok"):
            raise RuntimeError(f"emulator control {request!r}: {answer.get('error')}")
        return answer

    def output(self) -> str:
        """The last lines the emulator printed (for error messages)."""
        if self._dir is None:
            return ""
        text = (Path(self._dir.name) / "output.txt").read_text(errors="replace").strip()
        return " | ".join(text.splitlines()[-5:])

    def stop(self, timeout_s: float = 5.0) -> int | None:
        """SIGTERM, wait, SIGKILL if needed; return the exit status. Safe to call twice."""
        status = None
        if self.process is not None:
            if self.process.poll() is None:
                self.process.send_signal(signal.SIGTERM)
                try:
                    self.process.wait(timeout_s)
                except subprocess.TimeoutExpired:
                    os.killpg(self.process.pid, signal.SIGKILL)
                    self.process.wait()
            status = self.process.returncode
        if self._dir is not None:
            self._output.close()
            self._dir.cleanup()
            self._dir = None
        return status

    def __enter__(self) -> EmulatorProcess:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()
