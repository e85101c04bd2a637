"""``Transport.cycle``, the control cycle's request: its one-read path for the usual reply and
its fall-back to the assembler give what ``query`` gives, with the same counters and the same
failure handling (scripted in-process replies here; real sockets in test_pmac_transports)."""

from __future__ import annotations

import dataclasses

import pytest
from hypothesis import example, given, settings
from hypothesis import strategies as st

from umac_ctrl.pmac import codec
from umac_ctrl.pmac.codec import Framing, ReplyAssembler
from umac_ctrl.pmac.errors import PmacCommError, PmacError, PmacProtocolError, PmacTimeout
from umac_ctrl.pmac.exchange import CycleExchange
from umac_ctrl.pmac.sim import Delivery, InstantLink, SimTransport
from umac_ctrl.pmac.wire import MAX_REQUEST_DATA

MOTORS = [1, 2, 3]
HEARTBEAT = 7


def reply(heartbeat: int = HEARTBEAT, lead: bytes = b"") -> bytes:
    lines = ["1", "1", "1", "1000.5", "2000.5", "-3000", "-0.25", "0", "0.75", "7", str(heartbeat)]
    return b"".join(lead + x.encode() + b"\r" for x in lines) + b"\x06"


class Script(InstantLink):
    """A link whose every request is answered by the next packets of ``answers`` (a list of
    packets per request; an empty list is a lost reply), all arriving at once."""

    def __init__(self, answers: list[list[bytes]]) -> None:
        super().__init__(peer=None)
        self.answers = list(answers)

    def send(self, packet: bytes) -> list[Delivery]:
        return [Delivery(self.now(), p) for p in self.answers.pop(0)]


def both(answers: list[list[bytes]], framing: Framing = codec.DEFAULT_FRAMING, retries: int = 0):
    """(cycle's outcome, query's outcome, their counters) on two transports, same script."""
    xch = CycleExchange(MOTORS, 1000, 1001)
    line = xch.encode([0.0] * len(MOTORS), HEARTBEAT)
    outcomes = []
    for ask in ("cycle", "query"):
        t = SimTransport(Script(answers), timeout_s=0.02, retries=retries, framing=framing)
        try:
            if ask == "cycle":
                got = t.cycle(line, xch.expect_lines, xch.is_current)
            else:
                got = t.query(line, expect_lines=xch.expect_lines, accept=xch.is_current).lines
        except PmacCommError as exc:
            got = (type(exc), str(exc))
        outcomes.append((got, dataclasses.asdict(t.counters)))
    return outcomes


reply_bytes = st.one_of(
    st.text(alphabet="0123456789+-.\r\x06", max_size=40).map(str.encode),
    st.text(alphabet="0123456789+-.\r\n\x06\x07\x02\x00 eE", max_size=40).map(str.encode),
    st.binary(max_size=40),
)


@settings(max_examples=1000, deadline=None)
@given(reply_bytes)
@example(b"\x06")
@example(b"\r\x06")
@example(b"1\r2\x06")  # the last line without its CR
@example(b"1\r\x06\x06")  # bytes after the ACK
@example(b"\x02msg\r1\r\x06")  # an unsolicited line first
@example(b"\n1\r\x06")  # an LF lead (I3 = 3)
def test_plain_lines_declines_or_agrees_with_the_assembler(data: bytes) -> None:
    lines = codec.plain_lines(data)
    if lines is None:
        return
    asm = ReplyAssembler(Framing(i3=2))
    asm.reset(None)
    assert asm.feed(data) and asm.leftover == b""
    assert asm.finish("test").lines == lines


@pytest.mark.parametrize("packets", [
    [reply()],  # the usual reply: one read
    [b"\x02PLC says hi\r" + reply()],  # an unsolicited line in front: the assembler's
    [reply() + b"99\r"],  # bytes after the ACK: dropped and counted
    [reply(HEARTBEAT - 1), reply()],  # a late duplicate of the last cycle's, then this one's
    [reply()[:-1] + b"\r\x06"],  # one line too many: the exchange decides what it means
    [b"\x07ERR003\r"],  # refused
    [b"1\r\x01\r\x06"],  # garbage
    [b"\x00"],  # busy
])
def test_cycle_answers_as_query_does(packets: list[bytes]) -> None:
    # After a failure the transport resynchronises with FLUSH, answered by '@'.
    (cycled, counted), (queried, counted_q) = both([packets, [b"@"]])
    assert cycled == queried and counted == counted_q


def test_a_stale_reply_is_skipped_and_counted() -> None:
    (lines, counters), _ = both([[reply(HEARTBEAT - 1), reply()]])
    assert lines[-1] == str(HEARTBEAT) and counters["stale_replies"] == 1


@pytest.mark.parametrize(("packets", "error", "resyncs"), [
    ([b"\x07ERR003\r"], PmacError, 0),  # a clean refusal leaves the link in step
    ([b"1\r\x01\r\x06"], PmacProtocolError, 1),
    ([], PmacTimeout, 1),
])
def test_failures_are_counted_and_recovered_from(packets, error, resyncs) -> None:
    (outcome, counters), _ = both([packets, [b"@"]], retries=1)
    assert outcome[0] is error
    assert counters["errors"] == 1 and counters["resyncs"] == resyncs
    assert counters["retries"] == 0  # the cycle writes: never re-sent


def test_other_framings_take_the_general_path() -> None:
    (lines, counters), (queried, counted_q) = both([[reply(lead=b"\n")]], Framing(i3=3))
    assert lines == queried and counters == counted_q and lines[-1] == str(HEARTBEAT)


def test_a_closed_transport_and_an_overlong_line_are_refused() -> None:
    t = SimTransport(Script([]), timeout_s=0.02)
    with pytest.raises(ValueError, match="at most"):
        t.cycle("P1" * MAX_REQUEST_DATA, 1, lambda lines: True)
    t.close()
    with pytest.raises(PmacCommError, match="closed"):
        t.cycle("P1", 1, lambda lines: True)
    assert t.counters.exchanges == 0
