"""Test clients of the Foxglove WebSocket protocol, over real loopback sockets.

``FoxgloveClient`` is a well-behaved client on the ``websockets`` library: it reads the
``serverInfo`` and ``advertise`` messages, subscribes and collects message data until the
server closes. ``RawClient`` does the handshake and a subscribe by hand on a bare socket and
then misbehaves: it never reads (``stall``) or vanishes with a TCP reset (``reset``).
"""

from __future__ import annotations

import base64
import json
import os
import socket
import struct
import time
from dataclasses import dataclass, field

import numpy as np
from websockets.exceptions import ConnectionClosed
from websockets.sync.client import connect

from umac_ctrl.logs.reader import read_log, read_records
from umac_ctrl.logs.schemas import CYCLE_CHANNELS, EVENTS, LOOP_STATS

# The SDK's name of the protocol (foxglove-sdk >= 0.2x), then the ws-protocol one.
SUBPROTOCOLS = ("foxglove.sdk.v1", "foxglove.websocket.v1")
OP_MESSAGE_DATA, OP_TIME = 1, 2
_DATA_HEAD = struct.Struct("<BIQ")  # opcode, subscription id, log time


@dataclass
class Received:
    """One message data frame: the channel's topic, its log time and its payload."""

    topic: str
    log_time: int
    data: bytes


@dataclass
class FoxgloveClient:
    """A connected client; ``channels`` maps channel id to its ``advertise`` entry."""

    url: str
    server_info: dict = field(default_factory=dict)
    channels: dict[int, dict] = field(default_factory=dict)
    subprotocol: str | None = None

    def __post_init__(self) -> None:
        # Entered at once (websockets >= 17.1 warns about a connection that is not).
        self._ws = connect(self.url, subprotocols=list(SUBPROTOCOLS), open_timeout=10,
                           max_size=None).__enter__()
        self.subprotocol = self._ws.subprotocol
        self._subs: dict[int, str] = {}
        self.received: list[Received] = []
        self.times: list[int] = []

    def read_advertisements(self, topics: int, timeout_s: float = 10.0) -> None:
        """Read until ``serverInfo`` and ``topics`` channels have been advertised."""
        deadline = time.monotonic() + timeout_s
        while not self.server_info or len(self.channels) < topics:
            self._handle(self._ws.recv(timeout=max(0.0, deadline - time.monotonic())))

    def subscribe_all(self) -> None:
        """Subscribe to every advertised channel (subscription id = channel id + 100)."""
        subs = [{"id": cid + 100, "channelId": cid} for cid in self.channels]
        self._subs.update({cid + 100: ch["topic"] for cid, ch in self.channels.items()})
        self._ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))

    def collect(self, timeout_s: float) -> None:
        """Collect frames until the server closes the connection (or ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        try:
            while (left := deadline - time.monotonic()) > 0:
                self._handle(self._ws.recv(timeout=left))
        except (ConnectionClosed, TimeoutError):
            pass

    def read_until(self, done, timeout_s: float = 30.0) -> None:
        """Read until ``done()`` is true (TimeoutError after ``timeout_s``)."""
        deadline = time.monotonic() + timeout_s
        while not done():
            self._handle(self._ws.recv(timeout=max(0.0, deadline - time.monotonic())))

    def on(self, topic: str) -> list[Received]:
        """The messages received on ``topic``, in arrival order."""
        return [r for r in self.received if r.topic == topic]

    def close(self) -> None:
        self._ws.close()

    def _handle(self, frame: str | bytes) -> None:
        if isinstance(frame, str):
            msg = json.loads(frame)
            if msg["op"] == "serverInfo":
                self.server_info = msg
            elif msg["op"] == "advertise":
                self.channels.update({ch["id"]: ch for ch in msg["channels"]})
            return
        if frame[0] == OP_MESSAGE_DATA:
            _, sub, log_time = _DATA_HEAD.unpack_from(frame)
            self.received.append(Received(self._subs[sub], log_time, frame[_DATA_HEAD.size:]))
        elif frame[0] == OP_TIME:
            self.times.append(struct.unpack_from("<Q", frame, 1)[0])


class RawClient:
    """A client on a bare socket that reads the advertisements, subscribes to ``topics``
    channels and then never reads another byte (its receive buffer kept small, so the
    server's sends back up)."""

    def __init__(self, host: str, port: int, topics: int) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_RCVBUF, 4096)
        self.sock.settimeout(10)
        self.sock.connect((host, port))
        key = base64.b64encode(os.urandom(16)).decode()
        self.sock.sendall((
            f"GET / HTTP/1.1\r\nHost: {host}:{port}\r\nUpgrade: websocket\r\n"
            f"Connection: Upgrade\r\nSec-WebSocket-Key: {key}\r\nSec-WebSocket-Version: 13\r\n"
            f"Sec-WebSocket-Protocol: {', '.join(SUBPROTOCOLS)}\r\n\r\n").encode())
        head = b""
        while b"\r\n\r\n" not in head:
            chunk = self.sock.recv(1)
            if not chunk:
                raise ConnectionError("the server closed the connection in the handshake")
            head += chunk
        if not head.startswith(b"HTTP/1.1 101"):
            raise ConnectionError(head.decode(errors="replace"))
        ids: list[int] = []
        while len(ids) < topics:
            msg = json.loads(self._read_frame())
            if msg["op"] == "advertise":
                ids += [ch["id"] for ch in msg["channels"]]
        subs = [{"id": cid, "channelId": cid} for cid in ids]
        self._send_text(json.dumps({"op": "subscribe", "subscriptions": subs}).encode())

    def _read_exactly(self, size: int) -> bytes:
        data = b""
        while len(data) < size:
            chunk = self.sock.recv(size - len(data))
            if not chunk:
                raise ConnectionError("the server closed the connection")
            data += chunk
        return data

    def _read_frame(self) -> bytes:
        """One unfragmented, unmasked frame's payload (what a server sends)."""
        _, size = self._read_exactly(2)
        size &= 0x7F
        if size == 126:
            (size,) = struct.unpack("!H", self._read_exactly(2))
        elif size == 127:
            (size,) = struct.unpack("!Q", self._read_exactly(8))
        return self._read_exactly(size)

    def _send_text(self, payload: bytes) -> None:
        mask = os.urandom(4)
        masked = bytes(b ^ mask[i % 4] for i, b in enumerate(payload))
        size = len(payload)
        head = (struct.pack("!BB", 0x81, 0x80 | size) if size < 126
                else struct.pack("!BBH", 0x81, 0x80 | 126, size))
        self.sock.sendall(head + mask + masked)

    def reset(self) -> None:
        """Vanish: close with a TCP reset, no WebSocket close frame."""
        self.sock.setsockopt(socket.SOL_SOCKET, socket.SO_LINGER, struct.pack("ii", 1, 0))
        self.sock.close()

    def close(self) -> None:
        self.sock.close()


