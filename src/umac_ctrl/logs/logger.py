"""``RunLogger``: the control loop's side of run logging.

The loop fills ``logger.row()`` in place and calls ``logger.commit()`` once per cycle; the row
is copied into a shared-memory ring that the writer process (``umac_ctrl.logs.writer``) drains
into the MCAP file. Nothing here blocks or allocates per cycle; a full ring drops the row and
counts it. The writer is a separate interpreter started with ``subprocess`` (never ``fork``:
the loop process may already run threads), so an MCAP chunk close never holds the loop's GIL.
With ``live`` the writer process also serves the log's channels to Foxglove clients; the
loop's side does not change (``umac_ctrl.logs.writer``).
"""

from __future__ import annotations

import logging
import os
import pickle
import selectors
import subprocess
import sys
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from umac_ctrl.logs import schemas
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.handoff import WriterInit
from umac_ctrl.logs.live_address import LiveAddress
from umac_ctrl.logs.ring import Ring
from umac_ctrl.logs.sample import SampleLayout
from umac_ctrl.runtime.affinity import allowed_cpus, pin_process

_log = logging.getLogger(__name__)

MESSAGE_SLOTS = 256
MESSAGE_SLOT_BYTES = 64 * 1024
EVENT_TEXT_MAX = 4096  # characters; longer event texts are cut (and say so)


@dataclass(frozen=True)
class CloseResult:
    """How a log ended. ``complete`` is False when the writer died or had to be killed, in
    which case ``problem`` says what happened and the file needs ``umac-ctrl log repair``."""

    path: Path
    complete: bool
    cycles: int
    drops: int
    problem: str | None = None


def _level(level: int | str) -> int:
    if isinstance(level, str):
        if level.lower() not in schemas.LEVELS:
            raise ValueError(f"event level must be one of {sorted(schemas.LEVELS)}, got {level!r}")
        return schemas.LEVELS[level.lower()]
    if isinstance(level, bool) or not isinstance(level, int) or not 1 <= level <= 5:
        raise ValueError(f"event level must be an int 1..5, got {level!r}")
    return level


