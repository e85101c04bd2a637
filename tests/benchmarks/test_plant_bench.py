"""Plant, nominal model and simulate figures (docs/PLANT.md "Integration" / issue targets: one
derivative of both sides ≤ 30 µs; a full 26-s IFTSTSMC cycle ≤ 2.6 s wall; ``--runs 64`` ≥ 100× real
time aggregate). Medians are what to quote. Run by hand:
``python -m pytest tests/benchmarks/test_plant_bench.py -m benchmark --benchmark-enable -q``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hil_sim.batch import BatchPlant
from hil_sim.integrators import METHODS
from hil_sim.plant import Plant
from hil_sim.plant_sim import PlantSim
from umac_ctrl.config import default_config_path, load_config
from umac_ctrl.mechanism import inverse_kinematics
from umac_ctrl.simulation import simulate_batch, simulate_run

pytestmark = pytest.mark.benchmark

CFG = load_config(default_config_path())
TOP = list(inverse_kinematics(0.0725, -0.95, 2.0, CFG.machine.geometry)) * 2
X = [*TOP, 0.05, -0.04, 1.5, 0.05, -0.04, 1.4]
TAU = [-380.0, -100.0, 2.0, -380.0, -100.0, 2.0]


def test_derivative_both_sides(benchmark):
    plant = Plant(CFG.machine, CFG.plant)
    dx = benchmark(plant.derivative_list, 4.5, X, TAU)
    assert len(dx) == 12


@pytest.mark.parametrize("method", list(METHODS))
def test_plant_step_1ms(benchmark, method):
    sim = PlantSim(Plant(CFG.machine, CFG.plant), TOP, [0.0] * 6, method=method)
    benchmark(sim.step, 1e-3, TAU)
    assert np.isfinite(sim.q).all()


def test_nominal_mass(benchmark):
    model = Plant(CFG.machine, CFG.plant).nominal_model()
    m = benchmark(model.mass, np.array(TOP))
    assert m.shape == (6, 6)


def test_nominal_bias(benchmark):
    model = Plant(CFG.machine, CFG.plant).nominal_model()
    b = benchmark(model.bias, np.array(TOP), np.array(X[6:]))
    assert b.shape == (6,)


def test_batch_plant_step_64_runs(benchmark):
    sim = PlantSim(BatchPlant(CFG.machine, CFG.plant, 64), TOP, np.zeros(6), method="midpoint")
    benchmark(sim.step, 1e-3, np.tile(TAU, (64, 1)))
    assert np.isfinite(sim.q).all()


def test_simulate_full_cycle_iftstsmc(benchmark):
    res = benchmark.pedantic(simulate_run, args=(CFG, "iftstsmc"), rounds=3, iterations=1)
    assert not res.diverged


def test_simulate_monte_carlo_64_runs_2s(benchmark):
    """Aggregate real-time factor = 64 × 2 s / the median printed here."""
    res = benchmark.pedantic(
        simulate_batch,
        args=(CFG, "iftstsmc"),
        kwargs={"runs": 64, "duration": 2.0},
        rounds=1,
        iterations=1,
    )
    assert not res.diverged.any()
