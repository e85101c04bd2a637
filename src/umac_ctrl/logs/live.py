"""A Foxglove WebSocket server for the channels of a run log (the Foxglove SDK's server).

Used by the writer process, which publishes every message it writes to the file, and by
``umac-ctrl log serve``, which plays a log back. The SDK serves on threads of its own and keeps
a bounded queue per client (when it is full the oldest message goes; a client whose control
messages back up is disconnected), so publishing never waits for a client.
"""

from __future__ import annotations

import os
import threading
import time
from collections.abc import Iterable

import foxglove
from foxglove.websocket import Capability, ServerListener

from umac_ctrl.logs.channels import ChannelSpec
from umac_ctrl.logs.errors import LogError
from umac_ctrl.logs.live_address import LiveAddress

# Messages queued per client: at 1 kHz (three per-cycle channels) about 1.4 s of data.
BACKLOG = 4096
# Before the server stops, its sender threads get this long to deliver what is queued (the
# last rows and the stop event of a run, the end of a played-back log).
LINGER_S = 0.3
# Beside a run, the SDK's sender threads run at the lowest priority: when the CPU is short they
# fall behind and the SDK drops the oldest messages, instead of taking time from the loop or
# the emulator.
SENDER_NICE = 19


class _Listener(ServerListener):
    """Sets ``subscribed`` when any client subscribes to any channel (the SDK's callback)."""

    def __init__(self) -> None:
        super().__init__()
        self.subscribed = threading.Event()

    def on_subscribe(self, client, channel) -> None:
        self.subscribed.set()


class LiveServer:
    """Serves ``channels`` at ``address``; ``publish`` sends a message to its subscribers.
    ``beside_run``: the server shares the machine with a run (its senders yield to it)."""

    def __init__(self, address: LiveAddress, channels: Iterable[ChannelSpec], *,
                 name: str, beside_run: bool = False) -> None:
        # A viewer that goes away (a closed tab, a reset) is not the run's problem: the SDK
        # would print it on the run's stderr, through the status line. A failed bind still
        # raises below.
        foxglove.set_log_level("CRITICAL")
        before = _thread_ids()
        self._context = foxglove.Context()
        self._channels = {
            spec.topic: foxglove.Channel(
                spec.topic, message_encoding=spec.message_encoding, context=self._context,
                schema=foxglove.Schema(name=spec.schema_name, encoding=spec.schema_encoding,
                                       data=spec.schema_data),
                metadata=dict(spec.metadata))
            for spec in channels
        }
        self._listener = _Listener()
        try:
            self._server = foxglove.start_server(
                name=name, host=address.host, port=address.port, context=self._context,
                capabilities=[Capability.Time], server_listener=self._listener,
                message_backlog_size=BACKLOG)
        except Exception as exc:  # the SDK raises its own error types for a refused bind
            raise LogError(f"--live: cannot serve on {address}: {exc}") from None
        if beside_run:
            for tid in _thread_ids() - before:
                os.setpriority(os.PRIO_PROCESS, tid, SENDER_NICE)  # on Linux, per thread
        self.address = LiveAddress(address.host, self._server.port)
        self._stopped = False

    @property
    def url(self) -> str:
        """The WebSocket URL to open in Foxglove."""
        return f"ws://{self.address}"

    @property
    def subscribed(self) -> threading.Event:
        """Set once a client has subscribed to a channel."""
        return self._listener.subscribed

    def publish(self, topic: str, data: bytes, log_time_ns: int) -> None:
        """Send one encoded message on ``topic`` to its subscribers (none: nothing to do)."""
        self._channels[topic].log(data, log_time=log_time_ns)

    def broadcast_time(self, time_ns: int) -> None:
        """Tell the clients the current time of the data (the Time capability)."""
        self._server.broadcast_time(time_ns)

    def stop(self) -> None:
        """Deliver what is queued, close every connection and stop serving. Idempotent."""
        if self._stopped:
            return
        self._stopped = True
        time.sleep(LINGER_S)
        self._server.stop()
        for channel in self._channels.values():
            channel.close()


def _thread_ids() -> set[int]:
    """The kernel ids of this process's threads (none where /proc does not list them)."""
    try:
        return {int(tid) for tid in os.listdir("/proc/self/task")}
    except FileNotFoundError:
        return set()
