"""The in-process run driver: initial state, the hardware model, saturation accounting."""

import itertools

import numpy as np
import pytest

from umac_ctrl.config import override
from umac_ctrl.simulation import simulate_batch, simulate_run


def test_run_starts_at_the_configured_initial_error(cfg):
    res = simulate_run(cfg, "pd", duration=0.05)
    np.testing.assert_allclose(res.e[0], cfg.trajectory.initial_error, rtol=0, atol=1e-15)
    assert res.t[-1] == 0.05 and len(res.t) == 51 and not res.diverged


def test_hardware_model_reads_whole_encoder_counts(cfg):
    res = simulate_run(cfg, "iftstsmc", duration=0.2, hardware_model=True)
    cpu = np.array([j.counts_per_unit for j in cfg.machine.joints])
    counts = res.q * cpu
    np.testing.assert_allclose(counts, np.rint(counts), rtol=0, atol=1e-6)
    ideal = simulate_run(cfg, "iftstsmc", duration=0.2)
    assert not np.array_equal(res.e, ideal.e)
    assert np.abs(res.e[-1] - ideal.e[-1]).max() < 1e-3  # same loop, small differences


def test_saturation_is_counted_and_clipped_by_the_amplifiers(cfg):
    weak = override(cfg, "machine.joints[0].output_scale", 50.0)  # far below gravity
    ideal = simulate_run(weak, "iftstsmc", duration=0.3)
    hw = simulate_run(weak, "iftstsmc", duration=0.3, hardware_model=True)
    assert ideal.saturation[0] > 0.9 and ideal.saturation[1] == 0.0
    # Ideal: the plant still gets the unsaturated force; hardware: at most 50 N, so it sags.
    assert abs(ideal.e[-1, 0]) < 2e-3 < abs(hw.e[-1, 0])


def test_batch_rmse_per_run(cfg):
    res = simulate_batch(cfg, "ftstsmc", runs=4, duration=0.3, seed=1)
    assert res.rmse.shape == (4, 6) and not res.diverged.any()
    assert len(np.unique(res.rmse[:, 0])) == 4  # the runs really differ
    again = simulate_batch(cfg, "ftstsmc", runs=4, duration=0.3, seed=1)
    np.testing.assert_array_equal(res.rmse, again.rmse)


def test_study_parts_depend_on_the_run_count_only():
    from umac_ctrl.simulation import MAX_PART, study_parts

    assert study_parts(1) == [slice(0, 1)]
    assert study_parts(64) == [slice(0, 64)]
    assert study_parts(2 * MAX_PART) == [slice(0, MAX_PART), slice(MAX_PART, 2 * MAX_PART)]
    parts = study_parts(3 * MAX_PART + 1)
    assert len(parts) == 4 and parts[0].start == 0 and parts[-1].stop == 3 * MAX_PART + 1
    assert all(a.stop == b.start for a, b in itertools.pairwise(parts))


@pytest.mark.parametrize("spread", [0.0, 0.1])
def test_batch_gives_the_same_numbers_in_one_process_or_two(cfg, spread):
    from umac_ctrl.simulation import MAX_PART

    runs = MAX_PART + 3  # two parts
    one = simulate_batch(cfg, "iftstsmc", runs=runs, duration=0.1, seed=5, workers=1,
                         asymmetry_spread=spread)
    two = simulate_batch(cfg, "iftstsmc", runs=runs, duration=0.1, seed=5, workers=2,
                         asymmetry_spread=spread)
    np.testing.assert_array_equal(one.rmse, two.rmse)
    np.testing.assert_array_equal(one.diverged, two.diverged)


def test_a_part_keeps_the_parameters_its_runs_have_in_the_whole_study(cfg):
    from hil_sim.batch import BatchPlant

    plant = BatchPlant(cfg.machine, cfg.plant, 4, seed=2, rows=slice(1, 3))
    full = BatchPlant(cfg.machine, cfg.plant, 4, seed=2)
    assert plant.runs == 2
    np.testing.assert_array_equal(plant.load_factor, full.load_factor[1:3])
    np.testing.assert_array_equal(plant.friction_factor, full.friction_factor[1:3])
    np.testing.assert_array_equal(np.array(plant.disturbance.values(0.7)[0]),
                                  np.array(full.disturbance.values(0.7)[0])[1:3])


def test_error_tally_marks_a_run_that_left_its_bound_or_went_nan():
    from umac_ctrl.simulation import ErrorTally

    tally = ErrorTally(3, 2)
    bound = np.array([1.0, 1.0])
    tally.add(np.array([[0.1, 0.2], [5.0, 0.0], [0.3, 0.1]]))  # run 1 leaves its bound ...
    tally.add(np.array([[0.1, 0.2], [0.0, 0.0], [np.nan, 0.1]]))  # ... comes back; run 2 NaN
    tally.add(np.array([[0.1, 0.2], [0.0, 0.0], [0.3, 0.1]]))  # and run 2 looks fine again
    finite = np.zeros((3, 2))
    np.testing.assert_array_equal(tally.survivors(bound, finite), [True, False, False])
    last = finite.copy()
    last[0, 1] = np.inf  # run 0's last input: no error after it will show the blow-up
    np.testing.assert_array_equal(tally.survivors(bound, last), [False, False, False])
    np.testing.assert_allclose(tally.rmse(3)[0], [0.1, 0.2])
    assert np.isnan(tally.rmse(3)[2, 0])


@pytest.mark.parametrize("duration", [-0.1, float("nan")])
def test_a_negative_or_nan_duration_is_refused(cfg, duration):
    with pytest.raises(ValueError, match="duration"):
        simulate_batch(cfg, "pd", runs=2, duration=duration)
    with pytest.raises(ValueError, match="duration"):
        simulate_run(cfg, "pd", duration=duration)


def test_a_batch_whose_runs_all_diverge_reports_them_without_a_table_of_numbers(cfg):
    from umac_ctrl.config import override

    tight = override(cfg, "safety.following_error_limit", [1e-7] * 6)  # 100x: 10 um
    res = simulate_batch(tight, "pd", runs=3, duration=0.2)
    assert res.diverged.all() and np.isnan(res.rmse).all()


def test_a_single_run_records_the_rod_load_only_when_asked(cfg):
    plain = simulate_run(cfg, "pd", duration=0.1)
    measured = simulate_run(cfg, "pd", duration=0.1, rod_load=True)
    assert plain.rod_peak is None and measured.rod_peak == (0.0, 0.0)  # identical sides
    np.testing.assert_array_equal(plain.e, measured.e)  # measuring changes nothing
