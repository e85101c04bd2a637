"""The host's request rhythm (hil_sim.rhythm): when the next request is due, and when there is
no rhythm to follow. Times are given, not measured, so every figure is exact."""

from __future__ import annotations

import pytest

from hil_sim.rhythm import (
    FLOOR_CREEP_S,
    MAX_PERIOD_S,
    POLL_LEAD_S,
    POLL_TAIL_S,
    SMOOTHING,
    RequestRhythm,
)


def _rhythm(*times: float) -> RequestRhythm:
    r = RequestRhythm()
    for t in times:
        r.arrived(t)
    return r


def test_no_rhythm_before_two_requests():
    assert RequestRhythm().expected(0.0) is None
    assert _rhythm(1.0).expected(1.0) is None
    assert _rhythm(1.0).poll_window(1.0) is None


def test_a_steady_cycle_gives_its_next_request():
    r = _rhythm(*(10.0 + k * 1e-3 for k in range(50)))
    assert r.period == pytest.approx(1e-3, abs=1e-12)
    due = 10.0 + 50 * 1e-3
    assert r.expected(due - 5e-4) == pytest.approx(due, abs=1e-12)
    start, end = r.poll_window(due - 5e-4)
    assert start == pytest.approx(due - POLL_LEAD_S) and end == pytest.approx(due + POLL_TAIL_S)


def test_the_period_follows_a_changed_rate_smoothly():
    r = _rhythm(0.0, 1e-3, 2e-3)
    r.arrived(2e-3 + 2e-3)  # one gap of 2 ms (a skipped cycle)
    assert r.period == pytest.approx(1e-3 + SMOOTHING * 1e-3)


def test_a_pause_ends_the_rhythm_until_two_requests_come_again():
    r = _rhythm(0.0, 1e-3, 2e-3)
    r.arrived(2e-3 + MAX_PERIOD_S + 1e-3)
    assert r.expected(r.last) is None
    r.arrived(r.last + 1e-3)
    assert r.expected(r.last) == pytest.approx(r.last + 1e-3)


def test_an_overdue_request_is_given_up_after_the_tail():
    r = _rhythm(0.0, 1e-3)
    assert r.expected(2e-3 + POLL_TAIL_S * 0.5) == pytest.approx(2e-3)
    assert r.expected(2e-3 + POLL_TAIL_S * 1.5) is None


def test_on_a_steady_cycle_the_earliest_next_request_is_the_expected_one():
    r = _rhythm(*(10.0 + k * 1e-3 for k in range(50)))
    assert r.earliest(r.last) == r.expected(r.last)


def test_a_late_request_does_not_move_the_earliest_next_one_later():
    r = _rhythm(*(k * 1e-3 for k in range(50)))
    r.arrived(50e-3 + 40e-6)  # 40 µs late
    # One (smoothed) period and the creep on from the last one on the grid, not 40 µs.
    assert r.floor == pytest.approx(49e-3 + r.period + FLOOR_CREEP_S, abs=1e-12)
    assert r.floor < r.last - 30e-6
    assert r.earliest(r.last) == pytest.approx(r.floor + r.period, abs=1e-12)
    assert r.earliest(r.last) < r.expected(r.last) - 30e-6


def test_an_early_request_moves_it_earlier_at_once():
    r = _rhythm(*(k * 1e-3 for k in range(50)))
    r.arrived(50e-3 - 20e-6)
    assert r.floor == r.last
    assert r.earliest(r.last) == r.expected(r.last)


def test_skipped_cycles_keep_the_envelope_on_the_grid():
    r = _rhythm(*(k * 1e-3 for k in range(50)))
    r.arrived(51e-3)  # the request of 50 ms never came
    assert r.floor == r.last  # on the grid, two periods on: not a period behind


def test_a_host_whose_phase_moved_later_is_followed_within_creep_steps():
    r = _rhythm(*(k * 1e-3 for k in range(50)))
    shift = 20e-6
    for k in range(50, 50 + round(shift / FLOOR_CREEP_S) + 20):
        r.arrived(k * 1e-3 + shift)
        assert r.floor <= r.last
    assert r.floor == r.last  # caught up: the envelope is on the new phase


def test_no_earliest_without_a_rhythm():
    assert _rhythm(1.0).earliest(1.0) is None
    r = _rhythm(0.0, 1e-3)
    assert r.earliest(2e-3 + POLL_TAIL_S * 1.5) is None
