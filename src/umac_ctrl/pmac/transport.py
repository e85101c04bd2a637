"""The transport base: framing, deadlines, retries, resynchronisation and counters, once.

Back-ends implement a few private hooks (python-can's ``BusABC._recv_internal`` shape):
``_send_raw``, ``_recv_raw``, ``_discard_input``, ``_resync`` and ``_close``. Ethernet back-ends
(TCP, UDP, in-process) share :class:`EthernetTransport`, which turns command lines into
GETRESPONSE packets and fetches long replies with READREADY/GETBUFFER; serial speaks the raw
command language (see ``serial_link``).
"""

from __future__ import annotations

import select
import time
from abc import ABC, abstractmethod
from collections.abc import Callable
from dataclasses import dataclass

from umac_ctrl.pmac import codec
from umac_ctrl.pmac.codec import DEFAULT_FRAMING, FixedReply, Framing, Reply, ReplyAssembler
from umac_ctrl.pmac.errors import PmacCommError, PmacError, PmacProtocolError, PmacTimeout
from umac_ctrl.pmac.wire import MAX_REPLY_PACKET, MAX_REQUEST_DATA, MAX_WRITEBUFFER_DATA

Collector = ReplyAssembler | FixedReply
_READREADY_POLL_S = 0.0005


def poll_until(poller: select.poll, deadline: float) -> bool:
    """Wait in ``poller`` until its socket is ready (True) or ``time.monotonic()`` reaches
    ``deadline`` (False). poll() takes milliseconds and rounds up: never before the deadline."""
    remaining = deadline - time.monotonic()
    return remaining > 0 and bool(poller.poll(remaining * 1e3))


def _line_data(line: str) -> bytes:
    data = line.encode("ascii")
    if len(data) > MAX_REQUEST_DATA:
        raise ValueError(f"command line is {len(data)} bytes, at most {MAX_REQUEST_DATA}")
    return data


@dataclass(slots=True)
class Counters:
    """Per-transport statistics: ``exchanges`` (request/reply rounds callers asked for, one
    per query, control, write_buffer or flush attempt, retries included: one per control
    cycle), ``requests`` (every packet or line on the wire, also READREADY/GETBUFFER
    continuations and recovery flushes), ``resyncs`` (recoveries after a failure), timeouts,
    retries of idempotent reads, errors (any PmacCommError), stale bytes discarded, and
    ``stale_replies``: complete replies a caller rejected as an earlier request's (skipped)."""

    exchanges: int = 0
    requests: int = 0
    resyncs: int = 0
    timeouts: int = 0
    retries: int = 0
    errors: int = 0
    discarded_bytes: int = 0
    stale_replies: int = 0


