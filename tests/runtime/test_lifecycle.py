"""Lifecycle transitions and the stop-signal flag."""

from __future__ import annotations

import os
import signal
import threading

import pytest

from umac_ctrl.runtime.lifecycle import Lifecycle, LifecycleError, State, StopSignals

ORDER = [State.CONNECTED, State.ARMED, State.RUNNING, State.STOPPING, State.STOPPED]


def test_the_normal_path():
    lc = Lifecycle()
    for s in ORDER:
        lc.advance(s)
        assert lc.state is s


@pytest.mark.parametrize(
    "stop_from", [State.DISCONNECTED, State.CONNECTED, State.ARMED, State.RUNNING]
)
def test_stopping_is_reachable_from_any_live_state(stop_from):
    lc = Lifecycle()
    for s in ORDER[: ORDER.index(stop_from) + 1] if stop_from is not State.DISCONNECTED else []:
        lc.advance(s)
    assert lc.state is stop_from
    lc.advance(State.STOPPING)
    assert lc.state is State.STOPPING
    lc.advance(State.STOPPED)
    assert lc.state is State.STOPPED


@pytest.mark.parametrize(
    ("path", "bad"),
    [
        ([], State.ARMED),
        ([], State.RUNNING),
        ([State.CONNECTED], State.RUNNING),
        ([State.CONNECTED, State.ARMED, State.RUNNING, State.STOPPING], State.STOPPING),
        (ORDER, State.STOPPING),
        (ORDER, State.CONNECTED),
    ],
)
def test_illegal_transitions_raise(path, bad):
    lc = Lifecycle()
    for s in path:
        lc.advance(s)
    before = lc.state
    with pytest.raises(LifecycleError, match=f"from {before.value} to {bad.value}$"):
        lc.advance(bad)
    assert lc.state is before  # a refused transition leaves the state as it was


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM])
def test_signals_set_the_flag_and_handlers_are_restored(sig):
    before = signal.getsignal(sig)
    with StopSignals() as stop:
        assert stop.installed
        assert stop.received is None
        os.kill(os.getpid(), sig)
        assert stop.received is sig
    assert not stop.installed
    assert signal.getsignal(sig) is before


def test_the_first_signal_is_the_stop_reason():
    with StopSignals() as stop:
        os.kill(os.getpid(), signal.SIGTERM)
        os.kill(os.getpid(), signal.SIGINT)
        assert stop.received is signal.SIGTERM


def test_outside_the_main_thread_nothing_is_installed():
    seen = []

    def body():
        with StopSignals() as stop:
            seen.append(stop.installed)

    t = threading.Thread(target=body)
    t.start()
    t.join()
    assert seen == [False]
