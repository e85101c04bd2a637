"""The emulated Turbo PMAC2 / UMAC: a controller that host software talks to like the real one.

``Emulator`` serialises every access to the controller core with one lock, so the servo
clock, the network servers and in-process callers may share it. Two clocks:

- stepped (``realtime=False``): nothing happens between calls; ``advance(seconds)`` or
  ``advance_ticks(n)`` runs servo ticks back to back — deterministic for a given seed.
  ``advance`` carries the fraction of a tick it could not run to the next call, so the
  ticks follow the total time advanced (1000 steps of 1 ms run one second's ticks).
- real time (``start()``/``stop()``): servo ticks follow the wall clock with absolute
  deadlines. ``sync()`` runs the ticks due by now and says when the next one is due; either
  the emulator's own servo thread calls it (``start()``), or the thread that serves the host
  links does (``start(thread=False)``, hil_sim.servers), between requests, so that a request
  never waits for another thread. Every access runs the ticks due first, so a reply reflects
  the servo state at the request's arrival, as on a PMAC. Ticks may also be run before their
  deadlines (``run_ahead``); an access that comes before the last one's deadline waits for it,
  so no reply shows a tick before its time. A sync that finds more than
  ``MAX_CATCHUP`` ticks overdue (beyond those it deferred) skips them and counts them in
  ``missed_ticks``. A tick that raises is counted in ``servo_errors`` (and logged in the
  snapshot's events) and the clock keeps running. Quiescent ticks (below) are cheap and
  change nothing to see, so they are caught up for ``IDLE_CATCHUP_S``.

While the controller is quiescent (every motor killed, no PLC or motion program running) a tick
changes nothing a host can see but the time, which every access catches up on; ``sync(defer=
True)`` then lets ticks wait up to ``IDLE_BATCH_S`` and runs them in one batch, in emulator
time exactly as one by one.
"""

from __future__ import annotations

import contextlib
import math
import threading
import time
from collections.abc import Iterator, Sequence
from dataclasses import dataclass
from typing import Any

from hil_sim.core import Core
from hil_sim.ethernet import EthernetSession
from hil_sim.framing import frame_reply, frame_unsolicited
from hil_sim.interpreter import Port
from hil_sim.state import MotorMode
from umac_ctrl.pmac.wire import CR, LF, Ctrl

MAX_CATCHUP = 8
IDLE_BATCH_S = 0.01  # how long quiescent ticks may wait to run in one batch
IDLE_CATCHUP_S = 0.1  # how far late quiescent ticks (cheap, nothing to see) are still run
MAX_SERIAL_LINE = 1024
_IMMEDIATE = frozenset(int(c) for c in Ctrl)


class SerialSession:
    """The RS-232 port: CR-terminated lines, control characters acted on at once."""

    def __init__(self, core: Core) -> None:
        self.core = core
        self.port = Port()
        self.line = bytearray()

    def feed(self, data: bytes) -> bytes:
        """Bytes from the host in, the controller's bytes out (framed per I3/I6)."""
        out = bytearray()
        iv = self.core.state.ivars
        for b in data:
            if b == CR:
                text = self.line.decode("latin-1")
                self.line.clear()
                lines, error = self.core.run_line(self.port, text)
                out += frame_reply(lines, error, int(iv.get(3, 1)), int(iv.get(6, 1)))
            elif b in _IMMEDIATE:
                if b == Ctrl.CANCEL:
                    self.line.clear()
                    out.clear()
                lines = self.core.interpreter.run_control(self.port, b)
                out += frame_reply(lines, None, int(iv.get(3, 1)), int(iv.get(6, 1)))
            elif b == LF or b < 0x20:
                continue  # other control bytes are ignored
            elif len(self.line) < MAX_SERIAL_LINE:
                self.line.append(b)
        return bytes(out)

    def unsolicited(self) -> bytes:
        """Lines programs sent (SEND/CMD output) since the last call, framed per I64."""
        i64 = int(self.core.state.ivars.get(64, 0))
        out = bytearray()
        while self.core.unsolicited:
            out += frame_unsolicited(self.core.unsolicited.popleft(), i64)
        return bytes(out)


