"""Helpers of the reliability tests: the emulator's control endpoint, the kernel's socket
tables, a recording TCP relay, and running the CLI as a subprocess."""

from __future__ import annotations

import json
import os
import selectors
import socket
import subprocess
import sys
import threading
from dataclasses import dataclass
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EMULATOR_CONFIG = ROOT / "config" / "emulator.yaml"
CLI = [sys.executable, "-m", "umac_ctrl.cli"]


def address(endpoint: str) -> tuple[str, int]:
    """``HOST:PORT`` of a ready file → (host, port)."""
    host, _, port = endpoint.rpartition(":")
    return host, int(port)


def run_cli(*args: str, timeout: float = 120.0, cwd: Path | None = None,
            stdin: str | None = None) -> subprocess.CompletedProcess[str]:
    """``umac-ctrl ARGS`` as a child process (the installed code, a fresh interpreter)."""
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=timeout,
                          cwd=cwd, input=stdin, stdin=None if stdin is not None else
                          subprocess.DEVNULL, check=False)


class Control:
    """A client of the emulator's JSON-lines control endpoint (hil_sim.servers)."""

    def __init__(self, endpoint: str, timeout_s: float = 5.0) -> None:
        self.sock = socket.create_connection(address(endpoint), timeout=timeout_s)
        self._file = self.sock.makefile("rb")

    def request(self, **req: object) -> dict:
        """One request; the answer, which must say ``ok``."""
        self.sock.sendall(json.dumps(req).encode() + b"\n")
        answer = json.loads(self._file.readline())
        assert answer.get("ok"), answer
        return answer

    def state(self, p_vars: range | list[int] = ()) -> dict:
        """The emulator snapshot (motors, killed, P-variables ``p_vars``, events, …)."""
        return self.request(cmd="state", p=list(p_vars))

    def faults(self, **changes: object) -> dict:
        """Set fault knobs (none: read them); the knobs after the change."""
        req = {"cmd": "faults", **({"set": changes} if changes else {})}
        return self.request(**req)["faults"]

    def command(self, line: str) -> str:
        """Run a command line on the emulator's own session (not through any fault)."""
        return self.request(cmd="command", line=line)["reply"]

    def commands(self, lines: list[str]) -> list[str]:
        """Run command lines back to back, no host line between them (a download); the
        replies up to and including the first refused line."""
        return self.request(cmd="command", lines=lines)["replies"]

    def close(self) -> None:
        self._file.close()
        self.sock.close()

    def __enter__(self) -> Control:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


# ---------------------------------------------------------------------------------------------
# /proc/net: which addresses a process's sockets are bound to (no psutil, no `ss`).


@dataclass(frozen=True)
class BoundSocket:
    """One socket of a process as the kernel lists it."""

    proto: str  # tcp, tcp6, udp, udp6
    host: str  # dotted IPv4 or compressed IPv6
    port: int
    listening: bool  # TCP LISTEN, or any bound UDP socket


_TCP_LISTEN = "0A"


def _decode_address(proto: str, text: str) -> tuple[str, int]:
    hex_host, hex_port = text.split(":")
    raw = bytes.fromhex(hex_host)
    if proto.endswith("6"):
        # Four 32-bit words, each in host (little-endian) order.
        words = b"".join(raw[i:i + 4][::-1] for i in range(0, 16, 4))
        host = socket.inet_ntop(socket.AF_INET6, words)
    else:
        host = socket.inet_ntop(socket.AF_INET, raw[::-1])
    return host, int(hex_port, 16)


def socket_inodes(pid: int) -> set[int]:
    """Inodes of every socket the process ``pid`` holds open."""
    inodes = set()
    fd_dir = Path(f"/proc/{pid}/fd")
    for fd in os.listdir(fd_dir):
        try:
            target = os.readlink(fd_dir / fd)
        except OSError:
            continue
        if target.startswith("socket:["):
            inodes.add(int(target[8:-1]))
    return inodes


def bound_sockets(pid: int) -> list[BoundSocket]:
    """The process's TCP listeners and UDP sockets, from /proc/net/{tcp,tcp6,udp,udp6}."""
    inodes = socket_inodes(pid)
    found = []
    for proto in ("tcp", "tcp6", "udp", "udp6"):
        table = Path(f"/proc/{pid}/net/{proto}")
        if not table.exists():
            continue
        for row in table.read_text().splitlines()[1:]:
            cols = row.split()
            if int(cols[9]) not in inodes:
                continue
            host, port = _decode_address(proto, cols[1])
            listening = proto.startswith("udp") or cols[3] == _TCP_LISTEN
            found.append(BoundSocket(proto, host, port, listening))
    return found


# ---------------------------------------------------------------------------------------------
# A relay that records every byte a client sends on its way to the emulator.


class RecordingRelay:
    """A TCP relay on 127.0.0.1 in front of ``upstream``; ``received`` holds every byte a
    client sent through it. Proves what reached the wire, whatever the client claims."""

    def __init__(self, upstream: tuple[str, int]) -> None:
        self.upstream = upstream
        self.received = bytearray()
        self._listener = socket.create_server(("127.0.0.1", 0))
        self.port = self._listener.getsockname()[1]
        self._wake_r, self._wake_w = socket.socketpair()
        self._thread = threading.Thread(target=self._serve, name="recording-relay")
        self._thread.start()

    @property
    def url(self) -> str:
        return f"tcp://127.0.0.1:{self.port}"

    def _serve(self) -> None:
        sel = selectors.DefaultSelector()
        sel.register(self._listener, selectors.EVENT_READ, "accept")
        sel.register(self._wake_r, selectors.EVENT_READ, "wake")
        pairs: dict[socket.socket, socket.socket] = {}
        try:
            while True:
                for key, _ in sel.select():
                    if key.data == "wake":
                        return
                    if key.data == "accept":
                        client, _ = self._listener.accept()
                        server = socket.create_connection(self.upstream)
                        pairs[client], pairs[server] = server, client
                        sel.register(client, selectors.EVENT_READ, "client")
                        sel.register(server, selectors.EVENT_READ, "server")
                        continue
                    sock = key.fileobj
                    data = sock.recv(65536)
                    peer = pairs[sock]
                    if not data:
                        for s in (sock, peer):
                            sel.unregister(s)
                            pairs.pop(s, None)
                            s.close()
                        continue
                    if key.data == "client":
                        self.received += data
                    peer.sendall(data)
        finally:
            for s in pairs:
                s.close()
            sel.close()

    def close(self) -> None:
        self._wake_w.send(b"x")
        self._thread.join()
        for s in (self._listener, self._wake_r, self._wake_w):
            s.close()

    def __enter__(self) -> RecordingRelay:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