# ---- checks against the MCAP file ----------------------------------------------------------


def free_port() -> int:
    """A TCP port free on loopback right now."""
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def assert_same_channels(client: FoxgloveClient, path) -> None:
    """The advertised channels are the file's: topic, encodings, schema name and text,
    metadata."""
    records = read_records(path)
    in_file = {ch.topic: (ch.message_encoding, records.schemas[ch.schema_id].name,
                          records.schemas[ch.schema_id].encoding,
                          records.schemas[ch.schema_id].data.decode(), dict(ch.metadata))
               for ch in records.channels.values()}
    served = {ch["topic"]: (ch["encoding"], ch["schemaName"], ch["schemaEncoding"], ch["schema"],
                            ch.get("metadata", {}))
              for ch in client.channels.values()}
    assert served == in_file


def assert_messages_match(client: FoxgloveClient, path) -> dict[str, int]:
    """Every message received is in the file: a per-cycle one decodes to the logged row of
    its cycle (same log time, same values as ``read_log`` gives), an event or statistics
    message to one the file holds. Returns the count checked per topic."""
    records = read_records(path)
    log = read_log(path)
    topic_of = {cid: ch.topic for cid, ch in records.channels.items()}
    by_cycle = {}
    others: dict[str, list] = {EVENTS: [], LOOP_STATS: []}
    for m in records.messages:
        topic = topic_of[m.channel_id]
        if topic in CYCLE_CHANNELS:
            by_cycle[topic, json.loads(m.data)["cycle"]] = (m.log_time, m.data)
        else:
            others[topic].append(json.loads(m.data))
    arrays = {"/state": log.state, "/control": log.control, "/loop": log.loop}
    counts: dict[str, int] = {}
    for r in client.received:
        msg = json.loads(r.data)
        counts[r.topic] = counts.get(r.topic, 0) + 1
        if r.topic not in CYCLE_CHANNELS:
            assert msg in others[r.topic], (r.topic, msg)
            continue
        log_time, data = by_cycle[r.topic, msg["cycle"]]
        assert r.log_time == log_time
        assert msg == json.loads(data)
        row = int(np.flatnonzero(arrays[r.topic]["cycle"] == msg["cycle"])[0])
        for name in CYCLE_CHANNELS[r.topic]:
            logged = arrays[r.topic][name][row]
            got = np.array(msg[name], dtype=float)  # "NaN"/"Infinity" strings parse back
            assert np.array_equal(got, logged, equal_nan=True), (r.topic, msg["cycle"], name)
    return counts
