"""The plant's step is fine enough: halving it moves the tracking metrics by < 1 %."""

import numpy as np
import pytest

from hil_sim.integrators import METHODS, substeps
from hil_sim.plant import Plant
from umac_ctrl.config import override
from umac_ctrl.simulation import PLANT_METHOD, simulate_run

KEYS = ("rmse", "masse", "masse_ex_tank")


def metrics(res):
    return np.array([[m[k] for k in KEYS] for m in res.metrics])


def halving_change(cfg, kappa, duration):
    cfg = override(cfg, "plant.uncertainty_scale", kappa)
    dt = 1.0 / cfg.loop.rate_hz
    # The step simulate really takes: dt, or dt split further for stiff friction (large κ).
    k = substeps(dt, METHODS[PLANT_METHOD].max_step(Plant(cfg.machine, cfg.plant).stiffness()))
    coarse = simulate_run(cfg, "iftstsmc", duration=duration, substeps=k)
    fine = simulate_run(cfg, "iftstsmc", duration=duration, substeps=2 * k)
    assert not coarse.diverged and not fine.diverged
    assert not np.array_equal(coarse.e, fine.e)  # the step really changed
    return np.abs(metrics(fine) / metrics(coarse) - 1.0)


def test_halving_the_plant_step(cfg):
    # 10 s spans the initial error, the tank entry (slam near 4.3 s) and both MASSE windows.
    change = halving_change(cfg, 1.0, 10.0)
    assert change.max() < 0.01, change


@pytest.mark.slow
@pytest.mark.parametrize("kappa", [1.0, 10.0])
def test_halving_the_plant_step_over_the_whole_cycle(cfg, kappa):
    change = halving_change(cfg, kappa, None)
    assert change.max() < 0.01, change
