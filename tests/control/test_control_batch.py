"""The batched controller: R copies of a law stepped on (R, n) arrays equal R single controllers."""

from __future__ import annotations

import numpy as np
import pytest

from umac_ctrl.config import controller_kwargs, default_config_path, load_config
from umac_ctrl.control import CONTROLLERS, IdentityModel, make_controller
from umac_ctrl.control.batch import BatchController
from umac_ctrl.mechanism import NominalModel, inverse_kinematics

CFG = load_config(default_config_path())
RUNS = 5


def _top() -> np.ndarray:
    return np.array(list(inverse_kinematics(0.0725, -0.70, 0.0, CFG.machine.geometry)) * 2)


def _inputs(rng: np.random.Generator, k: int):
    """A reference moving through the workspace and per-run states scattered about it."""
    t = k * 1e-3
    q_ref = _top() + 0.01 * np.sin(t + np.arange(6))
    dq_ref = 0.01 * np.cos(t + np.arange(6))
    ddq_ref = -0.01 * np.sin(t + np.arange(6))
    q = q_ref + rng.normal(0.0, 2e-3, (RUNS, 6))
    dq = dq_ref + rng.normal(0.0, 2e-2, (RUNS, 6))
    return t, q, dq, q_ref, dq_ref, ddq_ref


@pytest.mark.parametrize("model_kind", ["nominal", "identity"])
@pytest.mark.parametrize("name", list(CONTROLLERS))
def test_batch_equals_single_controllers(name, model_kind):
    model = (NominalModel(CFG.machine.geometry, CFG.machine.masses) if model_kind == "nominal"
             else IdentityModel(6))
    gains = controller_kwargs(CFG, name)
    singles = [make_controller(name, 6, model, 1e-3, **gains) for _ in range(RUNS)]
    batch = BatchController(make_controller(name, 6, model, 1e-3, **gains), RUNS, model)
    rng = np.random.default_rng(7)
    for k in range(300):
        t, q, dq, q_ref, dq_ref, ddq_ref = _inputs(rng, k)
        got = batch.step(t, q, dq, q_ref, dq_ref, ddq_ref)
        want = np.array([c.step(t, q[r], dq[r], q_ref, dq_ref, ddq_ref)
                         for r, c in enumerate(singles)])
        assert got.shape == (RUNS, 6)
        # Same formulas; numpy's pow/exp may round the last bit unlike libm's.
        np.testing.assert_allclose(got, want, rtol=1e-11, atol=1e-9)
    # Where the law has a state, it moved: the comparison covered stateful steps.
    assert all(np.abs(v).max() > 0 for v in singles[0].state().values())


def test_a_non_finite_run_leaves_the_others_alone():
    model = IdentityModel(6)
    batch = BatchController(make_controller("iftstsmc", 6, model, 1e-3), 3, model)
    single = make_controller("iftstsmc", 6, model, 1e-3)
    rng = np.random.default_rng(1)
    with np.errstate(invalid="ignore"):
        for k in range(20):
            t, q, dq, q_ref, dq_ref, ddq_ref = _inputs(rng, k)
            q = q[:3].copy()
            q[1, 2] = np.nan
            got = batch.step(t, q, dq[:3], q_ref, dq_ref, ddq_ref)
            want = single.step(t, q[0], dq[0], q_ref, dq_ref, ddq_ref)
            assert np.isnan(got[1]).any()
            assert np.isfinite(got[[0, 2]]).all()
            np.testing.assert_allclose(got[0], want, rtol=1e-11, atol=1e-9)


@pytest.mark.parametrize("runs", [0, -1, 2.0, True])
def test_run_count_is_checked(runs):
    with pytest.raises(ValueError, match="runs"):
        BatchController(make_controller("pd", 6, IdentityModel(6), 1e-3), runs, IdentityModel(6))


def test_nominal_model_fused_and_batched_forms_agree():
    model = NominalModel(CFG.machine.geometry, CFG.machine.masses)
    rng = np.random.default_rng(3)
    q = _top() + rng.normal(0.0, 0.01, (4, 6))
    dq = rng.normal(0.0, 0.1, (4, 6))
    v = rng.normal(0.0, 1.0, (4, 6))
    mv, bias = model.batch_mass_times(q, dq, v)
    for r in range(4):
        mass, b = model.mass_bias(q[r], dq[r])
        np.testing.assert_array_equal(mass, model.mass(q[r]))  # M does not depend on q̇
        np.testing.assert_array_equal(b, model.bias(q[r], dq[r]))
        np.testing.assert_allclose(mv[r], mass @ v[r], rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(bias[r], b, rtol=1e-12, atol=1e-9)


def test_step_with_the_models_terms_from_the_plant_equals_the_step_that_evaluates_them():
    from hil_sim.batch import BatchPlant
    from hil_sim.plant_sim import PlantSim

    plant = BatchPlant(CFG.machine, CFG.plant, runs=RUNS, seed=2)
    model = plant.nominal_model()
    gains = controller_kwargs(CFG, "iftstsmc")
    a, b = (BatchController(make_controller("iftstsmc", 6, model, 1e-3, **gains), RUNS, model)
            for _ in range(2))
    rng = np.random.default_rng(4)
    for k in range(20):
        t, q, dq, q_ref, dq_ref, ddq_ref = _inputs(rng, k)
        sim = PlantSim(plant, q, dq)  # the plant's state list for these (q, q̇)
        terms = plant.model_terms(sim.x, model.params)
        np.testing.assert_array_equal(b.step(t, sim.q, sim.dq, q_ref, dq_ref, ddq_ref, terms),
                                      a.step(t, q, dq, q_ref, dq_ref, ddq_ref))