@dataclass
class _Clock:
    """The real-time servo clock: tick k (from 1) is due at ``t0 + k · period``."""

    t0: float
    period: float
    done: int = 0  # ticks accounted for (run or skipped)
    deferred: int = 0  # ticks the last sync let wait (quiescent batch)
    idle: bool = False  # quiescent at the last sync: its late ticks are cheap to catch up


def quiescent(core: Core) -> bool:
    """Whether a servo tick can change nothing a host sees but the time: every motor killed
    (brakes on, outputs 0), no PLC and no motion program running."""
    st = core.state
    return (
        not core.plc_runners
        and all(m.mode is MotorMode.KILLED for m in st.motors.values())
        and not any(cs.running for cs in st.cs.values())
    )


class Emulator:
    """The emulated controller: Ethernet and serial front ends, clocks, and inspection."""

    def __init__(
        self,
        machine: Any,
        plant: Any,
        *,
        realtime: bool,
        seed: int | None = None,
        q0: Sequence[float] | None = None,
        dq0: Sequence[float] | None = None,
    ) -> None:
        self.core = Core(machine, plant, seed=seed, q0=q0, dq0=dq0)
        self.realtime = realtime
        self.lock = threading.RLock()
        self.missed_ticks = 0
        self.late_wakeups = 0
        self.servo_errors = 0
        self.waits_for_ticks_ahead = 0
        # Ticks owed to (> 0) or run ahead of (< 0) the time advance() was given, |x| <= 0.5.
        self._tick_carry = 0.0
        self._default_session = EthernetSession(self.core)
        self._serial = SerialSession(self.core)
        self._clock: _Clock | None = None
        self._thread: threading.Thread | None = None
        self._stop = threading.Event()

    # ------------------------------------------------------------------ host protocol
    def ethernet_session(self) -> EthernetSession:
        """A new Ethernet session (one per TCP connection / UDP peer)."""
        return EthernetSession(self.core)

    def serial_session(self) -> SerialSession:
        """A new serial session (one per serial port)."""
        return SerialSession(self.core)

    def handle_request(self, packet: bytes) -> bytes:
        """One Ethernet request packet in, the raw reply bytes out (the default session)."""
        return self.handle_on(self._default_session, packet)

    def handle_on(self, session: EthernetSession, packet: bytes,
                  arrived: float | None = None) -> bytes:
        """One Ethernet request packet on ``session``, answered from the servo state at
        ``arrived`` (``time.monotonic()``; default now): the ticks due by then run first, any
        due since wait for the next call (hil_sim.stamps)."""
        with self.lock:  # _now(), written out: this is every cycle's path
            self._run_due(arrived)
            return session.handle(packet)

    def serial_feed(self, data: bytes, session: SerialSession | None = None) -> bytes:
        """Serial bytes in, reply bytes out (the built-in serial port unless ``session``)."""
        s = self._serial if session is None else session
        with self._now():
            return s.feed(data)

    def command(self, line: str) -> bytes:
        """Run one command line on the default session; the framed reply (for tools/tests)."""
        return self.commands([line])[0]

    def commands(self, lines: list[str]) -> list[bytes]:
        """Run command lines back to back, no other port's line between them; their replies.

        Stops at the first line the controller refuses: its error reply is the last one.
        The open buffer is the controller's, not the port's (as on the PMAC): a PLC
        downloaded line by line while a host is talking would take in the host's lines too.
        """
        with self._now():
            iv = self.core.state.ivars
            replies = []
            for line in lines:
                out, error = self.core.run_line(self._default_session.port, line)
                replies.append(frame_reply(out, error, int(iv.get(3, 1)), int(iv.get(6, 1))))
                if error is not None:
                    break
            return replies

    # ------------------------------------------------------------------ clocks
    @property
    def servo_hz(self) -> float:
        return self.core.servo_hz

    @property
    def ticks(self) -> int:
        return self.core.state.ticks

    @property
    def time(self) -> float:
        """Emulated time in seconds (servo ticks / servo clock)."""
        return self.core.state.ticks / self.core.servo_hz

    def advance(self, seconds: float) -> int:
        """Stepped mode: run the servo ticks due in the next ``seconds``; returns how many.

        Each call runs the nearest whole number of ticks to the time owed, which includes the
        remainder of earlier calls, so the total stays within half a tick of the total time.
        """
        if not seconds >= 0:
            raise ValueError(f"cannot step backwards (or by {seconds!r} s)")
        due = seconds * self.core.servo_hz + self._tick_carry
        n = round(due)
        self.advance_ticks(n)
        self._tick_carry = due - n
        return n

    def advance_ticks(self, n: int) -> None:
        """Stepped mode: run ``n`` servo ticks back to back."""
        if self.realtime:
            raise RuntimeError("advance() is for stepped mode; this emulator runs in real time")
        if n < 0:
            raise ValueError("cannot step backwards")
        with self.lock:
            tick = self.core.tick
            for _ in range(n):
                tick()

    def start(self, *, thread: bool = True) -> None:
        """Real-time mode: start the servo clock, driven by a servo thread of its own or, with
        ``thread=False``, by whoever calls ``sync()`` (hil_sim.servers, between requests)."""
        if not self.realtime:
            raise RuntimeError("start() is for real-time mode; use advance() when stepped")
        with self.lock:
            if self._clock is None:
                self._clock = _Clock(time.monotonic(), 1.0 / self.core.servo_hz)
        if thread and self._thread is None:
            self._stop.clear()
            self._thread = threading.Thread(target=self._servo_loop, name="pmac-servo", daemon=True)
            self._thread.start()

    def stop(self) -> None:
        """Stop the servo clock and its thread (idempotent)."""
        if self._thread is not None:
            self._stop.set()
            self._thread.join()
            self._thread = None
        with self.lock:
            self._clock = None

    def sync(self, *, defer: bool = False) -> float:
        """Run the servo ticks due by now; returns when (``time.monotonic()``) to call again,
        inf when the clock is not running. ``defer``: the caller runs every host request
        through this emulator, so quiescent ticks may wait for a batch (module docstring)."""
        with self.lock:
            self._run_due(access=False)
            c = self._clock
            if c is None:
                return math.inf
            c.idle = quiescent(self.core)
            c.deferred = round(IDLE_BATCH_S / c.period) if defer and c.idle else 0
            return c.t0 + (c.done + 1 + c.deferred) * c.period

    def ticks_due_before(self, t: float) -> int:
        """How many ticks of the real-time clock are due before ``time.monotonic()`` ``t``
        and not yet run (0 when the clock is not running)."""
        c = self._clock
        if c is None:
            return 0
        return max(0, math.ceil((t - c.t0) / c.period) - 1 - c.done)

    def step_ahead(self, ticks: int) -> None:
        """Integrate the plant of the next ``ticks`` servo ticks now, with the outputs as
        they are (``Core.step_ahead``): a tick then takes the result instead of integrating,
        the same bits. Only when the work is done changes; hil_sim.servers does it right
        after a reply, for the ticks due before the next request is expected."""
        with self.lock:
            self.core.step_ahead(ticks)

    @contextlib.contextmanager
    def _now(self) -> Iterator[None]:
        """The lock, with the servo state brought up to now (a PMAC answers from its present
        state, whatever thread drives the clock)."""
        with self.lock:
            self._run_due()
            yield

    def _run_due(self, until: float | None = None, *, access: bool = True) -> None:
        """Run the ticks due by ``until`` (``time.monotonic()``; default now). An ``access``
        (anything but the clock's own sync) that finds ticks run ahead of ``until`` waits for
        the last one's deadline instead (run_ahead)."""
        c = self._clock
        if c is None:
            return
        due = int(((time.monotonic() if until is None else until) - c.t0) / c.period) - c.done
        if due <= 0:
            if due < 0 and access:
                self._await_ticks_run_ahead(c)
            return
        catchup = MAX_CATCHUP + (round(IDLE_CATCHUP_S / c.period) if c.idle else 0)
        run = min(due, catchup + c.deferred)
        if due > 1 + c.deferred:
            self.late_wakeups += 1
        self._run_ticks(run)
        c.done += due  # absolute deadlines: skipped ticks are not made up later
        self.missed_ticks += due - run
        c.deferred = max(0, c.deferred - due)

    def _run_ticks(self, n: int) -> None:
        tick = self.core.tick
        for _ in range(n):
            try:
                tick()
            except Exception as exc:
                # A failing tick (a broken plant state) is recorded, not fatal: hosts must
                # still reach the controller to see it and kill it.
                self.servo_errors += 1
                self.core.events.append(f"servo tick failed: {exc!r}")

    def run_ahead(self, until: float) -> int:
        """Run now the ticks due before ``time.monotonic()`` ``until`` (at most
        ``MAX_CATCHUP``), ahead of their deadlines; returns how many ran.

        A tick computes the same whenever it runs: its inputs are the servo state and the
        host's last writes, not the wall clock. What a host could tell is a reply from a tick's
        state before its deadline, so none is given: an access that comes before the deadline
        of the last tick run waits for it, and is answered as if it had come then
        (``waits_for_ticks_ahead`` counts them). hil_sim.servers runs ahead, beside its host,
        the ticks due before the host's next request can come.
        """
        with self.lock:
            c = self._clock
            if c is None:
                return 0
            n = min(self.ticks_due_before(until), MAX_CATCHUP)
            self._run_ticks(n)
            c.done += n
            c.deferred = max(0, c.deferred - n)
            return n

    def _await_ticks_run_ahead(self, c: _Clock) -> None:
        """Hold an access until the deadline of the last tick run (run_ahead): at most the
        span the ticks were run ahead by, a few hundred microseconds, so it spins."""
        deadline = c.t0 + c.done * c.period
        if c.done and time.monotonic() < deadline:
            self.waits_for_ticks_ahead += 1
            while time.monotonic() < deadline:
                pass

    def _servo_loop(self) -> None:
        stop = self._stop
        while not stop.is_set():
            delay = self.sync() - time.monotonic()
            if delay > 0:
                stop.wait(delay)

    # ------------------------------------------------------------------ inspection
    def motor(self, n: int) -> dict[str, Any]:
        """Motor ``n``'s state: mode, killed, open_loop, output_pct, counts, velocity, …"""
        with self._now():
            return self.core.describe_motor(n)

    def get_var(self, letter: str, n: int) -> float:
        """An I, P or M variable (Q of coordinate system 1)."""
        with self._now():
            return self.core.interpreter.get_var(Port(), letter.upper(), n)

    def set_var(self, letter: str, n: int, value: float) -> None:
        with self._now():
            self.core.interpreter.set_var(Port(), letter.upper(), n, float(value))

    def plc_running(self, n: int) -> bool:
        with self._now():
            return self.core.plc_running(n)

    def push(self, joint: int, force: float) -> None:
        """Apply a constant external force (N or N·m) on joint index ``joint`` (0-based)."""
        with self._now():
            self.core.wired.external[joint] = float(force)

    def offset(self, joint: int, delta: float) -> None:
        """Displace joint index ``joint`` by ``delta`` joint units at once."""
        with self._now():
            self.core.wired.offset(joint, delta)

    def snapshot(self, p_vars: Sequence[int] = ()) -> dict[str, Any]:
        """A JSON-able picture of the controller for tests and the control socket."""
        with self._now():
            core = self.core
            motors = [core.describe_motor(n) for n in sorted(core.state.motors)]
            return {
                "time": self.time,
                "ticks": core.state.ticks,
                "missed_ticks": self.missed_ticks,
                "late_wakeups": self.late_wakeups,
                "servo_errors": self.servo_errors,
                "waits_for_ticks_ahead": self.waits_for_ticks_ahead,
                "motors": motors,
                "all_killed": all(m["killed"] for m in motors if m["wired"]),
                "plcs": sorted(core.plc_runners),
                "programs_running": [n for n, cs in core.state.cs.items() if cs.running],
                "p": {str(n): core.state.p[n] for n in p_vars},
                "q": core.wired.sim.x[: len(core.wired.motors)],
                "events": list(core.events),
            }
