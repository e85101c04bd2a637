"""Torque-mode amplifiers and absolute encoders: what the PMAC sees of the mechanism.

Where the screw efficiency enters: ``machine.joints[i].output_scale`` is already the force
(torque) at the joint for +100 % of Ixx69, i.e. net of the lead screw's efficiency
(``plant.drives.screw_efficiency``) and the wheel reducer — 3000 N at a slider needs
3000 N · 0.01 m / (2π · 0.9) ≈ 5.3 N·m of motor torque, inside the motor's 7.2 N·m peak.
So the efficiency does not appear again on the force path here. Nor does a side's drive gain
mismatch (``plant.asymmetry.drive_gain``): the plant applies it to the force it is given, so
that it acts in simulate's ideal model too.

The encoders use ``machine.joints[i].counts_per_unit``, the same scale the host converts with
(2^22 counts per motor turn: per 0.01 m of slider travel, per 2π/20 rad of wheel angle).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np


class Amplifiers:
    """Six torque-mode amplifiers: PMAC output in % of Ixx69 → joint force/torque."""

    def __init__(self, machine: Any, plant: Any) -> None:
        self.output_scale = np.array([float(j.output_scale) for j in machine.joints])
        # A signed DAC of `bits` bits spans ±(2^(bits−1) − 1) codes for ±100 %.
        self.codes = float(2 ** (int(plant.drives.dac_bits) - 1) - 1)
        self._codes_per_pct = self.codes / 100.0
        self._force_per_code = (self.output_scale / self.codes).tolist()

    def forces(self, pct: Sequence[float]) -> list[float]:
        """Joint forces for outputs ``pct``: saturated at ±100 %, quantised to DAC codes
        (rounded half to even, the sign of zero kept). Plain floats: at six values a loop
        costs less than numpy's calls, and the servo tick runs this 2258 times a second."""
        k, copysign = self._codes_per_pct, math.copysign
        out = []
        for p, per_code in zip(pct, self._force_per_code, strict=True):
            if not math.isfinite(p):
                raise ValueError(f"non-finite amplifier command: {list(map(float, pct))}")
            v = max(-100.0, min(100.0, float(p))) * k
            out.append(copysign(round(v), v) * per_code)
        return out

    def tau_from_percent(self, pct: Sequence[float]) -> np.ndarray:
        """``forces`` as an array."""
        return np.array(self.forces(pct))


class Encoders:
    """Six absolute encoders sampled on servo ticks.

    ``counts(q)`` is the position in whole counts; ``sample(q)`` (once per servo tick) updates
    ``position`` (counts) and ``velocity``, the mean count difference per servo cycle over the
    last ``velocity_window`` ticks (the PMAC's filtered ``#nV``).
    """

    def __init__(self, machine: Any, plant: Any, velocity_window: int = 2) -> None:
        self.counts_per_unit = np.array([float(j.counts_per_unit) for j in machine.joints])
        self.servo_hz = float(plant.servo_hz)
        if velocity_window < 1:
            raise ValueError("velocity_window must be at least 1 servo tick")
        self._history = np.zeros((velocity_window + 1, len(machine.joints)), dtype=np.int64)
        self._primed = False
        self.position = np.zeros(len(machine.joints), dtype=np.int64)
        self.velocity = np.zeros(len(machine.joints))

    def counts(self, q: Sequence[float]) -> np.ndarray:
        """Whole counts for joint positions q (truncated toward −∞, as a counter reads)."""
        return np.floor(np.asarray(q, dtype=float) * self.counts_per_unit).astype(np.int64)

    def sample(self, q: Sequence[float]) -> None:
        """One servo tick: read the counts and update the filtered velocity."""
        c = self.counts(q)
        hist = self._history
        if not self._primed:
            hist[:] = c  # start at rest rather than with a jump from zero
            self._primed = True
        hist[:-1] = hist[1:]
        hist[-1] = c
        self.position[:] = c
        self.velocity[:] = (hist[-1] - hist[0]) / (len(hist) - 1)
