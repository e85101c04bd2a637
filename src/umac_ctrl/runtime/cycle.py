"""One control cycle's arithmetic: counts in, supervised drive outputs and a log row out.

All buffers are made once; a cycle only writes into them. The I/O (the exchange) and the
timing live in the service; this module is pure computation so it can be tested on its own.
"""

from __future__ import annotations

import numpy as np

from umac_ctrl.runtime.supervisor import Abort, Supervisor


class ControlCycle:
    """Turn a cycle reading into the next drive outputs.

    ``counts_per_unit`` and ``output_scale`` are (n,) arrays from ``machine.joints``;
    ``servo_hz`` is the controller's servo rate (from I10), which turns the PMAC's velocity in
    counts per servo cycle into counts per second. ``pct`` holds the outputs (percent of Ixx69)
    to send with the next exchange; it starts at zero.
    """

    def __init__(
        self,
        controller,
        trajectory,
        supervisor: Supervisor,
        counts_per_unit: np.ndarray,
        output_scale: np.ndarray,
        servo_hz: float,
    ) -> None:
        n = controller.n
        self.controller = controller
        self.trajectory = trajectory
        self.supervisor = supervisor
        self.counts_per_unit = np.array(counts_per_unit, dtype=float).reshape(n)
        self.output_scale = np.array(output_scale, dtype=float).reshape(n)
        self.vel_scale = servo_hz / self.counts_per_unit
        self.pct_per_unit = 100.0 / self.output_scale
        self.unit_per_pct = self.output_scale / 100.0
        self.q = np.zeros(n)
        self.dq = np.zeros(n)
        self.q_ref = np.zeros(n)
        self.dq_ref = np.zeros(n)
        self.ddq_ref = np.zeros(n)
        self.e = np.zeros(n)
        self.u_raw = np.zeros(n)
        self.u_sat = np.zeros(n)
        self.pct = np.zeros(n)
        self.saturated = 0  # outputs clipped to ±100 % in the last cycle

    def measure(self, pos_counts: np.ndarray, vel_counts: np.ndarray) -> None:
        """Counts (and counts per servo cycle) to joint units (and joint units per second)."""
        np.divide(pos_counts, self.counts_per_unit, out=self.q)
        np.multiply(vel_counts, self.vel_scale, out=self.dq)

    def reference(self, t: float) -> None:
        """Sample the reference at nominal time ``t`` and form the error e = q − q_ref."""
        self.trajectory.sample_into(t, self.q_ref, self.dq_ref, self.ddq_ref)
        np.subtract(self.q, self.q_ref, out=self.e)

    def control(self, t: float) -> Abort | None:
        """Check the state, step the controller, check and scale its output.

        On an abort the outputs are left as they were; the service zeroes and kills anyway.
        """
        sup = self.supervisor
        abort = sup.check_state(self.q, self.dq, self.e)
        if abort is not None:
            return abort
        u = self.controller.step(t, self.q, self.dq, self.q_ref, self.dq_ref, self.ddq_ref)
        self.u_raw[:] = u
        abort = sup.check_output(self.u_raw)
        if abort is not None:
            return abort
        pct = self.pct
        np.multiply(self.u_raw, self.pct_per_unit, out=pct)
        self.saturated = sup.saturate(pct)
        np.multiply(pct, self.unit_per_pct, out=self.u_sat)
        return None

    def fill_row(self, row: np.ndarray, layout) -> None:
        """Write this cycle's joint blocks into a log row (``logs.sample.SampleLayout``)."""
        terms = self.controller.terms
        row[layout.q] = self.q
        row[layout.dq] = self.dq
        row[layout.q_ref] = self.q_ref
        row[layout.dq_ref] = self.dq_ref
        row[layout.ddq_ref] = self.ddq_ref
        row[layout.e] = self.e
        row[layout.u_raw] = self.u_raw
        row[layout.u_sat] = self.u_sat
        row[layout.out_pct] = self.pct
        row[layout.s] = terms.s
        row[layout.w] = terms.w
        row[layout.fhat] = terms.fhat
        row[layout.wnorm] = terms.wnorm
