"""Real-time set-up: applied or refused with a reason, never a crash, and fully undone."""

from __future__ import annotations

import gc
import os
import threading

from umac_ctrl.runtime.realtime import RealtimeOptions, apply_realtime, set_timer_slack


def test_everything_is_applied_or_refused_and_restore_puts_it_back():
    before = (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0))
    gc_was = gc.isenabled()
    setup = apply_realtime(
        RealtimeOptions(sched_fifo=True, priority=10, cpu=0, mlockall=True, gc_freeze=True,
                        timer_slack_ns=1)
    )
    try:
        assert len(setup.applied) + len(setup.refused) == 5
        if any(a.startswith("SCHED_FIFO") for a in setup.applied):
            assert os.sched_getscheduler(0) == os.SCHED_FIFO
        if "gc.freeze() + gc.disable()" in setup.applied:
            assert not gc.isenabled()
    finally:
        setup.restore()
    setup.restore()  # idempotent
    assert (os.sched_getscheduler(0), os.sched_getparam(0), os.sched_getaffinity(0)) == before
    assert gc.isenabled() == gc_was


def test_refusal_is_reported_not_raised():
    # Priority 0 is invalid for SCHED_FIFO whatever the privileges: always refused.
    setup = apply_realtime(RealtimeOptions(sched_fifo=True, priority=0, gc_freeze=False))
    try:
        assert setup.applied == []
        assert len(setup.refused) == 1 and setup.refused[0].startswith("SCHED_FIFO priority 0")
        assert os.sched_getscheduler(0) != os.SCHED_FIFO
    finally:
        setup.restore()


def test_invalid_cpu_is_refused():
    setup = apply_realtime(RealtimeOptions(cpu=4096, gc_freeze=False))
    setup.restore()
    assert setup.report() == {"applied": [], "refused": [setup.refused[0]]}
    assert setup.refused[0].startswith("CPU affinity 4096")
    assert setup.cpu is None  # nothing pinned: nothing to keep the writer off


def test_set_timer_slack_returns_the_old_slack_and_sets_the_new_one():
    def run() -> list[int]:
        old = set_timer_slack(7)
        now = set_timer_slack(old)
        return [old, now, set_timer_slack(old)]

    got: list[list[int]] = []
    thread = threading.Thread(target=lambda: got.append(run()))  # per thread: leave ours be
    thread.start()
    thread.join()
    old, now, again = got[0]
    assert now == 7 and again == old
