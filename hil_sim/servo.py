"""The servo side of the emulated PMAC: jog profiles, the PID, and the plant behind the drives.

Per servo tick, for every motor: killed → 0 %, open loop → its #nO value, closed loop → the
PMAC's PID with feed-forward, in the Turbo PMAC's own scaling (simplified: no notch or
deadband, no output filter):

    DAC = Ixx30/2¹⁹ · ( Ixx08·FE + Ixx08·Ixx33·ΣFE/2²³ − Ixx31·Ixx09·AV/128
                        + Ixx32·Ixx08·CV/128 + Ixx35·Ixx08·CA/128 )
    output % = 100 · DAC / Ixx69, limited to ±100 %

with FE the following error in counts, ΣFE its sum over servo cycles (with Ixx34=1 it only
integrates while the commanded velocity is zero), AV the filtered actual velocity, CV and CA
the commanded velocity and acceleration in counts per servo cycle (and per cycle²). Motors
wired to the plant drive an amplifier each; motors 7 and 8 are not wired and follow their
commanded position exactly while closed loop. A killed wired motor's holding brake holds
its joint (hil_sim.servo.WiredPlant.set_brake).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

from hil_sim.drives import Amplifiers, Encoders
from hil_sim.integrators import PLANT_METHOD, substeps
from hil_sim.plant import Plant
from hil_sim.plant_sim import PlantSim
from hil_sim.state import ControllerState, Motor, MotorMode

_KILLED, _OPEN, _CLOSED = MotorMode.KILLED, MotorMode.OPEN_LOOP, MotorMode.CLOSED_LOOP
_KP_SCALE = 2.0**-19
_KI_SCALE = 2.0**-23

# Saved set-up of the wired motors: a stiff, well-damped position loop (bandwidth, damping,
# integral time) computed from each joint's inertia, encoder and amplifier scales.
LOOP_BANDWIDTH_HZ = 25.0
LOOP_DAMPING = 0.9
INTEGRAL_TIME_S = 0.1
JOG_SPEED_UNITS_S = {"slider": 0.02, "wheel": 0.5}  # joint units per second
JOG_ACCEL_UNITS_S2 = {"slider": 0.2, "wheel": 5.0}


def commissioned_ivars(
    machine: Any, counts_per_unit: Sequence[float], inertia: Sequence[float], servo_hz: float
) -> dict[int, float]:
    """Saved set-up of the wired motors (Ixx11, 16, 19, 22, 30–35), for Ixx08 = Ixx09 = 96."""
    out: dict[int, float] = {}
    w = 2.0 * math.pi * LOOP_BANDWIDTH_HZ
    for j, cpu, m in zip(machine.joints, counts_per_unit, inertia, strict=True):
        base = 100 * int(j.motor)
        dac_per_force = 20480.0 / float(j.output_scale)
        g_p = m * w * w / cpu * dac_per_force  # DAC per count of following error
        g_d = 2.0 * LOOP_DAMPING * w * m * servo_hz / cpu * dac_per_force  # per count/cycle
        g_a = m * servo_hz * servo_hz / cpu * dac_per_force  # per count/cycle²
        kp = g_p / (_KP_SCALE * 96.0)
        kd = g_d * 128.0 / (kp * _KP_SCALE * 96.0)
        ka = g_a * 128.0 / (kp * _KP_SCALE * 96.0)
        per_ms = cpu / 1000.0
        out.update({
            base + 11: 0,  # the 22-bit counts overflow the fatal-FE range: the host supervises
            base + 19: JOG_ACCEL_UNITS_S2[j.kind] * cpu / 1e6,
            base + 22: JOG_SPEED_UNITS_S[j.kind] * per_ms,
            base + 16: JOG_SPEED_UNITS_S[j.kind] * per_ms * 5.0,
            base + 30: round(kp, 3),
            base + 31: round(kd, 3),
            base + 32: round(kd, 3),
            base + 33: round((1 << 23) / (INTEGRAL_TIME_S * servo_hz)),
            base + 34: 1,
            base + 35: round(ka, 3),
        })
    return out


def jog_step(m: Motor, speed: float, accel: float, dt_ms: float) -> None:
    """One servo cycle of a jog (J+ J- J= J^ J/): trapezoidal, speed counts/ms, accel counts/ms²."""
    v = m.cmd_vel / dt_ms
    if m.jog_dir:
        target_v = m.jog_dir * speed
    else:
        d = m.jog_target - m.cmd_pos
        target_v = math.copysign(min(speed, math.sqrt(2.0 * accel * abs(d))), d)
    dv = max(-accel * dt_ms, min(accel * dt_ms, target_v - v))
    v += dv
    new = m.cmd_pos + v * dt_ms
    if m.jog_target is not None and not m.jog_dir:
        d = m.jog_target - m.cmd_pos
        if abs(d) <= abs(v * dt_ms) or (d > 0) != (m.jog_target - new > 0):
            m.cmd_pos, m.cmd_vel, m.cmd_acc = m.jog_target, 0.0, 0.0
            m.jog_target = None
            return
    m.cmd_pos = new
    m.cmd_vel = v * dt_ms
    m.cmd_acc = dv * dt_ms


def pid_output(state: ControllerState, m: Motor) -> float:
    """The closed-loop output of motor ``m`` in % of Ixx69 (advances its integrator)."""
    iv = state.ivars
    b = 100 * m.n
    fe = m.cmd_pos - m.actual
    if iv.get(b + 34, 0.0) == 0.0 or m.cmd_vel == 0.0:
        m.integral += fe
    i08, i09 = iv.get(b + 8, 96.0), iv.get(b + 9, 96.0)
    dac = iv.get(b + 30, 0.0) * _KP_SCALE * (
        i08 * fe
        + i08 * iv.get(b + 33, 0.0) * _KI_SCALE * m.integral
        - iv.get(b + 31, 0.0) * i09 * m.velocity / 128.0
        + iv.get(b + 32, 0.0) * i08 * m.cmd_vel / 128.0
        + iv.get(b + 35, 0.0) * i08 * m.cmd_acc / 128.0
    )
    limit = iv.get(b + 69, 20480.0) or 20480.0
    return max(-100.0, min(100.0, 100.0 * dac / limit))


class WiredPlant:
    """The amplifiers, plant and encoders behind the six wired motors."""

    def __init__(
        self,
        machine: Any,
        plant_cfg: Any,
        *,
        seed: int | None,
        q0: Sequence[float],
        dq0: Sequence[float],
    ) -> None:
        self.plant = Plant(machine, plant_cfg, seed=seed)
        self.sim = PlantSim(self.plant, q0, dq0, method=PLANT_METHOD)
        self.amps = Amplifiers(machine, plant_cfg)
        self.encoders = Encoders(machine, plant_cfg)
        self.motors = [int(j.motor) for j in machine.joints]
        self.h = 1.0 / float(plant_cfg.servo_hz)
        self.external = [0.0] * len(self.motors)  # pushed joint forces (N, N·m)
        # Holding brakes: engaged while a motor's amplifier is disabled (killed), as on
        # vertical axes; a braked joint stays where it was when the brake engaged.
        n = len(self.motors)
        self.brake_at: list[float | None] = [float(x) for x in self.sim.x[:n]]
        self.encoders.sample(self.sim.x[:n])
        # Plant steps integrated ahead of their tick (step_ahead): inputs → results.
        self._ahead: dict[tuple, tuple] = {}

    def inertia(self) -> list[float]:
        """The nominal model's diagonal inertia of every joint at the present pose."""
        mass = self.plant.nominal_model().mass(self.sim.q)
        return [float(mass[i, i]) for i in range(len(self.motors))]

    def set_brake(self, joint: int, engaged: bool) -> None:
        """Engage (hold the joint where it is) or release joint ``joint``'s brake."""
        if not engaged:
            self.brake_at[joint] = None
        elif self.brake_at[joint] is None:
            self.brake_at[joint] = self.sim.x[joint]

    def step(self, outputs_pct: Sequence[float]) -> None:
        """One servo tick with ``outputs_pct`` held, then sample the encoders."""
        if None not in self.brake_at:
            self._hold()
        else:
            self._integrate(outputs_pct)

    def _integrate(self, outputs_pct: Sequence[float]) -> None:
        u = self._inputs(outputs_pct)
        done = self._ahead.pop(self._step_key(u), None) if self._ahead else None
        if done is None:
            self.sim.step(self.h, u)
        else:
            self._restore(done)
        self._apply_brakes()
        self.encoders.sample(self.sim.x[: len(self.motors)])

    def step_ahead(self, outputs_pct: Sequence[float], ticks: int) -> None:
        """Integrate the next ``ticks`` plant steps now, as if ``outputs_pct`` stayed held and
        the brakes stayed as they are, and keep the results for the ticks to take.

        Nothing a host can see changes: the plant's state is put back, and a tick takes a
        result only if its inputs (time, state, joint forces, bath entry) are exactly those
        it was computed from, so a tick gives the same bits with or without this. What it
        buys is when the work is done: a real-time emulator integrates right after a reply,
        and the ticks due before the next request are then cheap (hil_sim.servers).
        """
        if None not in self.brake_at or ticks <= 0:
            return  # every brake on: the tick does not integrate (_hold)
        start = self._state()
        ahead: dict[tuple, tuple] = {}
        try:
            u = self._inputs(outputs_pct)
            for _ in range(ticks):
                key = self._step_key(u)
                self.sim.step(self.h, u)
                ahead[key] = self._state()
                self._apply_brakes()
        except Exception:  # the tick itself meets the failure and counts it
            ahead = {}
        finally:
            self._restore(start)
        self._ahead = ahead

    def _inputs(self, outputs_pct: Sequence[float]) -> list[float]:
        tau = self.amps.forces(outputs_pct)
        return [t + f for t, f in zip(tau, self.external, strict=True)]

    def _step_key(self, u: list[float]) -> tuple:
        sim = self.sim
        return (sim.t, *sim.x, *u, *self.plant.t_in)

    def _state(self) -> tuple:
        sim = self.sim
        return (sim.t, list(sim.x), list(self.plant.t_in))

    def _restore(self, state: tuple) -> None:
        t, x, t_in = state
        self.sim.t, self.sim.x = t, list(x)
        self.plant.t_in[:] = t_in

    def _apply_brakes(self) -> None:
        x, n = self.sim.x, len(self.motors)
        for i, held in enumerate(self.brake_at):
            if held is not None:
                x[i], x[n + i] = held, 0.0

    def _hold(self) -> None:
        """A tick with every brake engaged: the integration's result would be discarded, so
        only time passes (in the same substeps as PlantSim.step). The one difference: a braked
        mechanism cannot enter the bath, where the full step might record an entry from the
        drift it then throws away (tests/emulator/test_servo_tick.py)."""
        sim = self.sim
        n = substeps(self.h, sim.max_step)
        dt = self.h / n
        for _ in range(n):
            sim.t += dt
        sim.x = [*self.brake_at, *([0.0] * len(self.motors))]  # type: ignore[list-item]
        self.encoders.sample(sim.x[: len(self.motors)])

    def offset(self, joint: int, delta: float) -> None:
        """Move joint ``joint`` by ``delta`` joint units at once (a knock on the mechanism)."""
        self.sim.x[joint] += float(delta)
        if self.brake_at[joint] is not None:
            self.brake_at[joint] += float(delta)


