"""External disturbance forces of the emulated plant (docs/PLANT.md "Uncertainties").

Deterministic sines on every joint plus optional band-limited noise. The noise is a sum of
sinusoids with seeded random frequencies (below the bandwidth) and phases, so it is a smooth
function of time: every integrator stage sees a consistent value and runs repeat bit for bit.
Each side's sines may be phase-shifted (``plant.asymmetry.disturbance_phase``); the noise is
independent on every joint, drawn from one generator or from one per side.
"""

from __future__ import annotations

import copy
import math
from typing import Any

import numpy as np

NOISE_COMPONENTS = 16  # sinusoids per joint; enough for a Gaussian-looking, band-limited signal


class Disturbance:
    """Generalised disturbance forces d(t) on the six joints, already scaled by κ.

    ``runs=None`` gives floats; ``runs=R`` gives arrays of R runs with random sine phases
    (Monte Carlo). ``side_phase`` (left, right) is added to every sine of that side (floats,
    or arrays of R). All random draws come from ``rng``, or the noise of each side from its
    generator in ``side_rngs`` (left, right).
    """

    def __init__(
        self,
        cfg: Any,
        kappa: float,
        rng: np.random.Generator,
        runs: int | None = None,
        *,
        side_phase: tuple[Any, Any] = (0.0, 0.0),
        side_rngs: tuple[np.random.Generator, ...] | list[np.random.Generator] | None = None,
    ) -> None:
        amp = [float(a) * kappa for a in cfg.slider_amp]
        freq = [float(f) for f in cfg.slider_freq]
        if len(amp) != len(freq):
            raise ValueError("plant.disturbance.slider_amp and slider_freq differ in length")
        self._slider = list(zip(amp, freq, strict=True))
        self._wheel = (float(cfg.wheel_amp) * kappa, float(cfg.wheel_freq))
        phase: Any = [0.0, float(cfg.slider2_phase), 0.0]  # slider 1, slider 2, wheel
        if runs is not None:
            phase = [p + rng.uniform(0.0, 2.0 * math.pi, runs) for p in phase]
        left, right = side_phase
        self._left = [p + left for p in phase]
        same = not isinstance(left, np.ndarray) and not isinstance(right, np.ndarray)
        # Equal shifts share one evaluation of the sines, as the symmetric plant always did.
        self._right = self._left if same and left == right else [p + right for p in phase]
        self._sin = math.sin if runs is None else np.sin
        self._noise = None
        if cfg.noise_std > 0.0:
            band = 2.0 * math.pi * float(cfg.noise_bandwidth_hz)
            if side_rngs is None:
                shape = (6, NOISE_COMPONENTS) if runs is None else (6, NOISE_COMPONENTS, runs)
                omega = band * rng.uniform(0.0, 1.0, shape)
                phi = rng.uniform(0.0, 2.0 * math.pi, shape)
            else:
                shape = (3, NOISE_COMPONENTS) if runs is None else (3, NOISE_COMPONENTS, runs)
                draws = [(band * r.uniform(0.0, 1.0, shape), r.uniform(0.0, 2.0 * math.pi, shape))
                         for r in side_rngs]
                omega = np.concatenate([d[0] for d in draws])
                phi = np.concatenate([d[1] for d in draws])
            # Each unit sinusoid has variance ½, so this amplitude gives the configured std.
            scale = float(cfg.noise_std) * kappa * math.sqrt(2.0 / NOISE_COMPONENTS)
            self._noise = (omega, phi, scale)

    def select(self, rows: slice) -> Disturbance:
        """The same disturbance restricted to runs ``rows`` of a batch."""
        if self._sin is math.sin:
            raise ValueError("select needs a disturbance of a batch of runs")
        out = copy.copy(self)
        out._left = [p[rows] for p in self._left]
        out._right = out._left if self._right is self._left else [p[rows] for p in self._right]
        if self._noise is not None:
            omega, phi, scale = self._noise
            out._noise = (omega[..., rows], phi[..., rows], scale)
        return out

    def _sines(self, t: float, phase: list) -> list:
        """The sines of one side with its phases (slider 1, slider 2, wheel)."""
        sin = self._sin
        p1, p2, pw = phase
        s1 = s2 = 0.0
        for a, w in self._slider:
            s1 = s1 + a * sin(w * t + p1)
            s2 = s2 + a * sin(w * t + p2)
        aw, ww = self._wheel
        return [s1, s2, aw * sin(ww * t + pw)]

    def values(self, t: float) -> list:
        """d(t) for the six joints: [left q1, q2, φ, right q1, q2, φ]."""
        left = self._sines(t, self._left)
        out = left * 2 if self._right is self._left else left + self._sines(t, self._right)
        if self._noise is not None:
            omega, phi, scale = self._noise
            noise = scale * np.sin(omega * t + phi).sum(axis=1)
            out = [
                o + n
                for o, n in zip(out, noise.tolist() if noise.ndim == 1 else noise, strict=True)
            ]
        return out
