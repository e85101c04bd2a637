"""The link: the controller's identity and the read-only part of the cycle line, timed.

The line is the cycle's own reads in the cycle's order — amplifier bits, positions,
velocities, the heartbeat echo and the heartbeat — without ``#nO``, the heartbeat assignment
or anything else that writes; it is built by the same typed builders, so the guard sees it,
and its reply is decoded by the cycle's own parser. With no heartbeat written, the read-back
cannot tie a reply to its request; the transports' resynchronisation after a failure keeps a
late reply from being taken for a later one.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from umac_ctrl.pmac import Pmac, commands
from umac_ctrl.pmac.codec import parse_number
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.errors import PmacCommError, PmacError, PmacTimeout
from umac_ctrl.pmac.exchange import CycleExchange, CycleReading, amp_enabled_mvar
from umac_ctrl.pmac.wire import I10_NUMERATOR
from umac_ctrl.runtime.clock import Clock
from umac_ctrl.runtime.preflight.wakeups import percentiles, timing_histogram
from umac_ctrl.runtime.scheduler import Scheduler
from umac_ctrl.runtime.stats import LogHistogram


def read_only_line(xch: CycleExchange) -> Command:
    """The reads of ``xch``'s cycle line, in its order, as one typed (idempotent) command."""
    amps = [commands.get_var("M", amp_enabled_mvar(m)) for m in xch.motors]
    return commands.chain([*amps, commands.positions(xch.motors),
                           commands.velocities(xch.motors),
                           commands.get_var("P", xch.echo_var),
                           commands.get_var("P", xch.heartbeat_var)])


def writes_wire_us(xch: CycleExchange, baud: int, bits_per_byte: int = 10) -> float:
    """What the cycle line's writes (``#nO`` at worst ``-100.0000``, the heartbeat assignment)
    add to the read-only line on a serial link at ``baud`` (8N1: 10 bits a byte)."""
    extra = xch.request_bytes() - len(read_only_line(xch).text)
    return extra * bits_per_byte / baud * 1e6


def read_cycle(pmac: Pmac, line: Command, xch: CycleExchange) -> CycleReading:
    """One read-only exchange, decoded by the cycle's parser (PmacCommError on failure).

    Sent as the cycle line is — once, never re-sent — so that a lost reply counts as the
    loop's would; the reply is checked against the heartbeat it reads back.
    """
    reply = pmac.transport.query(line.text, expect_lines=line.expect_lines)
    lines = reply.lines
    heartbeat = parse_number(lines[-1], "heartbeat") if len(lines) == xch.expect_lines else -1
    return xch.decode(lines, heartbeat)


@dataclass(frozen=True)
class ControllerInfo:
    """VER, CID, TYPE and the servo rate from I10 (None when the controller refused I10)."""

    version: str
    cid: int
    type: str
    servo_hz: float | None

    def as_dict(self) -> dict:
        return {"version": self.version, "cid": self.cid, "type": self.type,
                "servo_hz": self.servo_hz}

    def __str__(self) -> str:
        servo = f", servo {self.servo_hz:.1f} Hz" if self.servo_hz else ""
        return f"VER {self.version} CID {self.cid} TYPE {self.type}{servo}"


def identify(pmac: Pmac) -> ControllerInfo:
    """Who the controller is, by reads only (VER, CID, TYPE, I10)."""
    ident = pmac.identify()
    try:
        i10 = pmac.get_var("I", 10)
    except PmacError:
        i10 = 0.0
    servo_hz = I10_NUMERATOR * 1000.0 / i10 if i10 > 0 else None
    return ControllerInfo(ident.version, ident.cid, ident.type, servo_hz)


@dataclass
class LinkRun:
    """The timed read-only exchanges: round trips of every attempt (a failed one counts for
    as long as it took, so timeouts weigh in the percentiles), failures by kind."""

    rate_hz: float
    deadlines: int
    exchanges: int = 0
    timeouts: int = 0
    failures: int = 0  # every failed exchange, timeouts included
    worst_run: int = 0  # most consecutive failures
    gave_up: bool = False  # stopped after max_failures in a row, as the loop would abort
    missed: int = 0  # deadlines skipped because an exchange outlasted the period
    last_error: str = ""
    rtt_us: LogHistogram = field(default_factory=timing_histogram)
    reading: CycleReading | None = None

    def summary(self) -> dict:
        return {"exchanges": self.exchanges, "rtt_us": percentiles(self.rtt_us),
                "timeouts": self.timeouts, "failures": self.failures,
                "most_failures_in_a_row": self.worst_run, "gave_up": self.gave_up,
                "missed": self.missed, "last_error": self.last_error or None}


def measure_link(pmac: Pmac, xch: CycleExchange, rate_hz: float, clock: Clock,
                 duration_s: float, max_failures: int) -> LinkRun:
    """The read-only line at ``rate_hz`` for ``duration_s`` on the loop's scheduler; gives up
    after ``max_failures`` failures in a row (safety.max_comm_failures)."""
    line = read_only_line(xch)
    sched = Scheduler.at_rate(rate_hz, clock)
    run = LinkRun(rate_hz, max(1, round(duration_s * rate_hz)))
    in_a_row = 0
    sched.start()
    while True:
        sched.wait()
        if sched.cycle >= run.deadlines:
            break
        t0 = clock.now_ns()
        try:
            run.reading = read_cycle(pmac, line, xch)
            in_a_row = 0
        except PmacCommError as exc:
            run.failures += 1
            run.timeouts += isinstance(exc, PmacTimeout)
            run.last_error = f"{type(exc).__name__}: {exc}"
            in_a_row += 1
            run.worst_run = max(run.worst_run, in_a_row)
        run.rtt_us.add((clock.now_ns() - t0) * 1e-3)
        run.exchanges += 1
        if in_a_row >= max_failures:
            run.gave_up = True
            break
    # Deadlines skipped past the end are not missed (as in the loop's own statistics).
    run.missed = sched.missed if run.gave_up else run.deadlines - run.exchanges
    return run
