"""The end-of-run tracking metrics (RMSE, MASSE, convergence time), in constant memory.

Keeping every cycle's time and error for ``tracking_metrics`` at the end would cost 56 bytes
per cycle for six joints, pages the kernel maps in as the run writes them: the loop's resident
memory would grow for as long as it runs (issue #8: +47.5 MiB over a 900-s soak). Instead the
samples go into one fixed block that is folded into running figures each time it fills; a
cycle costs one row write, and every ``DEFAULT_BLOCK``-th cycle one fold.

The figures are those of ``umac_ctrl.control.metrics`` over the whole run: MASSE and the
convergence time come from its own functions applied block by block, and the RMSE sums the
squares in sample order, which is the order numpy's column reduction uses, so the result is
bit-identical for two or more joints (for one joint numpy sums pairwise and the last bits may
differ).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from umac_ctrl.control.metrics import convergence_time, masse

# Rows folded at once. A fold costs tens of µs, mostly per call, and lands on the cycle that
# fills the block: 256 keeps that well under a cycle's own compute time at 1 kHz while
# adding a fraction of a µs per cycle on average.
DEFAULT_BLOCK = 256


class RunningMetrics:
    """Accumulate ``(t, e)`` samples and report ``tracking_metrics``' rows for them.

    ``t`` must increase strictly from sample to sample and ``e`` (n,) be finite (the service
    adds only cycles the supervisor passed). ``threshold`` is the convergence threshold, a
    scalar or (n,).
    """

    def __init__(self, names: Sequence[str], t_ss: float, tank_window: tuple[float, float],
                 threshold: float | Sequence[float], block: int = DEFAULT_BLOCK) -> None:
        if block < 1:
            raise ValueError(f"block must be >= 1, got {block}")
        n = len(names)
        self.names = list(names)
        self.t_ss = float(t_ss)
        self.tank_window = (float(tank_window[0]), float(tank_window[1]))
        self.threshold = np.broadcast_to(np.asarray(threshold, dtype=float), (n,)).copy()
        self._folded = 0  # samples in the running figures
        self._t = np.zeros(block)
        self._e = np.zeros((block, n))
        self._m = 0  # rows in the block not folded yet
        # Row 0 carries the running sum into each fold, so that it is added in sample order.
        self._sq = np.zeros((block + 1, n))
        self._sumsq = np.zeros(n)
        # NaN until a sample falls in the window, as masse reports an empty window.
        self._masse = np.full(n, np.nan)
        self._masse_ex = np.full(n, np.nan)
        self._conv = np.full(n, np.inf)

    def add(self, t: float, e: np.ndarray) -> None:
        """Account one sample: time ``t`` (s) and tracking errors ``e`` (n,)."""
        m = self._m
        self._t[m] = t
        self._e[m] = e
        self._m = m + 1
        if self._m == self._t.shape[0]:
            self._fold()

    def _fold(self) -> None:
        m = self._m
        if m == 0:
            return
        t, e = self._t[:m], self._e[:m]
        sq = self._sq[:m + 1]
        sq[0] = self._sumsq
        np.multiply(e, e, out=sq[1:])
        np.add.reduce(sq, axis=0, out=self._sumsq)
        # fmax ignores the NaN of a window this block has no sample in.
        np.fmax(self._masse, masse(t, e, self.t_ss), out=self._masse)
        np.fmax(self._masse_ex, masse(t, e, self.t_ss, exclude=self.tank_window),
                out=self._masse_ex)
        ct = convergence_time(t, e, self.threshold)
        # ct == t[0]: the block stayed below the threshold throughout, so a settling time
        # found earlier stands; inf there means the previous block ended above, and the run
        # settled at this block's first sample.
        keep = (ct == t[0]) & np.isfinite(self._conv)
        np.copyto(self._conv, ct, where=~keep)
        self._folded += m
        self._m = 0

    @property
    def count(self) -> int:
        """Samples added so far."""
        return self._folded + self._m

    def result(self) -> list[dict]:
        """One dict per joint: {name, rmse, masse, masse_ex_tank, convergence_time}, as
        ``tracking_metrics`` gives for every sample added so far (NaN RMSE when none was)."""
        self._fold()
        n = self._folded
        rmse = np.sqrt(self._sumsq / n) if n else np.full(len(self.names), np.nan)
        return [{"name": name, "rmse": float(rmse[j]), "masse": float(self._masse[j]),
                 "masse_ex_tank": float(self._masse_ex[j]),
                 "convergence_time": float(self._conv[j]) if np.isfinite(self._conv[j])
                 else None}
                for j, name in enumerate(self.names)]
