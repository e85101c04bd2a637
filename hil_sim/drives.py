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
from collections import deque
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
        self._last: tuple[tuple, list[float]] = ((), [])  # the last call: outputs, forces

    def forces(self, pct: Sequence[float]) -> list[float]:
        """Joint forces for outputs ``pct``: saturated at ±100 %, quantised to DAC codes
        (rounded half to even, the sign of zero kept). Plain floats: at six values a loop
        costs less than numpy's calls, and the servo tick runs this 2258 times a second.
        The outputs mostly stay the same from tick to tick (they change when the host sends
        new ones), so the last call's answer is kept (not for a zero: -0.0 == 0.0, yet the
        sign of zero is kept)."""
        key = tuple(pct)
        last_key, last = self._last
        if key == last_key and 0.0 not in key:
            return list(last)
        out = self._compute(key)
        self._last = (key, out)
        return list(out)

    def _compute(self, pct: tuple) -> list[float]:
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


_COUNTER_SPAN = 2**63  # an int64 counter holds [-2**63, 2**63)


class Encoders:
    """Six absolute encoders sampled on servo ticks.

    ``counts(q)`` is the position in whole counts; ``sample(q)`` (once per servo tick) updates
    ``position`` (counts) and ``velocity``, the mean count difference per servo cycle over the
    last ``velocity_window`` ticks (the PMAC's filtered ``#nV``). The work is done on plain
    ints and floats (``count_list``, ``position_list``, ``velocity_list``): at six values that
    costs a fraction of numpy's per-call overhead, 2258 times a second; the arrays are built
    from those lists for the callers that want arrays.
    """

    def __init__(self, machine: Any, plant: Any, velocity_window: int = 2) -> None:
        self._cpu = [float(j.counts_per_unit) for j in machine.joints]
        self.counts_per_unit = np.array(self._cpu)
        self.servo_hz = float(plant.servo_hz)
        if velocity_window < 1:
            raise ValueError("velocity_window must be at least 1 servo tick")
        self._window = velocity_window
        self._history: deque[list[int]] = deque(maxlen=velocity_window + 1)
        self.position_list = [0] * len(self._cpu)
        self.velocity_list = [0.0] * len(self._cpu)

    def count_list(self, q: Sequence[float]) -> list[int]:
        """Whole counts for joint positions q (truncated toward −∞, as a counter reads). A
        position the 64-bit counter cannot hold (NaN, ±inf, beyond ±2⁶³ counts) reads as
        −2⁶³, as a broken encoder would and as numpy's int64 cast gives on x86: an absurd
        count that the host's limit check refuses, never an exception in the servo tick."""
        floor, out = math.floor, []
        for v, k in zip(q, self._cpu, strict=True):
            c = float(v) * k
            out.append(floor(c) if -_COUNTER_SPAN <= c < _COUNTER_SPAN else -_COUNTER_SPAN)
        return out

    def counts(self, q: Sequence[float]) -> np.ndarray:
        """``count_list`` as an int64 array."""
        return np.array(self.count_list(q), dtype=np.int64)

    def sample(self, q: Sequence[float]) -> None:
        """One servo tick: read the counts and update the filtered velocity."""
        c = self.count_list(q)
        hist = self._history
        if not hist:
            hist.extend([c] * self._window)  # start at rest, not with a jump from zero
        hist.append(c)
        w = self._window
        # float() of the int difference, then a float division: numpy's int64 arithmetic.
        self.velocity_list = [float(a - b) / w for a, b in zip(c, hist[0], strict=True)]
        self.position_list = c

    @property
    def position(self) -> np.ndarray:
        """The counts of the last sample, int64."""
        return np.array(self.position_list, dtype=np.int64)

    @property
    def velocity(self) -> np.ndarray:
        """The filtered velocity of the last sample, counts per servo cycle."""
        return np.array(self.velocity_list)
