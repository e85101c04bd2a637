"""One control cycle's computation on this PC, timed as the loop would spend it.

The cycle of the configured controller is run on a reply made up for it: the joints sit on
the reference (one cycle behind, as a tracking loop does), so the supervisor passes and the
controller steps every cycle. What is timed is what the loop spends besides the wire: encoding
the cycle line, decoding its reply, the supervisor's checks and the controller step. Putting the
joints on the reference is not timed.
"""

from __future__ import annotations

import time
from typing import TYPE_CHECKING

import numpy as np

from umac_ctrl.pmac.exchange import CycleExchange
from umac_ctrl.runtime.cycle import ControlCycle
from umac_ctrl.runtime.session import controller_from_config
from umac_ctrl.runtime.supervisor import Supervisor
from umac_ctrl.trajectory import trajectory_from_config

if TYPE_CHECKING:
    from umac_ctrl.config import Config


class CycleWork:
    """``work(k)`` computes cycle k and returns the nanoseconds it took (see module doc)."""

    def __init__(self, cfg: Config, servo_hz: float, clock=time.perf_counter_ns) -> None:
        joints = cfg.machine.joints
        self.motors = [j.motor for j in joints]
        self.exchange = CycleExchange(self.motors, cfg.safety.heartbeat_var,
                                      cfg.safety.heartbeat_echo_var)
        self.supervisor = Supervisor.from_config(cfg)
        self.cpu = np.array([j.counts_per_unit for j in joints], dtype=float)
        self.cycle = ControlCycle(controller_from_config(cfg), trajectory_from_config(cfg),
                                  self.supervisor, self.cpu,
                                  np.array([j.output_scale for j in joints]), servo_hz)
        self.controller = self.cycle.controller.name
        self.dt = 1.0 / cfg.loop.rate_hz
        self.servo_hz = servo_hz
        self.aborts = 0
        self._clock = clock
        n = self.exchange.n
        self.cycle.reference(0.0)  # q_ref of t = 0, where the joints start
        self._lines = ["1"] * n + [f"{x:.1f}" for x in self.cycle.q_ref * self.cpu] \
            + ["0"] * n + ["0", "0"]

    def __call__(self, k: int) -> int:
        xch, cyc, sup, clock = self.exchange, self.cycle, self.supervisor, self._clock
        lines = self._lines
        lines[-1] = lines[-2] = str(k)  # the heartbeat read back and echoed
        t0 = clock()
        xch.encode(cyc.pct, k)
        reading = xch.decode(lines, k)
        t1 = clock()
        # The joints follow the reference of the previous cycle (untimed set-up).
        reading.pos_counts[:] = np.multiply(cyc.q_ref, self.cpu).tolist()
        reading.vel_counts[:] = np.multiply(cyc.dq_ref, self.cpu / self.servo_hz).tolist()
        t2 = clock()
        t = k * self.dt
        cyc.measure(reading.pos_counts, reading.vel_counts)
        cyc.reference(t)
        abort = (sup.check_amps(reading.amp_enabled, self.motors)
                 or sup.check_echo(k, reading.echo) or cyc.control(t))
        t3 = clock()
        if abort is not None:
            self.aborts += 1
        return (t1 - t0) + (t3 - t2)