class RunLogger:
    """Logs one run to an MCAP file through a writer process. Create with ``start``."""

    def __init__(self, *, path: Path, layout: SampleLayout, samples: Ring, messages: Ring,
                 process: subprocess.Popen, clock: Callable[[], float], start_ns: int,
                 clock0: float, live_url: str | None = None) -> None:
        self.path = path
        self.live_url = live_url  # ws:// URL the writer serves the channels on, or None
        self.layout = layout
        self._samples = samples
        self._messages = messages
        self._process = process
        self._clock = clock
        self._start_ns = start_ns
        self._clock0 = clock0
        self._row = np.zeros(layout.width)
        self._committed = 0
        self._result: CloseResult | None = None

    @classmethod
    def start(cls, path: str | os.PathLike[str], *, n_joints: int, joint_names: list[str],
              metadata: Mapping[str, str], attachments: Mapping[str, bytes] | None = None,
              queue_size: int = 8192, flush_interval_s: float = 0.5,
              chunk_size: int = 1 << 20, clock: Callable[[], float] = time.monotonic,
              start_timeout_s: float = 30.0, live: LiveAddress | None = None) -> RunLogger:
        """Start the writer process on a new log at ``path`` and return the logger.

        ``metadata`` becomes the MCAP metadata record ``run`` (see ``umac_ctrl.logs.meta``
        for the keys replay and report read); ``attachments`` are stored as files (e.g. the
        downloaded PMAC programs). ``queue_size`` rows are buffered; the writer flushes at
        least every ``flush_interval_s``. ``clock`` (seconds) times events; rows carry their own
        ``t_wall``, seconds since the run's start. ``live``: where the writer also serves the
        channels over the Foxglove WebSocket protocol (needs the SDK; port 0 picks a free one,
        ``live_url`` says which). Raises LogError if the log cannot be created or served.
        """
        path = Path(path)
        if len(joint_names) != n_joints:
            raise ValueError(f"{len(joint_names)} joint names for {n_joints} joints")
        if path.exists():
            raise LogError(f"{path}: log file exists; refusing to overwrite it")
        if queue_size < 1 or flush_interval_s <= 0 or chunk_size < 1:
            raise ValueError("queue_size, flush_interval_s and chunk_size must be positive")
        bad = [k for k, v in metadata.items() if not (isinstance(k, str) and isinstance(v, str))]
        if bad:
            raise ValueError(f"metadata values must be str (keys {bad})")
        layout = SampleLayout(n_joints)
        samples = Ring.create(queue_size, layout.width * 8)
        messages = Ring.create(MESSAGE_SLOTS, MESSAGE_SLOT_BYTES)
        start_ns, clock0 = time.time_ns(), clock()
        init = WriterInit(
            path=str(path), n_joints=n_joints, joint_names=list(joint_names),
            metadata=dict(metadata), attachments=dict(attachments or {}), chunk_size=chunk_size,
            flush_interval_s=flush_interval_s, start_ns=start_ns,
            clock_name=getattr(clock, "__qualname__", repr(clock)), producer_pid=os.getpid(),
            samples=samples.spec, messages=messages.spec,
            live=None if live is None else (live.host, live.port))
        try:
            process, live_url = _spawn_writer(init, start_timeout_s)
        except BaseException:
            samples.close()
            messages.close()
            raise
        return cls(path=path, layout=layout, samples=samples, messages=messages,
                   process=process, clock=clock, start_ns=start_ns, clock0=clock0,
                   live_url=live_url)

    def keep_off_cpu(self, cpu: int) -> None:
        """Keep the writer process off ``cpu``, the loop's: its bursts of encoding then never
        stand between the loop and the CPU. Raises OSError if refused or no CPU is left."""
        pid = self._process.pid
        pin_process(pid, allowed_cpus(pid) - {cpu})

    # ---- the loop's per-cycle calls -------------------------------------------------------------

    def row(self) -> np.ndarray:
        """The row to fill for this cycle (the same preallocated array every cycle)."""
        return self._row

    def commit(self) -> bool:
        """Hand the row to the writer. Never blocks; False if the queue was full (the row is
        dropped and counted) or the logger is closed."""
        if self._result is not None:
            return False
        self._committed += 1
        return self._samples.put_row(self._row)

    # ---- occasional calls ------------------------------------------------------------------------

    def event(self, level: int | str, text: str, *, name: str = "umac_ctrl") -> bool:
        """Log a foxglove.Log-shaped event (level 1..5 or debug|info|warning|error|fatal).
        Never blocks; False if the event queue was full (counted) or the logger is closed."""
        lvl = _level(level)
        if self._result is not None:
            return False
        if len(text) > EVENT_TEXT_MAX:
            text = text[:EVENT_TEXT_MAX] + f"… [{len(text) - EVENT_TEXT_MAX} characters cut]"
        caller = sys._getframe(1)
        return self._messages.put_bytes(pickle.dumps({
            "kind": "event", "level": lvl, "text": text, "name": name,
            "file": caller.f_code.co_filename, "line": caller.f_lineno, "time_ns": self._now_ns(),
        }))

    def loop_stats(self, stats: Mapping[str, Any]) -> bool:
        """Log the loop's statistics dict on /loop/stats (JSON-able values; non-finite floats
        allowed). Never blocks; False if the queue was full or the logger is closed."""
        if self._result is not None:
            return False
        data = schemas.dumps(dict(stats))
        return self._messages.put_bytes(pickle.dumps(
            {"kind": "stats", "data": data, "time_ns": self._now_ns()}))

    @property
    def committed(self) -> int:
        """Rows committed so far (including dropped ones)."""
        return self._committed

    @property
    def dropped(self) -> int:
        """Rows dropped because the queue was full."""
        return self._samples.dropped if self._result is None else self._result.drops

    @property
    def writer_pid(self) -> int:
        """Process id of the writer process."""
        return self._process.pid

    def _now_ns(self) -> int:
        return self._start_ns + max(0, round((self._clock() - self._clock0) * 1e9))

    # ---- the end -------------------------------------------------------------------------------

    def close(self, stop_reason: str, summary: Mapping[str, Any] | None = None, *,
              timeout_s: float = 10.0) -> CloseResult:
        """End the log: the writer drains every committed row, writes a stop event and the
        ``run_summary`` metadata (stop_reason, cycles, drops, and each ``summary`` item as
        JSON), and finishes the file. Idempotent; never raises for a dead or stuck writer and
        never waits longer than about ``timeout_s`` + 2 s: the problem is in the result."""
        if self._result is not None:
            return self._result
        deadline = time.monotonic() + timeout_s
        problem = None
        drops = self._samples.dropped
        if self._process.poll() is not None:
            problem = f"log writer exited early (status {self._process.returncode})"
        else:
            msg = {"kind": "close", "reason": str(stop_reason), "summary": _summary(summary)}
            payload = pickle.dumps(msg)
            if len(payload) > MESSAGE_SLOT_BYTES - 8:
                msg["summary"] = {"summary_error": f"summary too large to log ({len(payload)} B)"}
                payload = pickle.dumps(msg)
            while not self._messages.has_room() and time.monotonic() < deadline:
                if self._process.poll() is not None:
                    break
                time.sleep(0.005)
            self._messages.put_bytes(payload)
            problem = self._wait_writer(deadline)
        self._samples.close()
        self._messages.close()
        if problem:
            problem += f"; {self.path} is incomplete: run `umac-ctrl log repair {self.path}`"
            _log.error(problem)
        self._result = CloseResult(self.path, problem is None, self._committed, drops, problem)
        return self._result

    def _wait_writer(self, deadline: float) -> str | None:
        try:
            status = self._process.wait(max(0.0, deadline - time.monotonic()))
        except subprocess.TimeoutExpired:
            self._process.terminate()  # the writer finishes the file on SIGTERM if it can
            try:
                self._process.wait(1.0)
                return "log writer did not finish in time and was terminated"
            except subprocess.TimeoutExpired:
                self._process.kill()
                self._process.wait(1.0)
                return "log writer did not finish in time and was killed"
        return None if status == 0 else f"log writer exited with status {status}"

    def __enter__(self) -> RunLogger:
        return self

    def __exit__(self, exc_type, exc, tb) -> None:
        self.close("completed" if exc is None else f"{exc_type.__name__}: {exc}")