class Transport(ABC):
    """A link to one controller. Not thread-safe: one request is outstanding at a time.

    ``query`` sends one command line and returns its complete reply. Only requests marked
    idempotent are ever re-sent, and only by back-ends that set ``retry_reads`` (UDP: a lost
    datagram is the expected failure there; a TCP or serial timeout means the controller is not
    answering, and re-sending would only double the wait).
    """

    datagram: bool = False  # one receive = one whole reply packet
    # A stream reply packet that reaches this many bytes without a terminator has ended and the
    # rest waits in the controller; 0 = no packets (serial). A shorter unterminated packet on a
    # stream is waited for until the timeout [unconfirmed].
    packet_size: int = 0
    retry_reads: bool = False
    can_write_buffer: bool = False  # WRITEBUFFER download available (Ethernet only)

    def __init__(self, *, timeout_s: float, retries: int = 0,
                 framing: Framing = DEFAULT_FRAMING) -> None:
        if not timeout_s > 0:
            raise ValueError(f"timeout must be > 0 s, got {timeout_s}")
        if retries < 0:
            raise ValueError(f"retries must be >= 0, got {retries}")
        self.timeout_s = float(timeout_s)
        self.retries = int(retries)
        self.counters = Counters()
        self.framing = framing
        self._closed = False

    # -- framing --------------------------------------------------------------------------
    @property
    def framing(self) -> Framing:
        """The reply format the controller is assumed to use (I3/I6)."""
        return self._assembler.framing

    @framing.setter
    def framing(self, value: Framing) -> None:
        self._assembler = ReplyAssembler(value)
        # Only with ACK after the data (I3=2) is a whole reply recognisable in one read.
        self._plain_acked = value.i3 == 2

    # -- public requests ------------------------------------------------------------------
    def query(self, line: str, *, expect_lines: int | None = None, idempotent: bool = False,
              accept: Callable[[list[str]], bool] | None = None) -> Reply:
        """Send one command line (no CR) and return its reply; raises PmacCommError subclasses.

        ``accept`` tells this request's reply from a late duplicate of an earlier one (the
        cycle's heartbeat read-back): a complete reply it rejects is dropped and reading goes
        on until the request's deadline.
        """
        data = _line_data(line)
        return self._run(lambda: self._line_request(data, line, expect_lines, accept),
                         idempotent)

    def cycle(self, line: str, expect_lines: int, accept: Callable[[list[str]], bool]) -> list[str]:
        """``query`` for the control cycle's line, returning its reply's data lines: the same
        request, counters, failure handling and recovery, never re-sent (it writes). Its
        usual reply, plain numbers and the ACK in one read, is split at once
        (``codec.plain_lines``) instead of going through the assembler's layers; any other
        reply is read on and parsed exactly as ``query`` does."""
        data = _line_data(line)
        self._check_open()
        self.counters.exchanges += 1
        try:
            if not self._plain_acked:
                return self._line_request(data, line, expect_lines, accept).lines
            deadline = self._deadline()
            self._send(self._line_packet(data), deadline)
            first = self._recv_raw(deadline)
            lines = codec.plain_lines(first)
            if lines is not None and len(lines) == expect_lines and accept(lines):
                return lines
            asm = self._assembler
            asm.reset(expect_lines)
            self._receive(asm, deadline, first)
            return self._text_reply(asm, line, expect_lines, accept, deadline).lines
        except PmacCommError as exc:
            self._failed(exc)
            raise

    def control(self, char: int, *, expect_lines: int | None = None,
                idempotent: bool = False) -> Reply:
        """Send one control character (no CR) and return its reply."""
        name = f"^{chr(char + 64)}"
        return self._run(lambda: self._control_request(char, name, expect_lines), idempotent)

    def write_buffer(self, data: bytes) -> codec.WriteBufferStatus:
        """One WRITEBUFFER packet (Ethernet only); never retried."""
        if not self.can_write_buffer:
            raise PmacCommError(f"{type(self).__name__} has no WRITEBUFFER")
        if len(data) > MAX_WRITEBUFFER_DATA:
            raise ValueError(f"WRITEBUFFER packet of {len(data)} bytes")
        return self._run(lambda: self._write_buffer_request(data), idempotent=False)

    def flush(self) -> None:
        """Resynchronise: drop stale input and have the controller drop pending output."""
        self._run(self._flush_request, idempotent=False)

    def close(self) -> None:
        """Release the link; idempotent."""
        if not self._closed:
            self._closed = True
            self._close()

    def __enter__(self) -> Transport:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # -- where failures are counted, retried (_run) and recovered from (_failed, cycle's too) --
    def _check_open(self) -> None:
        if self._closed:
            raise PmacCommError("transport is closed")

    def _run(self, attempt, idempotent: bool):
        self._check_open()
        tries = 1 + (self.retries if idempotent and self.retry_reads else 0)
        for n in range(tries):
            self.counters.exchanges += 1
            try:
                return attempt()
            except PmacCommError as exc:
                self._failed(exc)
                if n + 1 >= tries or not isinstance(exc, PmacTimeout):
                    raise
                self.counters.retries += 1
        raise AssertionError("unreachable")

    def _failed(self, exc: PmacCommError) -> None:
        self.counters.errors += 1
        if isinstance(exc, PmacTimeout):
            self.counters.timeouts += 1
        # Every failure but a clean ERR reply may leave a late reply or a broken link behind;
        # recover before anything else is sent, so that a late reply can never be taken for
        # the next one.
        if not isinstance(exc, PmacError):
            self._recover()

    def _recover(self) -> None:
        self.counters.resyncs += 1
        try:
            self._resync()
        except PmacCommError:
            self.counters.errors += 1  # the next request reports the link state

    def _now(self) -> float:
        """The link's clock (s): the wall clock here, the link's own clock in-process."""
        return time.monotonic()

    def _pause(self, seconds: float) -> None:
        """Let ``seconds`` of the link's clock pass."""
        time.sleep(seconds)

    def _deadline(self) -> float:
        return self._now() + self.timeout_s

    def _exchange(self, packet: bytes, collector: Collector, deadline: float) -> None:
        """Send one packet or line and read until ``collector`` completes or its packet ends."""
        self._send(packet, deadline)
        self._receive(collector, deadline)

    def _send(self, packet: bytes, deadline: float) -> None:
        """Send one packet or line, after dropping whatever stale input waits."""
        self._discard_stale()
        self.counters.requests += 1
        self._send_raw(packet, deadline)

    def _receive(self, collector: Collector, deadline: float, pending: bytes = b"") -> None:
        """Read until ``collector`` completes or its packet ends; ``pending`` is fed first."""
        if collector.complete:
            return
        got = 0
        while True:
            chunk = pending or self._recv_raw(deadline)
            pending = b""
            got += len(chunk)
            if collector.feed(chunk):
                if collector.leftover:
                    # One request is outstanding at a time: anything after the reply is stale.
                    self.counters.discarded_bytes += len(collector.leftover)
                return
            if self.datagram or (self.packet_size and got >= self.packet_size):
                return  # the packet ended unterminated

    def _skip_stale(self, asm: ReplyAssembler, expect_lines: int | None,
                    deadline: float) -> None:
        """The caller rejected a complete reply as an earlier request's late duplicate: drop it
        and read on for this request's own, which may already sit in what followed it."""
        self.counters.stale_replies += 1
        pending = asm.leftover
        # The stale reply is dropped; what followed it, which _receive counted as dropped, is
        # read again as the start of this request's reply.
        self.counters.discarded_bytes += asm.received - 2 * len(pending)
        asm.reset(expect_lines)
        self._receive(asm, deadline, pending)

    def _discard_stale(self) -> None:
        n = self._discard_input()
        self.counters.discarded_bytes += n

    def _line_request(self, data: bytes, line: str, expect_lines: int | None,
                      accept: Callable[[list[str]], bool] | None) -> Reply:
        """Send a command line, return its parsed reply (the first one ``accept`` takes)."""
        return self._text_request(self._line_packet(data), line, expect_lines, accept)

    def _text_request(self, packet: bytes, command: str, expect_lines: int | None,
                      accept: Callable[[list[str]], bool] | None = None) -> Reply:
        asm = self._assembler
        asm.reset(expect_lines)
        deadline = self._deadline()
        self._exchange(packet, asm, deadline)
        return self._text_reply(asm, command, expect_lines, accept, deadline)

    # -- per protocol family ----------------------------------------------------------------
    @abstractmethod
    def _line_packet(self, data: bytes) -> bytes:
        """What goes on the wire for a command line's ``data``."""

    @abstractmethod
    def _text_reply(self, asm: ReplyAssembler, command: str, expect_lines: int | None,
                    accept: Callable[[list[str]], bool] | None, deadline: float) -> Reply:
        """Read on until ``asm`` holds a complete reply ``accept`` takes, and parse it."""

    @abstractmethod
    def _control_request(self, char: int, name: str, expect_lines: int | None) -> Reply:
        """Send a control character, return its parsed reply."""

    @abstractmethod
    def _flush_request(self) -> None:
        """The family's flush."""

    def _write_buffer_request(self, data: bytes) -> codec.WriteBufferStatus:
        raise PmacCommError("WRITEBUFFER is not available")

    # -- per back-end -----------------------------------------------------------------------
    @abstractmethod
    def _send_raw(self, data: bytes, deadline: float) -> None:
        """Write ``data`` to the link (raise PmacTimeout / PmacCommError)."""

    @abstractmethod
    def _recv_raw(self, deadline: float) -> bytes:
        """Return the next received bytes (a whole datagram, or what a stream holds), waiting
        until ``deadline``; PmacTimeout when it passes, PmacCommError when the link is lost."""

    @abstractmethod
    def _discard_input(self) -> int:
        """Drop whatever has been received and not read; return how many bytes."""

    @abstractmethod
    def _resync(self) -> None:
        """After a failure: make sure no late reply can be read as a later one's."""

    @abstractmethod
    def _close(self) -> None:
        """Release the back-end's resources."""


