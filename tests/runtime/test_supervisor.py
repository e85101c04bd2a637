"""Every abort cause of the supervisor on hand-made states, and output saturation."""

from __future__ import annotations

import math

import numpy as np
import pytest
from allocations import retained_bytes
from hypothesis import given
from hypothesis import strategies as st

from umac_ctrl.errors import UsageError
from umac_ctrl.runtime.supervisor import AbortCause, Supervisor

NAMES = ["s1", "s2", "wheel"]


def sup(**kw) -> Supervisor:
    args = dict(
        names=NAMES,
        limits_lo=np.array([0.1, 0.1, -1.0]),
        limits_hi=np.array([0.5, 0.5, 20.0]),
        following_error_limit=np.array([0.02, 0.02, 0.2]),
        max_comm_failures=3,
        max_echo_lag=10,
    )
    args.update(kw)
    return Supervisor(**args)


Q_OK = np.array([0.2, 0.3, 1.0])
ZERO = np.zeros(3)


def test_a_good_state_passes():
    s = sup()
    assert s.check_state(Q_OK, ZERO, np.array([0.019, -0.019, 0.19])) is None
    assert s.check_output(np.array([1.0, -2.0, 3.0])) is None


NF, LIM, FE = AbortCause.NON_FINITE_STATE, AbortCause.JOINT_LIMIT, AbortCause.FOLLOWING_ERROR
Z3 = [0, 0, 0]


@pytest.mark.parametrize(
    ("q", "dq", "e", "cause", "words"),
    [
        ([0.2, math.nan, 1.0], Z3, Z3, NF, ["s2", "q", "nan"]),
        ([0.2, 0.3, 1.0], [0, 0, math.inf], Z3, NF, ["wheel", "dq", "inf"]),
        ([0.09, 0.3, 1.0], Z3, Z3, LIM, ["s1", "0.09", "[0.1, 0.5]"]),
        ([0.2, 0.3, 20.5], Z3, Z3, LIM, ["wheel", "20.5", "[-1, 20]"]),
        ([0.2, 0.3, 1.0], Z3, [0, -0.03, 0], FE, ["s2", "0.03", "0.02"]),
        ([0.2, 0.3, 1.0], Z3, [0, 0, 0.25], FE, ["wheel", "0.25", "0.2"]),
    ],
)
def test_state_aborts(q, dq, e, cause, words):
    # Lists of floats, as the loop passes them.
    abort = sup().check_state(*([float(x) for x in v] for v in (q, dq, e)))
    assert abort is not None and abort.cause is cause
    for w in words:
        assert w in abort.reason
    assert str(abort).startswith(cause.value + ": ")


def test_a_sum_that_overflows_is_not_taken_for_a_non_finite_value():
    s = sup(limits_hi=np.array([0.5, 0.5, 2e308]))
    assert s.check_state([0.2, 0.3, 1.7e308], [0.0, 0.0, 1.7e308], [0.0, 0.0, 0.0]) is None
    assert s.check_output([1.7e308, 1.7e308, 0.0]) is None


def test_the_first_failing_joint_is_named():
    abort = sup().check_state([0.2, math.inf, math.nan], [0.0] * 3, [0.0] * 3)
    assert "s2" in abort.reason and "inf" in abort.reason
    abort = sup().check_state([0.2, 0.3, 1.0], [0.0] * 3, [0.0, 0.05, 0.5])
    assert abort.cause is FE and "s2" in abort.reason


def test_non_finite_output_aborts():
    abort = sup().check_output(np.array([0.0, -math.inf, 0.0]))
    assert abort.cause is AbortCause.NON_FINITE_OUTPUT and "s2" in abort.reason


def test_comm_failures_abort_only_when_consecutive():
    s = sup()
    err = TimeoutError("no reply")
    assert s.comm_failed(err) is None
    assert s.comm_failed(err) is None
    s.comm_ok()
    assert s.comm_failed(err) is None
    assert s.comm_failed(err) is None
    abort = s.comm_failed(err)
    assert abort.cause is AbortCause.COMM_FAILURES
    assert "3 consecutive" in abort.reason and "TimeoutError: no reply" in abort.reason


@pytest.mark.parametrize(
    ("hb", "echo", "ok"),
    [(0, 0, True), (10, 0, True), (11, 0, False), (5, 6, False), (0, -1, True)],
)
def test_heartbeat_echo(hb, echo, ok):
    abort = sup().check_echo(hb, echo)
    assert (abort is None) is ok
    if not ok:
        assert abort.cause is AbortCause.HEARTBEAT_ECHO and str(echo) in abort.reason


def test_saturation_clips_in_place_and_counts():
    s = sup()
    pct = np.array([50.0, 150.0, -300.0])
    assert s.saturate(pct) == 2
    assert pct.tolist() == [50.0, 100.0, -100.0]
    assert s.saturate(np.array([100.0, -100.0, 0.0])) == 0
    assert (s.saturated_cycles, s.saturated_samples) == (1, 2)


def test_bad_counts_are_refused():
    with pytest.raises(ValueError):
        sup(max_comm_failures=0)
    assert not issubclass(ValueError, UsageError)


def test_a_passing_cycle_allocates_nothing():
    s = sup()
    e = np.array([0.001, 0.001, 0.01])
    u = np.array([10.0, 20.0, 1.0])
    pct = np.array([10.0, 20.0, 1.0])

    def cycle():
        s.check_state(Q_OK, ZERO, e)
        s.check_output(u)
        s.saturate(pct)
        s.check_echo(5, 4)
        s.comm_ok()

    assert retained_bytes(cycle, 5000) == 0


def test_a_killed_amplifier_names_the_first_killed_motor():
    s = sup()
    assert s.check_amps(np.array([True, True, True]), [1, 2, 3]) is None
    abort = s.check_amps(np.array([True, False, False]), [1, 2, 3])
    assert abort.cause is AbortCause.MOTORS_KILLED and "motor #2 (s2)" in abort.reason


@given(st.lists(st.one_of(st.floats(-300.0, 300.0), st.sampled_from(
    [100.0, -100.0, math.nan, math.inf, -math.inf])), min_size=1, max_size=6))
def test_saturation_is_numpys_clip_and_count(values):
    pct = list(values)
    want = np.clip(np.array(values), -100.0, 100.0)
    clipped = int(np.count_nonzero(np.abs(np.array(values)) > 100.0))
    s = sup()
    assert s.saturate(pct) == clipped
    np.testing.assert_array_equal(pct, want)
    assert s.saturated_cycles == (1 if clipped else 0)
