"""A small real peer for the transport tests: a few commands of docs/PMAC.md answered over a real
loopback TCP server, a real UDP socket and a real pseudo-terminal. Request headers are parsed by
hand from docs/PMAC.md (only wire constants are shared with the client), so the client's codec is
tested against an independent reading of the protocol."""

from __future__ import annotations

import os
import re
import select
import socket
import struct
import threading
import time
import typing

ACK, BEL, CR = b"\x06", b"\x07", b"\r"
MAX_PACKET = 1400


class MiniPmac:
    """Interprets a tiny command subset with I3 = 2, I6 = 1 framing."""

    def __init__(self) -> None:
        self.p: dict[int, float] = {}
        self.outputs: dict[int, float] = {}
        self.buffers: dict[tuple[str, int], list[str]] = {}
        self.open: tuple[str, int] | None = None
        self.lines_seen: list[str] = []
        self.lock = threading.RLock()
        self.m_defs: dict[int, str] = {}
        self.killed: set[int] = set()
        self.stale = False  # answer each line with the previous line's reply
        self.duplicate = False  # send the previous line's reply again just before each reply
        self._last_reply = ACK

    def position(self, m: int) -> str:
        return f"{1000 * m + 0.5:.1f}"

    def line(self, text: str) -> bytes:
        """The full reply to one command line (or, with ``stale``, to the one before)."""
        with self.lock:
            self.lines_seen.append(text)
            reply = self._reply(text)
            if self.stale:
                reply, self._last_reply = self._last_reply, reply
            elif self.duplicate:
                reply, self._last_reply = self._last_reply + reply, reply
            else:
                self._last_reply = reply
            return reply

    def _reply(self, text: str) -> bytes:
        with self.lock:
            m = re.fullmatch(r"LIST\s+(PROG|PLC)\s+(\d+)", text)
            if m:
                return self.listing(m.group(1), int(m.group(2)))
            if self.open or re.match(r"OPEN\b", text, re.I) or "BAD" in text.upper():
                code, _ = self.program([text])
                return f"\x07ERR{code:03d}\r".encode() if code else ACK
            out: list[str] = []
            for word in text.split():
                err = self._word(word, out)
                if err:
                    return f"\x07ERR{err:03d}\r".encode()
            return "".join(f"{x}\r" for x in out).encode() + ACK

    def _word(self, word: str, out: list[str]) -> int:
        pos, motor = 0, None
        while pos < len(word):
            for rx, fn in self._rules:
                m = re.compile(rx, re.I).match(word, pos)
                if m:
                    r = fn(self, m, motor, out)
                    if isinstance(r, int) and r < 0:
                        return -r
                    if isinstance(r, int):
                        motor = r
                    pos = m.end()
                    break
            else:
                return 3
        return 0

    def _motor(self, m, motor, out):
        return int(m.group(1))

    def _out(self, m, motor, out):
        self.outputs[motor] = float(m.group(1))
        self.killed.discard(motor)  # as on a Turbo PMAC, #nO re-enables a killed motor

    def _define_m(self, m, motor, out):
        self.m_defs[int(m.group(1))] = m.group(2).upper()

    def _get_m(self, m, motor, out):
        # Mn39 defined as in mvars.pmc reads motor n's amplifier-enabled bit; others read 0.
        n = int(m.group(1))
        amp = f"X:${0x80 * (n // 100) + 0x30:06X},19,1"
        out.append("1" if self.m_defs.get(n) == amp and n // 100 not in self.killed else "0")

    def _pos(self, m, motor, out):
        out.append(self.position(motor))

    def _vel(self, m, motor, out):
        out.append(f"{-0.25 * motor:.2f}")

    def _set(self, m, motor, out):
        self.p[int(m.group(1))] = float(m.group(2))

    def _get(self, m, motor, out):
        v = self.p.get(int(m.group(1)), 0.0)
        out.append(f"{v:g}")

    def _ident(self, m, motor, out):
        out.append({"VER": "1.947  ", "CID": "602413", "TYPE": "TURBO2, PEER"}[m.group(1).upper()])

    _rules: typing.ClassVar = [
        (r"(VER|CID|TYPE)", _ident),
        (r"#(\d+)", _motor),
        (r"M(\d+)->(\S+)", _define_m),
        (r"M(\d+)", _get_m),
        (r"O([+-]?[\d.]+)", _out),
        (r"P(\d+)=([+-]?[\d.]+)", _set),
        (r"P(\d+)", _get),
        (r"P", _pos),
        (r"V", _vel),
    ]

    def program(self, lines: list[str]) -> tuple[int, int]:
        """Program lines (WRITEBUFFER): (ERR code, 1-based line in packet) or (0, 0)."""
        with self.lock:
            for i, text in enumerate(lines, 1):
                m = re.fullmatch(r"OPEN\s*(PROG|PLC)\s*(\d+)\s*(CLEAR)?", text.strip(), re.I)
                if m:
                    key = (m.group(1).upper(), int(m.group(2)))
                    self.buffers[key] = []
                    self.open = key
                elif text.strip().upper() == "CLOSE":
                    self.open = None
                elif "BAD" in text.upper():
                    return 3, i
                elif self.open:
                    # Listed back the way a controller might: upper case, spaces dropped.
                    self.buffers[self.open].append(text.replace(" ", "").upper())
            return 0, 0

    def listing(self, kind: str, n: int) -> bytes:
        return "".join(f"{x}\r" for x in self.buffers.get((kind.upper(), n), [])).encode() + ACK


class EthernetPeer:
    """docs/PMAC.md's Ethernet requests on top of MiniPmac, with long replies split at 1400
    bytes."""

    def __init__(self, pmac: MiniPmac) -> None:
        self.pmac = pmac
        self.rest = b""
        self.packets: list[bytes] = []

    def handle_request(self, packet: bytes) -> bytes:
        self.packets.append(packet)
        rtype, req, _value, _index, length = struct.unpack(">BBHHH", packet[:8])
        data = packet[8:8 + length] if rtype == 0x40 else b""
        if req == 0xBF:  # GETRESPONSE
            return self._split(self.pmac.line(data.decode()))
        if req == 0xC2:  # READREADY
            return bytes([1 if self.rest else 0, 0])
        if req == 0xC5:  # GETBUFFER
            return self._split(self.rest)
        if req == 0xB3:  # FLUSH
            self.rest = b""
            return b"@"
        if req == 0xC4:  # CTRL_RESPONSE
            return ACK
        if req == 0xC6:  # WRITEBUFFER
            code, line = self.pmac.program([x.decode() for x in data.split(b"\0") if x])
            return struct.pack("<HBB", line, code, 0x80 if code else 0)
        return b"\0"

    def _split(self, reply: bytes) -> bytes:
        head, self.rest = reply[:MAX_PACKET], reply[MAX_PACKET:]
        return head


class _Server:
    def __init__(self) -> None:
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)

    def start(self):
        self.thread.start()
        return self

    def close(self) -> None:
        self.stop.set()
        self.thread.join(5)