def clamp_pct(value: float) -> float:
    """``value`` limited to ±100 % (what max(-100, min(100, value)) gives for a number, in
    two comparisons instead of two calls: this runs for every motor at every tick)."""
    return -100.0 if value < -100.0 else (100.0 if value > 100.0 else value)


def held_output(m: Motor) -> float | None:
    """Motor ``m``'s output for the next tick when the tick does not compute it: 0 % killed,
    its #nO value (limited to ±100 %) in open loop; None in closed loop (the PID's)."""
    if m.mode is _OPEN:
        return clamp_pct(m.open_loop_pct)
    return None if m.mode is _CLOSED else 0.0


def step_ahead(state: ControllerState, wired: WiredPlant, ticks: int) -> None:
    """Integrate the plant for the next ``ticks`` servo ticks ahead of time
    (``WiredPlant.step_ahead``), when no wired motor is in closed loop: then their outputs
    stay what they are until a host or a program changes them."""
    outputs = [held_output(state.motors[n]) for n in wired.motors]
    if None not in outputs:
        wired.step_ahead(outputs, ticks)  # type: ignore[arg-type]


def servo_tick(state: ControllerState, wired: WiredPlant, dt_ms: float) -> None:
    """Jogs, outputs, one plant step and the encoder read-back for every motor."""
    iv = state.ivars
    motors = state.motors
    wired_set = wired.motors
    for m in motors.values():
        mode = m.mode
        if mode is _CLOSED:
            if m.jog_dir or m.jog_target is not None:  # Motor.jogging, inlined: every tick
                b = 100 * m.n
                jog_step(m, iv.get(b + 22, 32.0), iv.get(b + 19, 0.015625) or 1e-9, dt_ms)
            m.output_pct = pid_output(state, m)
            fatal = iv.get(100 * m.n + 11, 0.0)
            if fatal and abs(m.following_error) * 16.0 > fatal:
                m.fatal_fe = True
                kill(m)
        else:
            m.output_pct = held_output(m)
    outputs = []
    for k, n in enumerate(wired_set):
        m = motors[n]
        outputs.append(m.output_pct)
        wired.set_brake(k, m.mode is _KILLED)
    wired.step(outputs)
    enc = wired.encoders
    for n, p, v in zip(wired_set, enc.position_list, enc.velocity_list, strict=True):
        m = motors[n]
        m.actual = float(p)
        m.velocity = v
    for m in motors.values():
        if m.n not in wired_set:
            if m.mode is _CLOSED:
                m.actual, m.velocity = m.cmd_pos, m.cmd_vel
            else:
                m.velocity = 0.0


def kill(m: Motor) -> None:
    """Open the loop, zero the output, disable the amplifier, stop any jog."""
    m.mode = MotorMode.KILLED
    m.open_loop_pct = 0.0
    m.output_pct = 0.0
    m.jog_dir, m.jog_target = 0, None
    m.cmd_vel = m.cmd_acc = 0.0


def close_loop(m: Motor) -> None:
    """Close the position loop at the present actual position (as J/ does from open loop)."""
    if m.mode is not MotorMode.CLOSED_LOOP:
        m.mode = MotorMode.CLOSED_LOOP
        m.cmd_pos, m.cmd_vel, m.cmd_acc = m.actual, 0.0, 0.0
        m.integral = 0.0
        m.open_loop_pct = 0.0
