"""Network and serial front ends of the emulator, all served by one I/O thread.

That thread also drives a real-time emulator's servo clock (``Emulator.start(thread=False)``):
it waits in ``select`` until a request arrives or the next servo tick is due, brings the servo
up to the present before it reads any request, and runs each tick at its deadline — so no
request waits for another thread, and no thread waits for the GIL. While a host sends a
regular cycle (hil_sim.rhythm) it also integrates the plant ahead after each reply and polls
instead of sleeping when the next request is due — unless it runs beside the host on one CPU
(``beside_host``): then it does neither, its ticks wait through the host's turns, and it
integrates ahead only the ticks due by the next request, just before the host's turn.

- TCP (port 1025 by default): a stream of Ethernet requests; several requests may share a
  read, and one may be split across reads. Each connection is its own session.
- UDP: one request per datagram, one reply datagram; each peer address is a session.
- Serial: a pseudo-terminal in raw mode (``os.openpty``); its slave path is announced.
- Control (JSON lines over TCP on loopback): fault knobs, state inspection, pushing joints —
  for the tests and tools in other processes. Requests, one JSON object per line:
  ``{"cmd": "state", "p": [1000, 1001]}`` → the emulator snapshot (motors, P-variables, …);
  ``{"cmd": "faults", "set": {"drop": 0.5}}`` → the knobs after the change (no "set": read);
  ``{"cmd": "push", "joint": 0, "force": 200.0}``; ``{"cmd": "offset", "joint": 0,
  "delta": 0.001}``; ``{"cmd": "command", "line": "#1P"}`` → ``{"reply": "…"}`` (latin-1);
  ``{"cmd": "command", "lines": ["OPEN PLC 9 CLEAR", …]}`` → ``{"replies": […]}``, the lines
  run back to back with no other port's line between them (a download in one piece), up to
  and including the first one refused.
  Every answer is one line ``{"ok": true, …}`` or ``{"ok": false, "error": "…"}``.

Faults (hil_sim.faults) act on the TCP, UDP and serial replies, never on the control link.
"""

from __future__ import annotations

import contextlib
import heapq
import itertools
import json
import math
import os
import random
import socket
import threading
import time
import tty
from dataclasses import dataclass, field
from typing import Any

from hil_sim.emulator import Emulator
from hil_sim.ethernet import ERR_FRAMING, EthernetSession, FramingError, request_size
from hil_sim.faults import FaultConfig, FaultConfigError, FaultInjector
from hil_sim.readers import Readers
from hil_sim.rhythm import POLL_LEAD_S, POLL_TAIL_S, RequestRhythm
from hil_sim.stamps import ANCILLARY_SIZE, arrival, enable

MAX_UDP_PEERS = 64
MAX_CONTROL_LINE = 65536
IDLE_POLL_S = 0.02  # how often program output (SEND) is pushed to the serial port
TCP_SEND_STALL_S = 2.0  # how long a TCP host that stops reading may hold up the others
AHEAD_COST_SMOOTHING = 0.2
#: Beside its host on one CPU, the host's turns, when servo ticks wait (see _host_turn_end):
#: after a reply, while the host computes its next outputs (about 100-150 us) ...
HOST_COMPUTE_S = 200e-6
#: ... and before its next request, while it spins up to its deadline (loop.spin_us, 50 us in
#: the dry-run configs): a tick begun then (about 50 us here) would still run at the deadline.
HOST_SPIN_S = 100e-6
#: Beside its host, the ticks integrated ahead of its next request: those due up to this long
#: after the request is expected (it comes a little late or early: hil_sim.rhythm smooths).
AHEAD_MARGIN_S = 50e-6
#: Beside its host, the ticks run ahead of its next request: those due up to this long before
#: the earliest it is expected (hil_sim.rhythm); a request that comes sooner waits for them.
RUN_AHEAD_MARGIN_S = 10e-6
#: ... and at most this far ahead of now: any other access that comes meanwhile waits for them
#: (a slow host's cycle would otherwise have up to Emulator MAX_CATCHUP ticks run at once).
RUN_AHEAD_MAX_S = 1e-3
_HOST_REQUESTS = frozenset({"udp", "tcp", "pty"})  # the endpoints a host cycle talks through


def parse_endpoint(text: str) -> tuple[str, int]:
    """``HOST:PORT`` → (host, port); raises ValueError with a clear message."""
    host, sep, port = text.rpartition(":")
    if not sep or not host or not port.isdigit() or not 0 <= int(port) <= 65535:
        raise ValueError(f"expected HOST:PORT with a port 0..65535, got {text!r}")
    return host, int(port)