class TcpPeer(_Server):
    """Loopback TCP server. ``chunk`` sends replies in pieces of that size (split reads);
    ``silent`` > 0 swallows that many requests (timeouts)."""

    def __init__(self, peer: EthernetPeer, chunk: int = 0) -> None:
        super().__init__()
        self.peer, self.chunk, self.silent, self.connections = peer, chunk, 0, 0
        self.sock = socket.create_server(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]

    def _serve(self) -> None:
        conns: list[socket.socket] = []
        buffers: dict[socket.socket, bytes] = {}
        try:
            while not self.stop.is_set():
                ready, _, _ = select.select([self.sock, *conns], [], [], 0.02)
                for s in ready:
                    if s is self.sock:
                        c, _ = s.accept()
                        conns.append(c)
                        buffers[c] = b""
                        self.connections += 1
                        continue
                    data = s.recv(65536)
                    if not data:
                        conns.remove(s)
                        s.close()
                        continue
                    buffers[s] += data
                    buffers[s] = self._requests(s, buffers[s])
        finally:
            for c in conns:
                c.close()
            self.sock.close()

    def _requests(self, conn: socket.socket, buf: bytes) -> bytes:
        while len(buf) >= 8:
            rtype, _, _, _, length = struct.unpack(">BBHHH", buf[:8])
            size = 8 + (length if rtype == 0x40 else 0)
            if len(buf) < size:
                break
            packet, buf = buf[:size], buf[size:]
            reply = self.peer.handle_request(packet)
            if self.silent > 0:
                self.silent -= 1
                continue
            step = self.chunk or len(reply) or 1
            for i in range(0, len(reply), step):
                conn.sendall(reply[i:i + step])
                if self.chunk:
                    time.sleep(0.0005)
        return buf


