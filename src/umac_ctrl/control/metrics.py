"""Tracking metrics on logged arrays (docs/CONTROL.md "Metrics"): RMSE, MASSE, convergence time.

``t`` is (N,) seconds, ascending; ``e`` is (N, n) tracking errors in joint units (a 1-D
``e`` is one joint). Windows with no samples give NaN; a joint that never converges gives inf
(``tracking_metrics`` reports it as None, for JSON).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np


def _errors(e: np.ndarray) -> np.ndarray:
    e = np.asarray(e, dtype=float)
    if e.ndim == 1:
        e = e[:, None]
    if e.ndim != 2:
        raise ValueError(f"e must be (N,) or (N, n), got {e.shape}")
    return e


def _arrays(t: np.ndarray, e: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    t = np.asarray(t, dtype=float)
    e = _errors(e)
    if t.ndim != 1 or e.shape[0] != t.shape[0]:
        raise ValueError(f"t must be (N,) and e (N, n) with the same N, got {t.shape} and "
                         f"{e.shape}")
    if t.size > 1 and np.any(np.diff(t) < 0.0):
        raise ValueError("t must be non-decreasing")
    return t, e


def _max_abs(e: np.ndarray, keep: np.ndarray) -> np.ndarray:
    if not keep.any():
        return np.full(e.shape[1], np.nan)
    return np.abs(e[keep]).max(axis=0)


def rmse(e: np.ndarray) -> np.ndarray:
    """Root mean square of each column of ``e`` over the whole run."""
    e = _errors(e)
    if e.shape[0] == 0:
        return np.full(e.shape[1], np.nan)
    return np.sqrt(np.mean(e * e, axis=0))


def masse(t: np.ndarray, e: np.ndarray, t_ss: float,
          exclude: tuple[float, float] | None = None) -> np.ndarray:
    """Maximum |e| per joint over t ≥ t_ss, leaving out ``exclude`` = [a, b] if given."""
    t, e = _arrays(t, e)
    keep = t >= t_ss
    if exclude is not None:
        a, b = exclude
        keep &= ~((t >= a) & (t <= b))
    return _max_abs(e, keep)


def convergence_time(t: np.ndarray, e: np.ndarray, threshold: float | Sequence[float]
                     ) -> np.ndarray:
    """Per joint, the first time after which |e| stays below ``threshold`` (scalar or (n,)).

    t[0] if it is below from the start, inf if the last sample is not below.
    """
    t, e = _arrays(t, e)
    thr = np.broadcast_to(np.asarray(threshold, dtype=float), (e.shape[1],))
    out = np.full(e.shape[1], np.inf)
    if t.size == 0:
        return out
    above = np.abs(e) >= thr
    for j in range(e.shape[1]):
        idx = np.flatnonzero(above[:, j])
        if idx.size == 0:
            out[j] = t[0]
        elif idx[-1] < t.size - 1:
            out[j] = t[idx[-1] + 1]
    return out


def tracking_metrics(t: np.ndarray, e: np.ndarray, names: Sequence[str], t_ss: float,
                     tank_window: tuple[float, float],
                     threshold: float | Sequence[float]) -> list[dict]:
    """One dict per joint: {name, rmse, masse, masse_ex_tank, convergence_time} (floats/None)."""
    t, e = _arrays(t, e)
    if len(names) != e.shape[1]:
        raise ValueError(f"{len(names)} names for {e.shape[1]} joints")
    r = rmse(e)
    m = masse(t, e, t_ss)
    mx = masse(t, e, t_ss, exclude=tank_window)
    ct = convergence_time(t, e, threshold)
    return [{"name": name, "rmse": float(r[j]), "masse": float(m[j]),
             "masse_ex_tank": float(mx[j]),
             "convergence_time": float(ct[j]) if np.isfinite(ct[j]) else None}
            for j, name in enumerate(names)]
