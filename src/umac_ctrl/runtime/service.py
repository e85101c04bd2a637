"""The control service: start-up checks, the fixed-rate loop, and a safe stop on every path.

``ControlService(...).run()`` walks the lifecycle ``disconnected → connected → armed →
running → stopping → stopped``. Whatever ends the run — the end of the trajectory, a
supervisor abort, a refused start-up check, an exception, SIGINT or SIGTERM — goes through
:meth:`ControlService._stop`, which kills every motor and closes the log with the reason.

Communication failures during the run are counted, not fatal: the cycle is not controlled
(no fresh measurement, so the controller is not stepped and its state does not integrate
stale data) and the outputs of the last good cycle are sent again with the next exchange.
Holding rather than zeroing is deliberate: the sliders carry the load against gravity, and a
zero output for a few milliseconds would let them drop. After ``safety.max_comm_failures``
consecutive failures the supervisor aborts, and the PMAC's watchdog PLC kills the motors by
itself if even the kill command cannot get through.

Each cycle line reads the amplifier-enabled bits before it writes the outputs: a motor the
controller killed on its own (a PLC's CMD^K, a terminal's ^K, the watchdog) ends the run at
once, so the loop never keeps re-enabling it with ``#nO``.
"""

from __future__ import annotations

import math
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from umac_ctrl.errors import UsageError
from umac_ctrl.pmac import commands
from umac_ctrl.pmac.errors import GuardError, PmacCommError, PmacError
from umac_ctrl.pmac.exchange import CycleExchange
from umac_ctrl.pmac.wire import I10_NUMERATOR
from umac_ctrl.runtime.clock import Clock
from umac_ctrl.runtime.cycle import ControlCycle
from umac_ctrl.runtime.lifecycle import Lifecycle, State, StopSignals
from umac_ctrl.runtime.realtime import RealtimeOptions, RealtimeSetup, apply_realtime
from umac_ctrl.runtime.scheduler import Scheduler
from umac_ctrl.runtime.stats import LoopStats
from umac_ctrl.runtime.supervisor import Abort, Supervisor
from umac_ctrl.runtime.tracking import RunningMetrics

EMULATED_MARK = "EMULATED"
# First motor status word (docs/PMAC.md "Memory map facts"): amplifier enabled, open loop.
STATUS_AMP_ENABLED = 1 << 19
STATUS_OPEN_LOOP = 1 << 18
NO_BUFFER_ERROR = 15  # ERR015: not pointing to a valid program buffer
# The stop path's kills (^K, then #nK per motor) are safe to repeat: each is sent up to
# KILL_ATTEMPTS times until acknowledged, with replies awaited at most KILL_TIMEOUT_S each,
# and no new attempt starts after KILL_BUDGET_S — a dead link must not hold up the stop.
KILL_ATTEMPTS = 3
KILL_TIMEOUT_S = 0.05
KILL_BUDGET_S = 1.0
_VERSION = re.compile(r"\d+\.\d+")


def _line_ahead(xch: CycleExchange, outputs_pct: np.ndarray, heartbeat: int) -> str | None:
    """The request line of cycle ``heartbeat`` written now, or None where the guard refuses the
    outputs: then the exchange writes the line at its deadline and refuses it there."""
    try:
        return xch.encode(outputs_pct, heartbeat)
    except GuardError:
        return None


class StartupError(Exception):
    """A start-up check failed: the run never reached ``running`` (exit code 1)."""


class TargetMismatch(UsageError):
    """The controller is not the kind this command drives (``run`` vs ``dry-run``)."""


@dataclass
class RunResult:
    """What a run did, for the final table, the JSON output and the exit code."""

    controller: str
    stop_reason: str
    completed: bool
    aborted: bool
    abort_cause: str | None = None
    joints: list[dict] = field(default_factory=list)
    loop: dict = field(default_factory=dict)
    realtime: dict = field(default_factory=lambda: {"applied": [], "refused": []})
    log: Path | None = None
    identity: str = ""

    @property
    def exit_code(self) -> int:
        """0 when the run completed, 1 when it failed, was aborted or interrupted."""
        return 0 if self.completed else 1

    @property
    def diverged(self) -> bool:
        """True when the state or output went non-finite, or an RMSE is not finite."""
        return self.abort_cause in ("non_finite_state", "non_finite_output") or any(
            not math.isfinite(j["rmse"]) for j in self.joints
        )


