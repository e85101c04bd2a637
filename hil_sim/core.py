"""The emulated controller's core: state, servo, motion programs and PLCs, one tick at a time.

One ``tick()`` is one servo interrupt: countdown timers (Isx11/Isx12) decrement, running
motion programs advance, the servo computes outputs and steps the plant, and then every
enabled PLC runs one scan (background PLCs 1–31 with I5 = 2 or 3, PLC 0 with I5 = 1 or 3).
Nothing here is thread-safe; ``hil_sim.emulator.Emulator`` serialises access.
"""

from __future__ import annotations

import copy
import math
from collections import deque
from collections.abc import Sequence
from typing import Any

from hil_sim.dpram import Dpram
from hil_sim.interpreter import HOST_DATA_ERRORS, CommandError, Interpreter, Port
from hil_sim.memory import cs_status_word, read_m, write_m
from hil_sim.motion import ProgramRunner
from hil_sim.plans import PlanCache
from hil_sim.plc import (
    PlcRunner,
    PmacSyntaxError,
    Program,
    checked_index,
    compile_buffer,
    expression_functions,
)
from hil_sim.servo import WiredPlant, commissioned_ivars, kill, servo_tick, step_ahead
from hil_sim.state import (
    N_CS,
    N_P,
    Buffer,
    BufferKind,
    ControllerState,
    CoordSystem,
    MotorMode,
    default_ivars,
)
from umac_ctrl.mechanism import inverse_kinematics

# What the commissioned UMAC saved beyond its motor set-up: the host framing (I3=2: ACK
# handshake, I6=1: <BEL>ERRnnn<CR>) that host software sets. $$$*** restores the factory I3=1.
SAVED_COMMS = {3: 2, 6: 1}
TOP_POSE = (0.0725, -0.70, 0.0)  # docs/PLANT.md rest pose (x_P, z_P, θ) of both sides
TIMER_VARS = tuple(5000 + 100 * s + k for s in range(1, N_CS + 1) for k in (11, 12))
MAX_UNSOLICITED = 256
MAX_EVENTS = 256
# Errors a running program or PLC can raise (bad arithmetic, index, move): they stop it.
RUNTIME_ERRORS = HOST_DATA_ERRORS


def rest_pose(geometry: Any) -> list[float]:
    """Joint positions of the top rest pose, both sides."""
    side = list(inverse_kinematics(*TOP_POSE, geometry))
    return side + side


class ProgramEnv:
    """What compiled programs and PLCs call (names as hil_sim.plc.ENV_NAMES)."""

    def __init__(self, core: Core, port: Port) -> None:
        st = core.state
        self.P = st.p
        self.IV = st.ivars
        self.port = port
        self.QG = lambda n: st.cs[port.cs].q.get(n, 0.0)
        self.QS = lambda n, v: st.cs[port.cs].q.__setitem__(n, v)
        self.MG = lambda n: read_m(st, core.dpram, st.mdefs[n]) if n in st.mdefs else 0.0
        self.MS = lambda n, v: write_m(st, core.dpram, st.mdefs[n], v) if n in st.mdefs else None
        self.CMD = lambda text: core.command(port, text)
        self.CTRL = lambda code: core.interpreter.run_control(port, code)
        self.SEND = core.send
        self.ADDR_MOTOR = lambda n: setattr(port, "motor", n)
        self.ADDR_CS = lambda n: setattr(port, "cs", n)
        self.ENABLE_PLC = lambda nums: core.enable_plcs(nums, True)
        self.DISABLE_PLC = lambda nums: core.enable_plcs(nums, False)


