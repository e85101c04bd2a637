"""The host's request rhythm (hil_sim.rhythm): when the next request is due, and when there is
no rhythm to follow. Times are given, not measured, so every figure is exact."""

from __future__ import annotations

import pytest

from hil_sim.rhythm import MAX_PERIOD_S, POLL_LEAD_S, POLL_TAIL_S, SMOOTHING, RequestRhythm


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
