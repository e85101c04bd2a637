"""One control cycle's arithmetic: counts in, supervised drive outputs and a log row out.

The cycle's values are lists of n Python floats, replaced each cycle: on six joints a float
operation costs a fraction of a numpy call, and the controller's step works on floats anyway
(``Controller.step_floats``). Division, multiplication and subtraction round alike on floats
and arrays, so the values are bit for bit those of the same formulas on arrays. The I/O (the
exchange) and the timing live in the service; this module is pure computation so it can be
tested on its own.
"""

from __future__ import annotations

from collections.abc import Sequence
from operator import mul, sub, truediv

import numpy as np

from umac_ctrl.runtime.supervisor import Abort, Supervisor

# Largest reference table (q_d, q̇_d, q̈_d of every cycle) made ahead of a run: 16 MiB holds
# 116 s of six joints at 1 kHz (the 26-s cycle takes 3.6 MiB). Longer runs sample as they go.
REFERENCE_TABLE_MAX_BYTES = 16 << 20


class ControlCycle:
    """Turn a cycle reading into the next drive outputs.

    ``counts_per_unit`` and ``output_scale`` are (n,) arrays from ``machine.joints``;
    ``servo_hz`` is the controller's servo rate (from I10), which turns the PMAC's velocity in
    counts per servo cycle into counts per second. ``pct`` holds the outputs (percent of Ixx69)
    to send with the next exchange; it starts at zero. ``q``, ``dq``, ``q_ref``, ``dq_ref``,
    ``ddq_ref``, ``e``, ``u_raw``, ``u_sat`` and ``pct`` are lists of n floats.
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
        cpu = np.array(counts_per_unit, dtype=float).reshape(n)
        scale = np.array(output_scale, dtype=float).reshape(n)
        self._cpu = cpu.tolist()
        self._vel_scale = (servo_hz / cpu).tolist()
        self._pct_per_unit = (100.0 / scale).tolist()
        self._unit_per_pct = (scale / 100.0).tolist()
        # The trajectory writes into arrays; the cycle reads them back as floats.
        self._ref = (np.zeros(n), np.zeros(n), np.zeros(n))
        self._table: np.ndarray | None = None  # (cycles, 3, n), see tabulate_reference
        self._table_dt = 1.0
        self.q, self.dq, self.e = [0.0] * n, [0.0] * n, [0.0] * n
        self.q_ref, self.dq_ref, self.ddq_ref = [0.0] * n, [0.0] * n, [0.0] * n
        self.u_raw, self.u_sat, self.pct = [0.0] * n, [0.0] * n, [0.0] * n
        self.saturated = 0  # outputs clipped to ±100 % in the last cycle

    def measure(self, pos_counts: Sequence[float], vel_counts: Sequence[float]) -> None:
        """Counts (and counts per servo cycle) to joint units (and joint units per second)."""
        self.q = list(map(truediv, pos_counts, self._cpu))
        self.dq = list(map(mul, vel_counts, self._vel_scale))

    def tabulate_reference(self, cycles: int, dt: float) -> bool:
        """Sample the reference of cycles 0 … cycles−1 (t = k·dt) ahead of the run, so that
        :meth:`reference` only looks it up (a sample costs several microseconds a cycle).
        Returns False, and keeps sampling as it goes, when the table would exceed
        ``REFERENCE_TABLE_MAX_BYTES``."""
        n = self.controller.n
        if cycles * 3 * n * 8 > REFERENCE_TABLE_MAX_BYTES:
            return False
        table = np.empty((cycles, 3, n))
        sample = self.trajectory.sample_into
        for k in range(cycles):
            row = table[k]
            sample(k * dt, row[0], row[1], row[2])
        self._table, self._table_dt = table, dt
        return True

    def reference(self, t: float) -> None:
        """The reference at nominal time ``t`` (looked up when ``t`` is a tabulated k·dt, else
        sampled), and the error e = q − q_ref."""
        table, dt = self._table, self._table_dt
        k = round(t / dt) if table is not None else -1
        if 0 <= k < len(table) and k * dt == t:
            self.q_ref, self.dq_ref, self.ddq_ref = table[k].tolist()
        else:
            q_ref, dq_ref, ddq_ref = self._ref
            self.trajectory.sample_into(t, q_ref, dq_ref, ddq_ref)
            self.q_ref, self.dq_ref, self.ddq_ref = (q_ref.tolist(), dq_ref.tolist(),
                                                     ddq_ref.tolist())
        self.e = list(map(sub, self.q, self.q_ref))

    def control(self, t: float) -> Abort | None:
        """Check the state, step the controller, check and scale its output.

        On an abort the outputs are left as they were; the service zeroes and kills anyway.
        """
        sup = self.supervisor
        abort = sup.check_state(self.q, self.dq, self.e)
        if abort is not None:
            return abort
        self.u_raw = self.controller.step_floats(t, self.q, self.dq, self.q_ref, self.dq_ref,
                                                 self.ddq_ref)
        abort = sup.check_output(self.u_raw)
        if abort is not None:
            return abort
        pct = list(map(mul, self.u_raw, self._pct_per_unit))
        self.saturated = sup.saturate(pct)
        self.u_sat = list(map(mul, pct, self._unit_per_pct))
        self.pct = pct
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