class ControlService:
    """One run of the controller against a PMAC (real or emulated).

    ``pmac`` is an open ``umac_ctrl.pmac.Pmac``; ``logger`` a started ``RunLogger`` or None
    (logging disabled); ``clock`` the loop's clock (wall or virtual); ``expect_emulator``
    whether the controller's TYPE must (dry-run) or must not (run) say EMULATED; ``duration``
    the run length in seconds (the trajectory's by default); ``realtime`` whether to apply the
    loop.realtime measures (not for stepped runs); ``on_stats`` a callback given the loop
    statistics once a second; ``watchdog`` the preprocessed watchdog PLC lines to download
    (None: safety.download_watchdog is off and the PLC is expected on the controller).
    """

    def __init__(
        self,
        cfg,
        pmac,
        controller,
        trajectory,
        *,
        clock: Clock,
        logger=None,
        expect_emulator: bool,
        duration: float | None = None,
        realtime: bool = True,
        on_stats: Callable[[dict], None] | None = None,
        watchdog=None,
    ) -> None:
        self.cfg = cfg
        self.pmac = pmac
        self.controller = controller
        self.trajectory = trajectory
        self.clock = clock
        self.logger = logger
        self.expect_emulator = expect_emulator
        self.duration = trajectory.duration if duration is None else min(duration,
                                                                         trajectory.duration)
        self.realtime = realtime
        self.on_stats = on_stats
        self.watchdog = watchdog
        self.lifecycle = Lifecycle()
        self.supervisor = Supervisor.from_config(cfg)
        joints = cfg.machine.joints
        self.motors = [j.motor for j in joints]
        self.names = [j.name for j in joints]
        self.scheduler = Scheduler.at_rate(cfg.loop.rate_hz, clock)
        self.dt = self.scheduler.period_ns * 1e-9  # cycle k runs at nominal time k·dt
        self.n_cycles = round(self.duration / self.dt)
        self.stats = LoopStats(self.scheduler.period_ns)
        self.exchange = CycleExchange(
            self.motors, cfg.safety.heartbeat_var, cfg.safety.heartbeat_echo_var
        )
        self.servo_hz = 0.0
        self.identity = ""
        self.cycle: ControlCycle | None = None
        self._rt = RealtimeSetup()
        tr = cfg.trajectory
        self.tracking = RunningMetrics(self.names, tr.t_ss, tuple(tr.tank_window),
                                       tr.convergence_threshold)

    # ------------------------------------------------------------------ lifecycle steps

    def connect(self) -> None:
        """disconnected → connected: a plausible controller of the expected kind."""
        self._set_framing()
        ident = self.pmac.identify()
        if not _VERSION.match(str(ident.version)) or int(ident.cid) <= 0:
            raise StartupError(f"implausible controller identity: VER {ident.version!r}, "
                               f"CID {ident.cid!r}")
        emulated = EMULATED_MARK in str(ident.type).upper()
        if emulated and not self.expect_emulator:
            raise TargetMismatch(f"the controller is an emulator (TYPE {ident.type!r}); "
                                 "use `umac-ctrl dry-run` for the emulator")
        if not emulated and self.expect_emulator:
            raise TargetMismatch(f"the controller is not an emulator (TYPE {ident.type!r}); "
                                 "dry-run refuses real hardware, use `umac-ctrl run`")
        i10 = float(self.pmac.get_var("I", 10))
        if not i10 > 0:
            raise StartupError(f"implausible servo period I10 = {i10!r}")
        # I10 = 8388608 / servo-kHz (docs/PMAC.md "Clocks and scaling")
        self.servo_hz = I10_NUMERATOR * 1000.0 / i10
        self.identity = f"VER {ident.version} CID {ident.cid} TYPE {ident.type}"
        self.lifecycle.advance(State.CONNECTED)
        self._event(2, f"connected: {self.identity}, servo {self.servo_hz:.1f} Hz")

    def arm(self) -> None:
        """connected → armed: pose safe, motors closed loop at zero output, watchdog running.

        The watchdog PLC is disabled first — one that tripped in an earlier run kills the
        motors on every scan until re-armed — and enabled last: from then on the heartbeat must
        advance within safety.watchdog_timeout_ms, so everything slow (buffers, gc.collect of
        the real-time set-up, the checks) happens before it.
        """
        self._check_pose()
        safety = self.cfg.safety
        self.pmac.command(commands.disable_plc(safety.watchdog_plc))
        for cmd in self.exchange.setup_commands():
            self.pmac.command(cmd)
        self.cycle = ControlCycle(
            self.controller, self.trajectory, self.supervisor,
            np.array([j.counts_per_unit for j in self.cfg.machine.joints]),
            np.array([j.output_scale for j in self.cfg.machine.joints]),
            self.servo_hz,
        )
        # About a second of sampling here (the 26-s cycle) instead of several µs every cycle.
        self.cycle.tabulate_reference(self.n_cycles, self.dt)
        for motor in self.motors:
            self.pmac.command(commands.enable(motor))
        self._check_motors_closed_loop()
        # Both to −1, so that the first heartbeat (0) is a change the PLC sees and an echo from
        # an earlier run can never pass for a fresh one (Supervisor.check_echo).
        self.pmac.set_var("P", safety.heartbeat_var, -1)
        self.pmac.set_var("P", safety.heartbeat_echo_var, -1)
        self._prepare_watchdog()
        if self.realtime:
            self._rt = apply_realtime(RealtimeOptions.from_config(self.cfg.loop.realtime))
            self._keep_writer_off(self._rt)
            for refused in self._rt.refused:
                self._event(3, f"real-time measure refused: {refused}")
        self.pmac.command(commands.enable_plc(safety.watchdog_plc))
        if not self.pmac.plc_enabled(safety.watchdog_plc):
            raise StartupError(f"watchdog PLC {safety.watchdog_plc} is not running")
        self.lifecycle.advance(State.ARMED)

    def start(self) -> None:
        """armed → running; the first exchange follows at once."""
        self.lifecycle.advance(State.RUNNING)

    # ------------------------------------------------------------------ the run

    def run(self) -> RunResult:
        """The whole run; never raises for a failure that the stop path can handle."""
        reason = "completed"
        completed = aborted = False
        cause = None
        with StopSignals() as signals:
            try:
                self.connect()
                self.arm()
                self.start()
                abort = self._loop(signals)
                if abort is not None:
                    reason, aborted, cause = f"abort: {abort}", True, abort.cause.value
                elif signals.received is not None:
                    reason = f"signal {signals.received.name}"
                else:
                    completed = True
            except TargetMismatch:
                self._stop("refused: wrong target")
                raise
            except StartupError as exc:
                reason = f"start-up check failed: {exc}"
            except PmacCommError as exc:
                reason = f"communication failed in {self.lifecycle.state.value}: " \
                         f"{type(exc).__name__}: {exc}"
            except BaseException as exc:
                self._stop(f"error: {type(exc).__name__}: {exc}")
                raise
            result = RunResult(
                controller=self.controller.name,
                stop_reason=reason,
                completed=completed,
                aborted=aborted,
                abort_cause=cause,
                joints=self._metrics(),
                loop=self.stats.snapshot() if self.stats.cycles else {},
                realtime=self._rt.report(),
                identity=self.identity,
            )
            result.stop_reason = self._stop(reason, {"joints": result.joints,
                                                     "loop": result.loop})
        return result

    def _loop(self, signals: StopSignals) -> Abort | None:
        sched, stats, sup, cyc = self.scheduler, self.stats, self.supervisor, self.cycle
        tracking = self.tracking
        pmac, xch, clock, logger = self.pmac, self.exchange, self.clock, self.logger
        layout = logger.layout if logger is not None else None
        transport = pmac.transport
        dt, n_cycles = self.dt, self.n_cycles
        stats_every = max(1, round(1.0 / dt))
        motors = self.motors
        exchanges0 = transport.counters.exchanges
        next_stats = stats_every
        sched.start()
        stats.started_ns = sched.t0_ns
        abort: Abort | None = None
        # The request line of cycle k_ahead, written as soon as its outputs are known, so that
        # the exchange at the deadline begins with the send.
        line_ahead: str | None = None
        k_ahead = -1
        while True:
            late_ns = sched.wait()
            k = sched.cycle
            if k >= n_cycles:
                # Deadlines skipped past the end of the run are not missed cycles of it.
                stats.missed = n_cycles - stats.cycles
                break
            if signals.received is not None:
                stats.missed = sched.missed
                break
            t = k * dt
            t0 = clock.now_ns()
            comm_fail = False
            line = line_ahead if k_ahead == k else None
            try:
                reading = pmac.exchange(xch, cyc.pct, k, line)
            except PmacCommError as exc:
                comm_fail = True
                stats.comm_failures += 1
                abort = sup.comm_failed(exc)
            t1 = clock.now_ns()
            if not comm_fail:
                sup.comm_ok()
                cyc.measure(reading.pos_counts, reading.vel_counts)
                cyc.reference(t)
                abort = (sup.check_amps(reading.amp_enabled, motors)
                         or sup.check_echo(k, reading.echo) or cyc.control(t))
                if abort is None:
                    tracking.add(t, cyc.e)
                    if cyc.saturated:
                        stats.saturated_cycles += 1
                    line_ahead, k_ahead = _line_ahead(xch, cyc.pct, k + 1), k + 1
            t2 = clock.now_ns()
            late_us = late_ns * 1e-3
            compute_us = (t2 - t1) * 1e-3
            rtt_us = -1.0 if comm_fail else (t1 - t0) * 1e-3
            if layout is not None:
                row = logger.row()
                cyc.fill_row(row, layout)
                row[layout.cycle] = k
                row[layout.t] = t
                row[layout.t_wall] = (t0 - sched.t0_ns) * 1e-9
                row[layout.lateness_us] = late_us
                row[layout.compute_us] = compute_us
                row[layout.rtt_us] = rtt_us
                row[layout.saturated] = 0.0 if comm_fail else cyc.saturated
                row[layout.comm_fail] = float(comm_fail)
                logger.commit()
            stats.record(late_us, sched.period_ns_measured * 1e-3, compute_us, rtt_us)
            stats.missed = sched.missed
            stats.last_ns = t2
            if abort is not None:
                break
            if k >= next_stats:
                # Once a second, even when the cycle of the full second itself was skipped.
                next_stats = k - k % stats_every + stats_every
                stats.round_trips = transport.counters.exchanges - exchanges0
                snap = stats.snapshot()
                if logger is not None:
                    logger.loop_stats(snap)
                if self.on_stats is not None:
                    self.on_stats(snap)
        stats.round_trips = transport.counters.exchanges - exchanges0
        return abort

    # ------------------------------------------------------------------ helpers

    def _stop(self, reason: str, summary: dict | None = None) -> str:
        """→ stopping → stopped: kill every motor, undo real-time measures, close the log.

        A controller that was never accepted (wrong target, implausible identity) has only
        been asked who it is; it is left alone — it may be someone else's machine. Returns the
        final stop reason (it says so when even the kill could not be sent).
        """
        accepted = self.lifecycle.state is not State.DISCONNECTED
        self.lifecycle.advance(State.STOPPING)
        self._rt.restore()
        if accepted:
            reason += self._kill_motors()
        self._event(4 if reason != "completed" else 2, f"stopped: {reason}")
        if self.logger is not None:
            self.logger.close(reason, summary)
        self.lifecycle.advance(State.STOPPED)
        return reason

    def _kill_motors(self) -> str:
        """^K, then #nK for every motor, each retried until acknowledged (bounded by
        KILL_ATTEMPTS, KILL_TIMEOUT_S and KILL_BUDGET_S).

        Returns what to add to the stop reason: "" when every kill was acknowledged, else which
        were not and whether the acknowledged ones still killed every motor.
        """
        kill_all = commands.kill_all()
        pending = [kill_all] + [commands.kill(m) for m in self.motors]
        last: PmacCommError | None = None
        transport = self.pmac.transport
        timeout_s = transport.timeout_s
        transport.timeout_s = min(timeout_s, KILL_TIMEOUT_S)
        deadline = time.monotonic() + KILL_BUDGET_S
        try:
            for _ in range(KILL_ATTEMPTS):
                failed = []
                for cmd in pending:
                    try:
                        if time.monotonic() > deadline:
                            raise PmacCommError(f"out of the {KILL_BUDGET_S:g}-s kill budget")
                        self.pmac.query(cmd)
                    except PmacCommError as exc:
                        last = exc
                        failed.append(cmd)
                pending = failed
                if not pending:
                    return ""
        finally:
            transport.timeout_s = timeout_s
        unacked = (f"{', '.join(c.text for c in pending)} not acknowledged after "
                   f"{KILL_ATTEMPTS} attempts (last: {type(last).__name__}: {last})")
        if pending == [kill_all] or kill_all not in pending:
            # Every motor's own #nK got through, or ^K did.
            return f"; {unacked}, the other kills were"
        # The watchdog PLC kills the motors on its own once the heartbeat stops.
        return f"; kill failed: {unacked}, relying on the watchdog PLC"

    def _set_framing(self) -> None:
        """I3 = 2, I6 = 1, the reply format the client assumes (docs/PMAC.md), as hosts do first.

        The controller may answer this one line in its previous format, which the client cannot
        frame; then the link is flushed and every later reply is in the new format.
        """
        try:
            self.pmac.query(commands.chain([commands.set_var("I", 3, 2),
                                            commands.set_var("I", 6, 1)]))
        except PmacCommError:
            self.pmac.transport.flush()

    def _read_motors(self, items: str) -> list[str]:
        reply = self.pmac.command(commands.motor_reads(self.motors, items))
        return reply.split()

    def _check_pose(self) -> None:
        """Every joint within its limits and within max_initial_error of the reference."""
        counts = np.array([float(x) for x in self._read_motors("P")])
        cpu = np.array([j.counts_per_unit for j in self.cfg.machine.joints])
        q = counts / cpu
        q_ref, _, _ = self.trajectory.sample(0.0)
        limit = np.asarray(self.cfg.safety.max_initial_error, dtype=float)
        for i, j in enumerate(self.cfg.machine.joints):
            lo, hi = j.limits
            if not lo <= q[i] <= hi:
                raise StartupError(f"{j.name}: q = {q[i]:.6g} outside limits [{lo:g}, {hi:g}]")
            if abs(q[i] - q_ref[i]) > limit[i]:
                raise StartupError(
                    f"{j.name}: initial error {q[i] - q_ref[i]:+.6g} exceeds "
                    f"safety.max_initial_error {limit[i]:g} (q = {q[i]:.6g}, "
                    f"reference {q_ref[i]:.6g}); move the machine to the start pose first")

    def _check_motors_closed_loop(self) -> None:
        for motor, word in zip(self.motors, self._read_motors("?"), strict=True):
            first = int(word[:6], 16)
            if not first & STATUS_AMP_ENABLED or first & STATUS_OPEN_LOOP:
                raise StartupError(f"motor #{motor} did not close its loop (status {word})")

    def _keep_writer_off(self, setup: RealtimeSetup) -> None:
        """The log writer off the CPU the loop was pinned to, recorded like the other
        real-time measures."""
        if setup.cpu is None or self.logger is None:
            return
        what = f"log writer kept off CPU {setup.cpu}"
        try:
            self.logger.keep_off_cpu(setup.cpu)
        except OSError as exc:
            setup._refuse(what, exc)
            return
        setup.applied.append(what)

    def _prepare_watchdog(self) -> None:
        """Background PLCs on (I5) and the watchdog PLC downloaded if configured."""
        i5 = int(float(self.pmac.get_var("I", 5)))
        if i5 not in (2, 3):
            # Bit 1 of I5 runs the background PLCs; keep bit 0 (foreground PLCs) as it was.
            self.pmac.set_var("I", 5, i5 | 2)
            self._event(3, f"I5 was {i5}: set to {i5 | 2} so that the watchdog PLC runs")
        plc = self.cfg.safety.watchdog_plc
        if self.watchdog is not None:
            # The program re-arms itself on download (its last line clears WD_ARMED).
            self.pmac.download_lines(self.watchdog)
        elif not self._plc_listing(plc):
            raise StartupError(f"watchdog PLC {plc} is not on the controller (download "
                               "firmware_programs/watchdog.pmc or set safety.download_watchdog)")

    def _plc_listing(self, n: int) -> list[str]:
        """The lines of PLC n, empty when the controller has no such buffer (ERR015)."""
        try:
            return self.pmac.list_program("PLC", n)
        except PmacError as exc:
            if exc.code != NO_BUFFER_ERROR:
                raise
            return []

    def _event(self, level: int, text: str) -> None:
        if self.logger is not None:
            self.logger.event(level, text)

    def _metrics(self) -> list[dict]:
        return self.tracking.result() if self.tracking.count else []