class Core:
    """State + plant + interpreter of one emulated controller."""

    def __init__(
        self,
        machine: Any,
        plant_cfg: Any,
        *,
        seed: int | None = None,
        q0: Sequence[float] | None = None,
        dq0: Sequence[float] | None = None,
    ) -> None:
        self.servo_hz = float(plant_cfg.servo_hz)
        self.dt_ms = 1000.0 / self.servo_hz
        q0 = list(q0) if q0 is not None else rest_pose(machine.geometry)
        dq0 = list(dq0) if dq0 is not None else [0.0] * len(q0)
        self.wired = WiredPlant(machine, plant_cfg, seed=seed, q0=q0, dq0=dq0)
        self.state = ControllerState(self.servo_hz)
        self.state.ivars.update(
            commissioned_ivars(
                machine, self.wired.encoders.counts_per_unit.tolist(), self.wired.inertia(),
                self.servo_hz,
            )
        )
        for k, n in enumerate(self.wired.motors):
            m = self.state.motors[n]
            m.actual = m.cmd_pos = float(self.wired.encoders.position[k])
        self.state.ivars.update(SAVED_COMMS)
        self.dpram = Dpram()
        self.interpreter = Interpreter(self)
        self.plans = PlanCache(self.interpreter)
        self.unsolicited: deque[str] = deque(maxlen=MAX_UNSOLICITED)
        self.events: deque[str] = deque(maxlen=MAX_EVENTS)
        self.plc_runners: dict[int, tuple[Program, PlcRunner]] = {}
        self._plc_order: list[int] = []
        self._saved = self._snapshot()
        self._factory = {
            "ivars": default_ivars(self.servo_hz), "p": [0.0] * N_P, "mdefs": {},
            "axes": {n: {} for n in self.state.cs}, "buffers": {k: {} for k in BufferKind},
        }  # fmt: skip
        self._expr_cache: dict[str, Any] = {}

    # ------------------------------------------------------------------ the servo tick
    def tick(self) -> None:
        st = self.state
        st.ticks += 1
        iv = st.ivars
        for k in TIMER_VARS:
            iv[k] = iv.get(k, 0.0) - 1.0
        for cs in st.cs.values():
            runner = cs.runner
            if runner is not None:
                try:
                    alive = runner.tick(self.dt_ms)
                except RUNTIME_ERRORS as exc:
                    self.events.append(f"&{cs.n} program stopped: {exc}")
                    alive = False
                if not alive:
                    self.abort(cs)  # a program past its end stops as an abort does
        servo_tick(st, self.wired, self.dt_ms)
        i5 = int(iv.get(5, 0.0))
        for n in self._plc_order:
            if (n == 0 and i5 in (1, 3)) or (n > 0 and i5 in (2, 3)):
                try:
                    self.plc_runners[n][1].scan()
                except RUNTIME_ERRORS as exc:
                    self.events.append(f"PLC {n} disabled: {exc}")
                    self.enable_plcs([n], False)

    def step_ahead(self, ticks: int) -> None:
        """Integrate the plant of the next ``ticks`` ticks now, if their inputs are known
        (``hil_sim.servo.step_ahead``); the ticks then take the results, same bits."""
        step_ahead(self.state, self.wired, ticks)

    # ------------------------------------------------------------------ host commands
    def run_line(self, port: Port, line: str) -> tuple[list[str], int | None]:
        """One host command line: (data lines, ERR code or None); a repeated shape (the cycle
        line) runs its cached plan (hil_sim.plans), anything else the interpreter."""
        return self.plans.run_line(port, line)

    def command(self, port: Port, text: str) -> None:
        """A CMD"…" line from a program: executed at once, replies discarded."""
        try:
            self.interpreter.run_commands(port, text)
        except (CommandError, PmacSyntaxError) as exc:
            self.events.append(f"CMD {text!r}: ERR{exc.code:03d}")

    def send(self, text: str) -> None:
        self.unsolicited.append(text)

    def evaluate(self, src: str, cs: int) -> float:
        """An on-line expression (``P1=P2+3``) in the context of coordinate system ``cs``."""
        code = self._expr_cache.get(src)
        if code is None:
            code = compile(src, "<pmac expression>", "eval")
            self._expr_cache[src] = code
        st = self.state
        names = {
            "P": st.p,
            "IG": st.ivars.get,
            "QG": lambda n: st.cs[cs].q.get(n, 0.0),
            "MG": lambda n: read_m(st, self.dpram, st.mdefs[n]) if n in st.mdefs else 0.0,
            "_ix": checked_index,
            **expression_functions(st.ivars),
        }
        try:
            value = float(eval(code, {"__builtins__": {"float": float, "int": int}}, names))
        except RUNTIME_ERRORS:
            raise CommandError(3) from None
        if not math.isfinite(value):
            raise CommandError(3)  # no PMAC variable holds NaN or infinity
        return value

    def kill_all(self) -> None:
        for cs in self.state.cs.values():
            if cs.running:
                self.abort(cs)
        for m in self.state.motors.values():
            kill(m)

    def abort_all(self) -> None:
        for cs in self.state.cs.values():
            if cs.running:
                self.abort(cs)
        for m in self.state.motors.values():
            if m.mode is MotorMode.CLOSED_LOOP and m.jogging:
                m.jog_dir, m.jog_target = 0, None
                m.cmd_vel = m.cmd_acc = 0.0

    def abort(self, cs: CoordSystem) -> None:
        if cs.runner is not None:
            cs.runner.stop()
        cs.runner = None
        cs.held = False

    def run_program(self, cs: CoordSystem) -> None:
        """``&nR``: run (or resume) the pointed-to program, with the controller's checks."""
        st = self.state
        if cs.running:
            if not cs.held:
                raise CommandError(1)
            cs.held = False
            return
        buf = st.progs.get(cs.program) if cs.program is not None else None
        if buf is None or not buf.lines:
            raise CommandError(15)
        if buf.compiled is None or st.open_buffer is buf:
            raise CommandError(16)
        if not cs.axes:
            raise CommandError(14)
        for n in cs.axes:
            m = st.motors.get(n)
            if m is None or st.ivar(100 * n) == 0:
                raise CommandError(13)  # not activated, or one of motors 9–32 (no servo)
            if m.mode is not MotorMode.CLOSED_LOOP:
                raise CommandError(12)
            if m.jogging:
                raise CommandError(11)
        env = ProgramEnv(self, Port(motor=min(cs.axes), cs=cs.n))
        cs.runner = ProgramRunner(buf.compiled, cs, st, env)

    def cs_status(self, n: int) -> str:
        """``&n??``: three words; only the first (hil_sim.memory.cs_status_word) is emulated."""
        return f"{cs_status_word(self.state, n):06X}{0:06X}{0:06X}"

    # ------------------------------------------------------------------ PLCs
    def enable_plcs(self, nums: Sequence[int], on: bool) -> None:
        if on:
            self.state.plc_enabled.update(n for n in nums if 0 <= n < 32)
        else:
            self.state.plc_enabled.difference_update(nums)
        self.sync_plcs()

    def sync_plcs(self) -> None:
        """Match the PLC runners to the enabled set (a PLC whose buffer is open does not run)."""
        st = self.state
        for n in list(self.plc_runners):
            buf = st.plcs.get(n)
            prog = self.plc_runners[n][0]
            if n not in st.plc_enabled or buf is None or buf.compiled is not prog or (
                st.open_buffer is buf
            ):
                del self.plc_runners[n]
        for n in st.plc_enabled:
            buf = st.plcs.get(n)
            if n in self.plc_runners or buf is None or buf.compiled is None:
                continue
            if st.open_buffer is buf:
                continue
            env = ProgramEnv(self, Port())
            self.plc_runners[n] = (buf.compiled, PlcRunner(buf.compiled, env))
        self._plc_order = sorted(self.plc_runners)

    def plc_running(self, n: int) -> bool:
        """Whether PLC ``n`` is enabled with a compiled buffer (it scans when I5 allows)."""
        return n in self.plc_runners

    # ------------------------------------------------------------------ reset / save
    def _snapshot(self) -> dict[str, Any]:
        st = self.state
        return copy.deepcopy({
            "ivars": st.ivars, "p": st.p, "mdefs": st.mdefs,
            "axes": {n: cs.axes for n, cs in st.cs.items()},
            "buffers": {k: {n: b.lines for n, b in st.buffers(k).items()} for k in BufferKind},
        })  # fmt: skip

    def save(self) -> None:
        """SAVE: the present set-up becomes what $$$ restores."""
        self._saved = self._snapshot()

    def reset(self, *, factory: bool) -> None:
        """``$$$`` (restore the saved set-up) or ``$$$***`` (Turbo factory defaults, no buffers)."""
        self.kill_all()
        snap = copy.deepcopy(self._factory if factory else self._saved)
        st = self.state
        st.ivars.clear()
        st.ivars.update(snap["ivars"])
        st.p[:] = snap["p"]
        st.mdefs = snap["mdefs"]
        st.open_buffer = None
        st.plc_enabled.clear()
        for n, cs in st.cs.items():
            cs.axes = snap["axes"][n]
            cs.program, cs.feed_pct, cs.q = None, 100.0, {}
        for kind in BufferKind:
            table = st.buffers(kind)
            table.clear()
            for n, lines in snap["buffers"][kind].items():
                buf = table[n] = Buffer(kind, n, lines)
                try:
                    buf.compiled = compile_buffer(lines, motion=kind is BufferKind.PROG)
                except PmacSyntaxError:
                    buf.compiled = None  # stored as downloaded; running it is ERR016
        self.sync_plcs()

    # ------------------------------------------------------------------ inspection
    def describe_motor(self, n: int) -> dict[str, Any]:
        m = self.state.motors[n]
        return {
            "motor": n,
            "mode": m.mode.value,
            "killed": m.mode is MotorMode.KILLED,
            "open_loop": m.mode is not MotorMode.CLOSED_LOOP,
            "output_pct": m.output_pct,
            "counts": m.actual,
            "velocity": m.velocity,
            "following_error": m.following_error,
            "wired": n in self.wired.motors,
        }