def _endpoint_text(sock: socket.socket) -> str:
    host, port = sock.getsockname()[:2]
    return f"{host}:{port}"


@dataclass
class _TcpConn:
    sock: socket.socket
    session: EthernetSession
    buffer: bytearray = field(default_factory=bytearray)
    link: dict[str, Any] = field(default_factory=dict)
    closing: bool = False


@dataclass
class _ControlConn:
    sock: socket.socket
    buffer: bytearray = field(default_factory=bytearray)


class EmulatorServer:
    """Serves one Emulator on the endpoints asked for; ``start()`` / ``stop()``."""

    def __init__(
        self,
        emulator: Emulator,
        *,
        tcp: tuple[str, int] | None = None,
        udp: tuple[str, int] | None = None,
        pty: bool = False,
        control: tuple[str, int] | None = ("127.0.0.1", 0),
        faults: FaultConfig | None = None,
        seed: int = 0,
        beside_host: bool = False,
    ) -> None:
        self.emulator = emulator
        # On the host's CPU (``umac-ctrl emulator --cpu``) the two take turns, and neither
        # polling nor integrating ahead has a CPU to itself: both would only hold the one the
        # host needs (docs/EMULATOR.md, Clocks).
        self.beside_host = beside_host
        self._served_at = -math.inf  # when the host's last request had been answered
        self.faults = faults or FaultConfig()
        self.injector = FaultInjector(self.faults, random.Random(seed))
        # select(2) (hil_sim.readers): a wake-up for a 443-µs servo tick on time.
        self._sel = Readers()
        self._wake_r, self._wake_w = socket.socketpair()
        self._sockets: list[socket.socket] = []
        self._tcp_conns: dict[int, _TcpConn] = {}
        self._control_conns: dict[int, _ControlConn] = {}
        self._udp_peers: dict[Any, tuple[EthernetSession, dict[str, Any]]] = {}
        self._pending: list[tuple[float, int, Any]] = []  # (due, seq, send callable)
        self._seq = itertools.count()
        self._rhythm = RequestRhythm()
        self._ahead_cost = 100e-6  # s per tick of step_ahead, smoothed (a first guess)
        self._ahead_for = -math.inf  # beside the host: the request last worked ahead of
        self._thread: threading.Thread | None = None
        self._stopping = False
        self._clocked = False  # this server's thread drives the emulator's servo clock
        self.endpoints: dict[str, str] = {}
        self._pty_master: int | None = None
        self._pty_slave: int | None = None
        self._pty_link: dict[str, Any] = {}
        self._serial = emulator.serial_session()
        try:
            self._sel.register(self._wake_r, ("wake", None))
            if tcp is not None:
                self._listen("tcp", tcp, "accept")
            if udp is not None:
                self._udp = self._bind_udp(udp)
            if pty:
                self._open_pty()
            if control is not None:
                self._listen("control", control, "control_accept")
        except BaseException:
            self._close_all()
            raise

    # ------------------------------------------------------------------ set-up
    def _listen(self, name: str, address: tuple[str, int], kind: str) -> None:
        sock = socket.socket(socket.AF_INET, socket.SOCK_STREAM)
        self._sockets.append(sock)
        sock.setsockopt(socket.SOL_SOCKET, socket.SO_REUSEADDR, 1)
        sock.bind(address)
        sock.listen(16)
        sock.setblocking(False)
        self._sel.register(sock, (kind, None))
        self.endpoints[name] = _endpoint_text(sock)

    def _bind_udp(self, address: tuple[str, int]) -> socket.socket:
        sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self._sockets.append(sock)
        sock.bind(address)
        sock.setblocking(False)
        enable(sock)
        self._sel.register(sock, ("udp", None))
        self.endpoints["udp"] = _endpoint_text(sock)
        return sock

    def _open_pty(self) -> None:
        master, slave = os.openpty()
        self._pty_master, self._pty_slave = master, slave
        tty.setraw(slave)
        os.set_blocking(master, False)
        self._sel.register(master, ("pty", None))
        self.endpoints["pty"] = os.ttyname(slave)

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> dict[str, str]:
        """Start serving; returns the endpoints opened (name → address or device)."""
        if self._thread is None:
            if self.emulator.realtime:
                self.emulator.start(thread=False)
                self._clocked = True
            self._thread = threading.Thread(target=self._loop, name="pmac-io", daemon=True)
            self._thread.start()
        return dict(self.endpoints)

    def stop(self) -> None:
        """Stop the I/O thread and close every socket and the pty (idempotent)."""
        self._stopping = True
        if self._thread is not None:
            with contextlib.suppress(OSError):
                self._wake_w.send(b"x")
            self._thread.join()
            self._thread = None
        if self._clocked:
            self.emulator.stop()  # nobody drives its clock any more
            self._clocked = False
        self._close_all()

    def __enter__(self) -> EmulatorServer:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _close_all(self) -> None:
        for conn in list(self._tcp_conns.values()):
            conn.sock.close()
        for cconn in list(self._control_conns.values()):
            cconn.sock.close()
        self._tcp_conns.clear()
        self._control_conns.clear()
        for sock in self._sockets:
            sock.close()
        self._sockets.clear()
        for fd in (self._pty_master, self._pty_slave):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self._pty_master = self._pty_slave = None
        self._sel.close()
        self._wake_r.close()
        self._wake_w.close()

    # ------------------------------------------------------------------ the loop
    def _loop(self) -> None:
        sync, rhythm = self.emulator.sync, self._rhythm
        handlers: dict[str, Any] = {}  # kind -> self._on_<kind>, looked up once
        while not self._stopping:
            # In the host's turn the due ticks wait (a request that comes runs them first).
            now = time.monotonic()
            turn_end = self._host_turn_end(now)
            wake = min(sync(defer=True), now + IDLE_POLL_S) if turn_end is None else turn_end
            if self.beside_host:
                wake = min(wake, self._ahead_of_request(time.monotonic()))
            if self._pending:
                wake = min(wake, self._pending[0][0])
            # Every request then runs the ticks due at its arrival first (Emulator._now).
            served = False
            for fileobj, (kind, conn) in self._wait(wake):
                if kind == "wake":
                    return
                woke = time.monotonic()
                on = handlers.get(kind)
                if on is None:
                    on = handlers[kind] = getattr(self, f"_on_{kind}")
                on(fileobj, conn)
                if kind in _HOST_REQUESTS:  # told after the reply: it is not in its path
                    rhythm.arrived(woke)
                    served = True
            if served and self.beside_host:
                self._served_at = time.monotonic()
            elif served:
                self._step_ahead()
            now = time.monotonic()
            while self._pending and self._pending[0][0] <= now:
                _due, _seq, send = heapq.heappop(self._pending)
                send()
            self._flush_unsolicited()

    def _host_turn_end(self, now: float) -> float | None:
        """Beside the host, when the host's present turn on the CPU ends, or None when it is
        not the host's turn (or it keeps no rhythm): while it computes after a reply and
        while it waits for its next deadline, a servo tick would only delay it."""
        if not self.beside_host:
            return None
        due = self._rhythm.expected(now)
        if due is None:
            return None
        if now < self._served_at + HOST_COMPUTE_S:
            return self._served_at + HOST_COMPUTE_S
        if now >= due - HOST_SPIN_S:
            return due + POLL_TAIL_S
        return None

    def _step_ahead(self) -> None:
        """The outputs just received hold until the host's next request: integrate the plant
        of the ticks due before it now, while the host computes, as many as there is time
        for before polling starts (at the measured cost per tick)."""
        now = time.monotonic()
        due = self._rhythm.expected(now)
        if due is None:
            return
        self._integrate_ahead(min(self.emulator.ticks_due_before(due),
                                  int((due - POLL_LEAD_S - now) / self._ahead_cost)))

    def _ahead_of_request(self, now: float) -> float:
        """Beside the host: the ticks due in its turn before its next request would wait for
        that request and run in its path. As soon as the host's compute turn after a reply
        ends, while it sleeps, run those due before the next request can come
        (``Emulator.run_ahead``: the earliest arrival less ``RUN_AHEAD_MARGIN_S``, at most
        ``RUN_AHEAD_MAX_S`` ahead) and integrate the plant steps of those due up to
        ``AHEAD_MARGIN_S`` after it is expected (the outputs hold until the request), so that
        in the path they only take the results and no tick's work is left to run into the
        host's next turn. Returns when to call again (inf: no rhythm)."""
        rhythm = self._rhythm
        due = rhythm.expected(now)
        if due is None or due == self._ahead_for:
            return math.inf
        start = self._served_at + HOST_COMPUTE_S
        if now < start:
            return start
        self._ahead_for = due
        earliest: float = rhythm.earliest(now)  # type: ignore[assignment]  # set with due
        self.emulator.run_ahead(min(earliest - RUN_AHEAD_MARGIN_S, now + RUN_AHEAD_MAX_S))
        self._integrate_ahead(self.emulator.ticks_due_before(due + AHEAD_MARGIN_S))
        return math.inf

    def _integrate_ahead(self, ticks: int) -> None:
        """``Emulator.step_ahead(ticks)``, keeping the smoothed cost per tick."""
        if ticks > 0:
            now = time.monotonic()
            self.emulator.step_ahead(ticks)
            spent = (time.monotonic() - now) / ticks
            self._ahead_cost += AHEAD_COST_SMOOTHING * (spent - self._ahead_cost)

    def _wait(self, wake: float) -> list:
        """The ready endpoints, waiting at most until ``wake``: asleep in ``select``, but
        polling through the window in which the host's next request is due
        (hil_sim.rhythm), so that it is read the moment it arrives."""
        select = self._sel.select
        now = time.monotonic()
        window = None if self.beside_host else self._rhythm.poll_window(now)
        if window is None or wake <= window[0]:
            return select(max(0.0, wake - now))
        start, end = window
        if now < start:
            ready = select(start - now)
            if ready:
                return ready
        end = min(end, wake)
        while True:
            ready = select(0.0)
            if ready or time.monotonic() >= end:
                return ready

    def _schedule(self, delay: float, send: Any) -> None:
        if delay <= 0.0:
            send()
        else:
            heapq.heappush(self._pending, (time.monotonic() + delay, next(self._seq), send))

    # ------------------------------------------------------------------ TCP
    def _on_accept(self, sock: socket.socket, _conn: Any) -> None:
        try:
            client, _addr = sock.accept()
        except OSError:
            return
        # Non-blocking: the selector says when to read, and a reply is sent whole at once
        # (_send_tcp) without the poll a socket time-out puts before every call.
        client.setblocking(False)
        client.setsockopt(socket.IPPROTO_TCP, socket.TCP_NODELAY, 1)
        enable(client)
        conn = _TcpConn(client, self.emulator.ethernet_session())
        self._tcp_conns[client.fileno()] = conn
        self._sel.register(client, ("tcp", conn))

    def _on_tcp(self, sock: socket.socket, conn: _TcpConn) -> None:
        try:
            data, ancdata, _flags, _addr = sock.recvmsg(65536, ANCILLARY_SIZE)
        except OSError:
            data = b""
        if not data:
            self._drop_tcp(conn)
            return
        arrived = arrival(ancdata)
        if not conn.buffer and not conn.closing:
            try:
                whole = request_size(data) == len(data)
            except FramingError:
                whole = False  # answered below, as from the buffer
            if whole:  # one request in one read, as every cycle's: no copies through the buffer
                self._serve_tcp(conn, data, arrived)
                return
        conn.buffer += data
        while not conn.closing:
            try:
                size = request_size(conn.buffer)
            except FramingError:
                # The stream cannot be re-framed: answer once, discard what was buffered.
                conn.buffer.clear()
                self._send_tcp(conn, ERR_FRAMING)
                return
            if size is None or len(conn.buffer) < size:
                return
            packet = bytes(conn.buffer[:size])
            del conn.buffer[:size]
            self._serve_tcp(conn, packet, arrived)

    def _serve_tcp(self, conn: _TcpConn, packet: bytes, arrived: float | None) -> None:
        reply = self.emulator.handle_on(conn.session, packet, arrived)
        out = self.injector.apply(reply, conn.link)
        if out.close:
            conn.closing = True
        if out.delay_s > 0.0:
            self._schedule(out.delay_s, lambda c=conn, o=out: self._deliver_tcp(c, o))
        else:  # every cycle's path: no closure, no schedule
            self._deliver_tcp(conn, out)

    def _deliver_tcp(self, conn: _TcpConn, out: Any) -> None:
        if out.close and conn.sock.fileno() >= 0:
            # Reply, then close: corked, the reply leaves with the FIN. Sent apart, the host
            # woken by the reply on this CPU could send its next request before the close, which
            # then answers it with a reset instead of the end of the stream it can see coming.
            with contextlib.suppress(OSError):
                conn.sock.setsockopt(socket.IPPROTO_TCP, socket.TCP_CORK, 1)
        for packet in out.packets:
            self._send_tcp(conn, packet)
        if out.close:
            self._drop_tcp(conn)

    def _send_tcp(self, conn: _TcpConn, data: bytes) -> None:
        sock = conn.sock
        if sock.fileno() < 0:
            return
        try:
            try:
                sent = sock.send(data)
            except BlockingIOError:
                sent = 0
            if sent < len(data):
                # A host that does not read its replies: wait for room, but not for long,
                # as every other host waits too.
                sock.settimeout(TCP_SEND_STALL_S)
                sock.sendall(data[sent:])
                sock.setblocking(False)
        except OSError:
            self._drop_tcp(conn)

    def _drop_tcp(self, conn: _TcpConn) -> None:
        fd = conn.sock.fileno()
        if fd < 0:
            return
        self._sel.unregister(conn.sock)
        self._tcp_conns.pop(fd, None)
        conn.sock.close()

    # ------------------------------------------------------------------ UDP
    def _on_udp(self, sock: socket.socket, _conn: Any) -> None:
        try:
            packet, ancdata, _flags, addr = sock.recvmsg(65536, ANCILLARY_SIZE)
        except OSError:
            return
        peer = self._udp_peers.get(addr)
        if peer is None:
            if len(self._udp_peers) >= MAX_UDP_PEERS:
                self._udp_peers.pop(next(iter(self._udp_peers)))
            peer = self._udp_peers[addr] = (self.emulator.ethernet_session(), {})
        session, link = peer
        reply = self.emulator.handle_on(session, packet, arrival(ancdata))
        out = self.injector.apply(reply, link)
        if out.delay_s > 0.0:
            self._schedule(out.delay_s, lambda: _send_udp(sock, out.packets, addr))
        else:  # every cycle's path: no closure, no schedule
            _send_udp(sock, out.packets, addr)

    # ------------------------------------------------------------------ serial
    def _on_pty(self, fd: int, _conn: Any) -> None:
        try:
            data = os.read(fd, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:
            return  # no slave open at the moment (EIO); keep serving
        reply = self.emulator.serial_feed(data, self._serial)
        if reply:
            out = self.injector.apply(reply, self._pty_link)
            self._schedule(out.delay_s, lambda o=out: self._write_pty(b"".join(o.packets)))

    def _write_pty(self, data: bytes) -> None:
        if self._pty_master is not None and data:
            with contextlib.suppress(OSError):
                os.write(self._pty_master, data)

    def _flush_unsolicited(self) -> None:
        if self._pty_master is None:
            return
        with self.emulator.lock:
            data = self._serial.unsolicited()
        self._write_pty(data)

    # ------------------------------------------------------------------ control
    def _on_control_accept(self, sock: socket.socket, _conn: Any) -> None:
        try:
            client, _addr = sock.accept()
        except OSError:
            return
        client.settimeout(2.0)
        conn = _ControlConn(client)
        self._control_conns[client.fileno()] = conn
        self._sel.register(client, ("control", conn))

    def _on_control(self, sock: socket.socket, conn: _ControlConn) -> None:
        try:
            data = sock.recv(65536)
        except OSError:
            data = b""
        if not data or len(conn.buffer) + len(data) > MAX_CONTROL_LINE:
            self._sel.unregister(sock)
            self._control_conns.pop(sock.fileno(), None)
            sock.close()
            return
        conn.buffer += data
        while b"\n" in conn.buffer:
            line, _, rest = bytes(conn.buffer).partition(b"\n")
            conn.buffer[:] = rest
            answer = self._control(line)
            try:
                sock.sendall(json.dumps(answer).encode() + b"\n")
            except OSError:
                return

    def _control(self, line: bytes) -> dict[str, Any]:
        try:
            req = json.loads(line)
            if not isinstance(req, dict):
                raise ValueError("a request is a JSON object")
            return {"ok": True, **self._control_request(req)}
        except (ValueError, KeyError, TypeError, IndexError, FaultConfigError) as exc:
            return {"ok": False, "error": str(exc)}

    def _control_request(self, req: dict[str, Any]) -> dict[str, Any]:
        cmd = req.get("cmd")
        emu = self.emulator
        if cmd == "state":
            return emu.snapshot([int(n) for n in req.get("p", [])])
        if cmd == "faults":
            if "set" in req:
                self.faults.update(req["set"])
            return {"faults": self.faults.as_dict()}
        if cmd == "push":
            emu.push(int(req["joint"]), float(req["force"]))
            return {}
        if cmd == "offset":
            emu.offset(int(req["joint"]), float(req["delta"]))
            return {}
        if cmd == "command" and "lines" in req:
            lines = req["lines"]
            if not isinstance(lines, list) or "line" in req:
                raise ValueError("give line (one command line) or lines (a list), not both")
            return {"replies": [r.decode("latin-1") for r in emu.commands([str(x) for x in lines])]}
        if cmd == "command":
            return {"reply": emu.command(str(req["line"])).decode("latin-1")}
        raise ValueError(f"unknown cmd {cmd!r}; known: state, faults, push, offset, command")


def _send_udp(sock: socket.socket, packets: list[bytes], addr: Any) -> None:
    for p in packets:
        # Not contextlib.suppress: its three calls cost more than the send, every cycle.
        try:  # noqa: SIM105
            sock.sendto(p, addr)
        except OSError:  # a peer gone or a full buffer: a datagram lost, as on the wire
            pass
