"""The run lifecycle and the signals that end a run.

``disconnected → connected (read-only) → armed (watchdog running, motors closed loop, zero
output) → running → stopping → stopped``. Any state may go to ``stopping`` (that is what an
error does); every other move is only allowed from the state before it.
"""

from __future__ import annotations

import signal
import threading
from enum import StrEnum
from types import FrameType


class State(StrEnum):
    DISCONNECTED = "disconnected"
    CONNECTED = "connected"
    ARMED = "armed"
    RUNNING = "running"
    STOPPING = "stopping"
    STOPPED = "stopped"


_NEXT = {
    State.DISCONNECTED: State.CONNECTED,
    State.CONNECTED: State.ARMED,
    State.ARMED: State.RUNNING,
    State.RUNNING: State.STOPPING,
    State.STOPPING: State.STOPPED,
}


class LifecycleError(RuntimeError):
    """A transition that the lifecycle does not allow from the current state."""


class Lifecycle:
    """The current state and its allowed transitions."""

    def __init__(self) -> None:
        self.state = State.DISCONNECTED

    def advance(self, to: State) -> None:
        """Move to ``to``: the next state in order, or ``stopping`` from anywhere not stopped."""
        allowed = to is _NEXT.get(self.state) or (
            to is State.STOPPING and self.state not in (State.STOPPING, State.STOPPED)
        )
        if not allowed:
            raise LifecycleError(f"cannot go from {self.state.value} to {to.value}")
        self.state = to


class StopSignals:
    """While entered, SIGINT and SIGTERM set ``received`` instead of killing the process.

    The loop polls ``received`` once per cycle, so a signal ends the run through the same
    stopping path as any other stop. The previous handlers come back on exit. Outside the main
    thread Python cannot install handlers; then nothing is installed and ``installed`` is False.
    """

    SIGNALS = (signal.SIGINT, signal.SIGTERM)

    def __init__(self) -> None:
        self.received: signal.Signals | None = None
        self.installed = False
        self._previous: dict[int, object] = {}

    def _handler(self, signum: int, _frame: FrameType | None) -> None:
        if self.received is None:
            self.received = signal.Signals(signum)

    def __enter__(self) -> StopSignals:
        if threading.current_thread() is threading.main_thread():
            for sig in self.SIGNALS:
                self._previous[sig] = signal.signal(sig, self._handler)
            self.installed = True
        return self

    def __exit__(self, *exc_info: object) -> None:
        for sig, handler in self._previous.items():
            signal.signal(sig, handler)
        self._previous.clear()
        self.installed = False