class UdpPeer(_Server):
    """Loopback UDP peer. ``late`` > 0: the next replies are sent only after ``late_s``, so
    they arrive after the client gave up on them."""

    def __init__(self, peer: EthernetPeer) -> None:
        super().__init__()
        self.peer, self.late, self.late_s, self.silent = peer, 0, 0.0, 0
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.bind(("127.0.0.1", 0))
        self.port = self.sock.getsockname()[1]
        self.sources: list[tuple[str, int]] = []

    def _serve(self) -> None:
        delayed: list[tuple[float, bytes, tuple[str, int]]] = []
        try:
            while not self.stop.is_set():
                now = time.monotonic()
                for item in [d for d in delayed if d[0] <= now]:
                    delayed.remove(item)
                    self.sock.sendto(item[1], item[2])
                ready, _, _ = select.select([self.sock], [], [], 0.002)
                if not ready:
                    continue
                packet, addr = self.sock.recvfrom(65536)
                self.sources.append(addr)
                reply = self.peer.handle_request(packet)
                if self.silent > 0:
                    self.silent -= 1
                elif self.late > 0:
                    self.late -= 1
                    delayed.append((now + self.late_s, reply, addr))
                else:
                    self.sock.sendto(reply, addr)
        finally:
            self.sock.close()


class PtyPeer(_Server):
    """The master side of a pseudo-terminal: CR-terminated lines and bare control characters,
    answered with MiniPmac; the client opens ``path``. ``late`` > 0: the next replies are
    written only after ``late_s`` (the peer reads nothing meanwhile, like a busy controller)."""

    def __init__(self, pmac: MiniPmac) -> None:
        super().__init__()
        self.pmac = pmac
        self.master, self.slave = os.openpty()
        self.path = os.ttyname(self.slave)
        self.received = b""
        self.silent = 0
        self.late, self.late_s = 0, 0.0

    def _serve(self) -> None:
        buf = b""
        while not self.stop.is_set():
            ready, _, _ = select.select([self.master], [], [], 0.02)
            if not ready:
                continue
            try:
                data = os.read(self.master, 4096)
            except OSError:
                return
            self.received += data
            buf += data
            while buf:
                if buf[0] < 0x20 and buf[:1] != CR:
                    reply, buf = ACK, buf[1:]  # control characters: no CR, immediate
                else:
                    cr = buf.find(CR)
                    if cr < 0:
                        break
                    reply, buf = self.pmac.line(buf[:cr].decode()), buf[cr + 1:]
                if self.silent > 0:
                    self.silent -= 1
                    continue
                if self.late > 0:
                    self.late -= 1
                    time.sleep(self.late_s)
                os.write(self.master, reply)

    def close(self) -> None:
        super().close()
        os.close(self.master)
        os.close(self.slave)
