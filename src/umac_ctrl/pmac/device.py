"""``Pmac``: the controller as one object, whatever the transport."""

from __future__ import annotations

import logging
import time
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umac_ctrl.pmac import commands, guard, programs
from umac_ctrl.pmac.codec import Reply, parse_hex, parse_number
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.errors import GuardError, PmacError, PmacProtocolError, PmacTimeout
from umac_ctrl.pmac.exchange import CycleExchange, CycleReading
from umac_ctrl.pmac.transport import Transport
from umac_ctrl.pmac.wire import CS_STATUS_RUNNING_BIT, PLC_DISABLED_BIT

log = logging.getLogger(__name__)


@dataclass(frozen=True, slots=True)
class Identity:
    """What the controller says it is: firmware ``version``, model code ``cid``, ``type``."""

    version: str
    cid: int
    type: str


class DownloadError(PmacError):
    """The controller refused a downloaded line; ``line`` says which line of which file."""

    def __init__(self, code: int, line: programs.ProgramLine) -> None:
        super().__init__(code, line.text)
        self.line = line
        self.args = (f"{line.where}: ERR{code:03d} ({self.meaning}) for {line.text!r}",)


class VerifyError(PmacProtocolError):
    """A buffer's listing does not match what was downloaded."""


@dataclass(frozen=True, slots=True)
class DownloadSummary:
    """What a download did: lines and packets sent, buffers written and verified."""

    lines: int
    packets: int
    buffers: tuple[str, ...]
    verified: bool


