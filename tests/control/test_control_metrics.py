"""RMSE, MASSE and convergence time on hand-made arrays."""

from __future__ import annotations

import math

import numpy as np
import pytest

from umac_ctrl.control.metrics import convergence_time, masse, rmse, tracking_metrics

T = np.arange(10.0)  # 0 … 9 s
E = np.column_stack([
    [5.0, -4.0, 3.0, 0.5, -0.2, 0.1, 0.1, -0.1, 0.05, 0.0],   # converges
    [1.0, 1.0, 1.0, 1.0, 9.0, 1.0, 1.0, 1.0, 1.0, 2.0],       # never (last sample above)
])


def test_rmse():
    np.testing.assert_allclose(rmse(E), np.sqrt(np.mean(E**2, axis=0)), rtol=1e-15)
    assert rmse(np.array([3.0, -4.0]))[0] == pytest.approx(math.sqrt(12.5))


def test_masse_windows():
    np.testing.assert_array_equal(masse(T, E, t_ss=3.0), [0.5, 9.0])
    np.testing.assert_array_equal(masse(T, E, t_ss=3.0, exclude=(3.5, 4.5)), [0.5, 2.0])
    assert np.isnan(masse(T, E, t_ss=100.0)).all()


def test_convergence_time():
    np.testing.assert_array_equal(convergence_time(T, E, 0.3), [4.0, np.inf])
    np.testing.assert_array_equal(convergence_time(T, E, [10.0, 10.0]), [0.0, 0.0])
    # "Stays below": a late excursion resets it.
    assert convergence_time(T, E[:, 0], 0.08)[0] == 8.0


def test_tracking_metrics_dicts():
    rows = tracking_metrics(T, E, ["a", "b"], t_ss=3.0, tank_window=(3.5, 4.5),
                            threshold=[0.3, 0.3])
    assert rows[0] == {"name": "a", "rmse": pytest.approx(rmse(E)[0]), "masse": 0.5,
                       "masse_ex_tank": 0.5, "convergence_time": 4.0}
    assert rows[1]["convergence_time"] is None and rows[1]["masse_ex_tank"] == 2.0


def test_bad_shapes():
    with pytest.raises(ValueError, match="same N"):
        masse(T[:5], E, 0.0)
    with pytest.raises(ValueError, match="non-decreasing"):
        convergence_time(T[::-1], E, 1.0)
    with pytest.raises(ValueError, match="2 names for 1 joints"):
        tracking_metrics(T, E[:, 0], ["a", "b"], 0.0, (0.0, 0.0), 1.0)