def _summary(summary: Mapping[str, Any] | None) -> dict[str, str]:
    """Each summary item as JSON text (str items as they are); never raises, since close runs
    on every exit path: an item that is not JSON-able is logged as the reason why."""
    out = {}
    for key, value in (summary or {}).items():
        try:
            out[str(key)] = value if isinstance(value, str) else schemas.dumps(value).decode()
        except (TypeError, ValueError) as exc:
            out[str(key)] = schemas.dumps({"unloggable": f"{type(value).__name__}: {exc}"}).decode()
    return out


def _spawn_writer(init: WriterInit, timeout_s: float) -> tuple[subprocess.Popen, str | None]:
    """Start ``python -m umac_ctrl.logs.writer``, send ``init``, wait for its ready line
    (``ready``, or ``ready URL`` when it serves live); return the process and that URL."""
    env = dict(os.environ)
    # The child must import this very umac_ctrl, even from an uninstalled checkout.
    src = str(Path(__file__).resolve().parents[2])
    env["PYTHONPATH"] = os.pathsep.join(p for p in (src, env.get("PYTHONPATH")) if p)
    process = subprocess.Popen(
        [sys.executable, "-m", "umac_ctrl.logs.writer"], stdin=subprocess.PIPE,
        stdout=subprocess.PIPE, pass_fds=(init.samples.fd, init.messages.fd), env=env,
        start_new_session=True)  # terminal signals go to the loop, which closes the log
    try:
        assert process.stdin is not None and process.stdout is not None
        process.stdin.write(pickle.dumps(init))
        process.stdin.close()
        line = _read_line(process.stdout, timeout_s)
        word, _, live_url = line.partition(" ")
        if word != "ready":
            raise LogError(f"{init.path}: cannot start the log writer: "
                           f"{line.removeprefix('error: ') or 'it exited'}")
    except BaseException:
        if process.poll() is None:
            process.kill()
        process.wait()
        raise
    finally:
        process.stdout.close()
    return process, live_url or None


def _read_line(stream, timeout_s: float) -> str:
    with selectors.DefaultSelector() as sel:
        sel.register(stream, selectors.EVENT_READ)
        if not sel.select(timeout_s):
            return f"error: no answer within {timeout_s} s"
    return stream.readline().decode(errors="replace").strip()