class Pmac:
    """One controller behind one transport. All text it sends is built by
    :mod:`umac_ctrl.pmac.commands` (or passed to :meth:`unsafe`, which logs it)."""

    def __init__(self, transport: Transport) -> None:
        self.transport = transport

    # -- general ----------------------------------------------------------------------------
    def query(self, cmd: Command) -> Reply:
        """Send a typed command, return its reply (lines checked against the expected count)."""
        if not isinstance(cmd, Command):
            raise GuardError(f"refused: {cmd!r} is not a typed command (see pmac.commands)")
        t = self.transport
        if cmd.ctrl is not None:
            reply = t.control(cmd.ctrl, expect_lines=cmd.expect_lines, idempotent=cmd.idempotent)
        else:
            reply = t.query(cmd.text, expect_lines=cmd.expect_lines, idempotent=cmd.idempotent)
        if cmd.expect_lines is not None and len(reply.lines) != cmd.expect_lines:
            raise PmacProtocolError(f"{cmd.text!r} answered {len(reply.lines)} lines, expected "
                                    f"{cmd.expect_lines}: {reply.lines!r}")
        return reply

    def command(self, cmd: Command) -> str:
        """Send a typed command; its reply lines joined with newlines."""
        return self.query(cmd).text

    def unsafe(self, text: str, reason: str) -> str:
        """Send raw ``text`` unchecked by the guard (still one line of ASCII); logged at WARNING."""
        if not isinstance(text, str) or not reason:
            raise GuardError("refused: unsafe() needs the text and a reason")
        if "\r" in text or "\n" in text:
            raise GuardError("refused: unsafe() sends one line; CR/LF would split it")
        try:
            text.encode("ascii")
        except UnicodeEncodeError:
            raise GuardError(f"refused: non-ASCII text {text!r}") from None
        log.warning("unsafe PMAC command %r (reason: %s)", text, reason)
        return self.transport.query(text).text

    def identify(self) -> Identity:
        """VER, CID and TYPE."""
        ver = self.command(commands.version()).strip()
        if not ver or parse_number(ver, "VER") <= 0 or "." not in ver:
            raise PmacProtocolError(f"VER reply {ver!r} is not a version number")
        cid = self.command(commands.card_id()).strip()
        if not cid.isdigit():
            raise PmacProtocolError(f"CID reply {cid!r} is not a model code")
        return Identity(ver, int(cid), self.command(commands.card_type()).strip())

    # -- variables -----------------------------------------------------------------------------
    def get_var(self, kind: str, n: int) -> float:
        """One I/P/Q/M variable's value."""
        return parse_number(self.command(commands.get_var(kind, n)), f"{kind}{n}")

    def get_vars(self, kind: str, first: int, last: int) -> list[float]:
        """A range of variables, ``first..last``."""
        lines = self.query(commands.get_vars(kind, first, last)).lines
        return [parse_number(x, f"{kind}{first}..{last}") for x in lines]

    def set_var(self, kind: str, n: int, value: float) -> None:
        """Assign one variable."""
        self.query(commands.set_var(kind, n, value))

    # -- motors and safety ---------------------------------------------------------------------
    def kill_all(self) -> None:
        """^K: kill all motors."""
        self.query(commands.kill_all())

    def abort_all(self) -> None:
        """^A: abort all programs and moves."""
        self.query(commands.abort_all())

    def exchange(self, xch: CycleExchange, outputs_pct: np.ndarray, heartbeat: int,
                 line: str | None = None) -> CycleReading:
        """The cycle: read the amplifier bits, write outputs and heartbeat, read positions,
        velocities, the echo and the heartbeat back — exactly one request and one reply; never
        re-sent (it writes). A late duplicate of an earlier cycle's reply is skipped; a reply
        that is still not this cycle's raises PmacProtocolError ("stale reply"). ``line``:
        ``xch.encode(outputs_pct, heartbeat)`` written ahead, or None to write it now."""
        if line is None:
            line = xch.encode(outputs_pct, heartbeat)
        return xch.decode(self.transport.cycle(line, xch.expect_lines, xch.is_current), heartbeat)

    # -- programs ------------------------------------------------------------------------------
    def list_program(self, kind: str, n: int) -> list[str]:
        """``LIST PROG n`` / ``LIST PLC n`` lines."""
        return self.query(commands.list_program(kind, n)).lines

    def plc_enabled(self, n: int) -> bool:
        """Whether PLC n is enabled (its control word's disable bit is clear) [unconfirmed]."""
        word = parse_hex(self.command(commands.plc_control_word(n)), f"PLC {n} control word")
        return not (word >> PLC_DISABLED_BIT) & 1

    def enable_plc(self, n: int) -> None:
        """``ENABLE PLC n``."""
        self.query(commands.enable_plc(n))

    def disable_plc(self, n: int) -> None:
        """``DISABLE PLC n``."""
        self.query(commands.disable_plc(n))

    def download(self, text: str, *, source: str = "<text>", base_dir: str | Path | None = None,
                 defines: Mapping[str, str] | None = None, verify: bool = True) -> DownloadSummary:
        """Preprocess and download program text, then verify each buffer with LIST."""
        lines = programs.preprocess(text, source=source, base_dir=base_dir, defines=defines)
        return self.download_lines(lines, verify=verify)

    def download_file(self, path: str | Path, *, defines: Mapping[str, str] | None = None,
                      verify: bool = True) -> DownloadSummary:
        """Preprocess and download a .pmc file, then verify."""
        return self.download_lines(programs.preprocess_file(path, defines), verify=verify)

    def download_lines(self, lines: list[programs.ProgramLine], *,
                       verify: bool = True) -> DownloadSummary:
        """Download preprocessed lines: WRITEBUFFER packets over Ethernet (each packet's status
        checked), line by line with ERR checks over serial. Errors name the source line."""
        blocks = programs.buffers(lines)
        for line in lines:
            guard.check_line(line.text)
        if self.transport.can_write_buffer:
            packets = programs.writebuffer_packets(lines)
            for data, members in packets:
                status = self.transport.write_buffer(data)
                if not status.ok:
                    at = status.line - 1 if 0 < status.line <= len(members) else 0
                    raise DownloadError(status.error_code, members[at])
            n_packets = len(packets)
        else:
            for line in lines:
                try:
                    self.transport.query(line.text)
                except PmacError as exc:
                    raise DownloadError(exc.code, line) from None
            n_packets = len(lines)
        if verify:
            for block in blocks:
                problem = programs.listing_mismatch(block, self.list_program(block.kind,
                                                                             block.number))
                if problem:
                    raise VerifyError(problem)
        names = tuple(f"{b.kind} {b.number}" for b in blocks)
        return DownloadSummary(len(lines), n_packets, names, verify)

    def run_program(self, cs: int, prog: int) -> None:
        """``&{cs}B{prog}R``."""
        self.query(commands.run_program(cs, prog))

    def abort(self, cs: int) -> None:
        """``&{cs}A``."""
        self.query(commands.abort(cs))

    def program_running(self, cs: int) -> bool:
        """Bit 0 of the first ``&n??`` word: a motion program is running [unconfirmed bit]."""
        text = "".join(self.command(commands.cs_status(cs)).split())
        if len(text) < 6:
            raise PmacProtocolError(f"&{cs}?? reply {text!r} is shorter than one status word")
        return bool((parse_hex(text[:6], f"&{cs} status") >> CS_STATUS_RUNNING_BIT) & 1)

    def wait_program(self, cs: int, timeout_s: float, poll_s: float = 0.05) -> None:
        """Poll until coordinate system ``cs`` has no program running; PmacTimeout after
        ``timeout_s``."""
        deadline = time.monotonic() + timeout_s
        while self.program_running(cs):
            if time.monotonic() > deadline:
                raise PmacTimeout(f"program in &{cs} still running after {timeout_s:g} s")
            time.sleep(poll_s)

    def close(self) -> None:
        """Close the transport."""
        self.transport.close()

    def __enter__(self) -> Pmac:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