class EthernetTransport(Transport):
    """The Ethernet request protocol over any packet back-end (TCP, UDP, in-process)."""

    can_write_buffer = True
    packet_size = MAX_REPLY_PACKET

    def _line_packet(self, data: bytes) -> bytes:
        return codec.encode_getresponse(data)

    def _control_request(self, char: int, name: str, expect_lines: int | None) -> Reply:
        return self._text_request(codec.encode_ctrl_response(char), name, expect_lines)

    def _text_reply(self, asm: ReplyAssembler, command: str, expect_lines: int | None,
                    accept: Callable[[list[str]], bool] | None, deadline: float) -> Reply:
        while True:
            while not asm.complete:
                # The packet ended unterminated: the rest waits in the controller.
                self._fetch_more(asm, deadline)
            reply = asm.finish(command)
            if accept is None or accept(reply.lines):
                return reply
            self._skip_stale(asm, expect_lines, deadline)

    def _fetch_more(self, asm: ReplyAssembler, deadline: float) -> None:
        ready = FixedReply(2)
        self._exchange(codec.encode_readready(), ready, deadline)
        if not ready.complete:
            raise PmacProtocolError(f"short READREADY reply {ready.value()!r}")
        if ready.value()[0]:
            self._exchange(codec.encode_getbuffer(), asm, deadline)
        elif self._now() >= deadline:
            raise PmacTimeout("long reply never completed")
        else:
            self._pause(_READREADY_POLL_S)  # still being produced; do not spin on the link

    def _write_buffer_request(self, data: bytes) -> codec.WriteBufferStatus:
        status = FixedReply(4)
        self._exchange(codec.encode_writebuffer(data), status, self._deadline())
        return codec.decode_writebuffer_status(status.value())

    def _flush_request(self) -> None:
        reply = FixedReply(1)
        self._exchange(codec.encode_flush(), reply, self._deadline())
        if not reply.complete:
            raise PmacProtocolError("empty FLUSH reply")
        # Real controllers answer '@' (wire.FLUSH_ACK); docs/PMAC.md promises only one byte, so any
        # byte is accepted.
