"""PMAC program text: .pmc preprocessing, PVT program generation, download packets, verify.

Preprocessing does what PMAC host software does before a download (the controller never sees
these): ``#define NAME value`` (whole-word substitution, later lines only), ``#include "file"``
(relative to the including file), ``;`` comments stripped (outside ``"…"`` strings), a trailing
``\\`` continues a line, blank lines dropped. Every resulting line keeps the file and line number
it came from, so a download error can name it.
"""

from __future__ import annotations

import re
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from umac_ctrl.errors import UsageError
from umac_ctrl.pmac import guard
from umac_ctrl.pmac.errors import GuardError
from umac_ctrl.pmac.wire import MAX_WRITEBUFFER_DATA, WRITEBUFFER_LINE_END

MAX_PVT_MS = 4095  # longest PVT segment time with I42 = 0
AXES = ("X", "Y", "Z", "U", "V", "W", "A", "B", "C")
_DIRECTIVE = re.compile(r"#([A-Za-z_]\w*)\s*(.*)")
_NAME = re.compile(r"[A-Za-z_]\w*")
_INCLUDE = re.compile(r'"([^"]+)"|<([^>]+)>')
_MAX_INCLUDE_DEPTH = 16


class ProgramError(UsageError):
    """A problem in program text, named by ``file:line``."""


@dataclass(frozen=True, slots=True)
class ProgramLine:
    """One preprocessed line and where it came from."""

    text: str
    source: str
    lineno: int

    @property
    def where(self) -> str:
        """``file:line``."""
        return f"{self.source}:{self.lineno}"


# -- preprocessing ------------------------------------------------------------------------------

def preprocess_file(path: str | Path,
                    defines: Mapping[str, str] | None = None) -> list[ProgramLine]:
    """Preprocess a .pmc file; ``defines`` override the file's own ``#define`` values."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii")
    except (OSError, UnicodeDecodeError) as exc:
        raise ProgramError(f"{p}: cannot read: {exc}") from exc
    return preprocess(text, source=str(p), base_dir=p.parent, defines=defines)


def preprocess(text: str, *, source: str = "<text>", base_dir: str | Path | None = None,
               defines: Mapping[str, str] | None = None) -> list[ProgramLine]:
    """Preprocess program text (see the module docstring); lines are guard-checked."""
    overrides = {k: str(v) for k, v in (defines or {}).items()}
    for name in overrides:
        if not _NAME.fullmatch(name):
            raise ProgramError(f"--define: {name!r} is not a name")
    table: dict[str, str] = dict(overrides)
    out: list[ProgramLine] = []
    _expand(text, source, Path(base_dir) if base_dir else Path.cwd(), table, overrides, out, [])
    return out


def _logical_lines(text: str) -> Iterator[tuple[int, str]]:
    """(first physical line number, text) with comments stripped and continuations joined."""
    pending, start = "", 0
    for n, raw in enumerate(text.splitlines(), 1):
        line = _strip_comment(raw).rstrip()
        if not pending:
            start = n
        if pending:
            line = line.lstrip()
        if line.endswith("\\"):
            pending += line[:-1].rstrip() + " "
            continue
        yield start, pending + line
        pending = ""
    if pending:
        yield start, pending


def _strip_comment(line: str) -> str:
    quoted = False
    for i, ch in enumerate(line):
        if ch == '"':
            quoted = not quoted
        elif ch == ";" and not quoted:
            return line[:i]
    return line


def _substitute(line: str, table: Mapping[str, str]) -> str:
    if not table:
        return line
    return _NAME.sub(lambda m: table.get(m.group(), m.group()), line)


def _expand(text: str, source: str, base: Path, table: dict[str, str],
            overrides: Mapping[str, str], out: list[ProgramLine], stack: list[str]) -> None:
    for lineno, raw in _logical_lines(text):
        line = raw.strip()
        if not line:
            continue
        where = f"{source}:{lineno}"
        m = _DIRECTIVE.fullmatch(line)
        if m:
            _directive(m.group(1).lower(), m.group(2).strip(), where, base, table, overrides,
                       out, [*stack, source])
            continue
        line = _substitute(line, table)
        try:
            guard.check_words(line)
        except GuardError as exc:
            raise ProgramError(f"{where}: {exc}") from None
        out.append(ProgramLine(line, source, lineno))


def _directive(name: str, arg: str, where: str, base: Path, table: dict[str, str],
               overrides: Mapping[str, str], out: list[ProgramLine], stack: list[str]) -> None:
    if name == "define":
        parts = arg.split(None, 1)
        if not parts or not _NAME.fullmatch(parts[0]):
            raise ProgramError(f"{where}: #define needs a name")
        key = parts[0]
        if key not in overrides:  # values given by the caller win over the file's
            table[key] = _substitute(parts[1] if len(parts) > 1 else "", table)
    elif name == "include":
        m = _INCLUDE.fullmatch(arg)
        if not m:
            raise ProgramError(f'{where}: #include needs "file" or <file>')
        path = base / (m.group(1) or m.group(2))
        if len(stack) >= _MAX_INCLUDE_DEPTH or str(path) in stack:
            raise ProgramError(f"{where}: #include of {path} nests too deep or in a cycle")
        try:
            text = path.read_text(encoding="ascii")
        except (OSError, UnicodeDecodeError) as exc:
            raise ProgramError(f"{where}: cannot include {path}: {exc}") from exc
        _expand(text, str(path), path.parent, table, overrides, out, stack)
    else:
        raise ProgramError(f"{where}: unknown directive #{name}")


# -- PVT programs ---------------------------------------------------------------------------------

@dataclass(frozen=True, slots=True)
class PvtSpec:
    """How joints map onto a coordinate system: motor numbers, axis letters, counts per joint
    unit, and Isx90 (the PVT velocity time unit, ms; 1000 = the default, velocities in counts/s)."""

    motors: tuple[int, ...]
    counts_per_unit: tuple[float, ...]
    cs: int = 1
    axes: tuple[str, ...] = AXES[:6]
    isx90_ms: float = 1000.0

    def __post_init__(self) -> None:
        n = len(self.motors)
        if not 0 < n <= len(self.axes) or len(self.counts_per_unit) != n:
            raise GuardError("PVT spec: one counts_per_unit and one axis per motor")


def pvt_program(prog: int, spec: PvtSpec, segment_ms: int, positions: np.ndarray,
                velocities: np.ndarray, *, last_ms: int | None = None, decimals: int = 3) -> str:
    """PVT program text from joint-unit samples at the ends of successive segments.

    ``positions``/``velocities`` have shape (k, n) in joint units (and units/s): row i is the
    state at the end of segment i, each segment ``segment_ms`` long except the last, which is
    ``last_ms`` if given. Positions are written in counts (axis definitions ``#m->X``, one count
    per axis unit, as in cs_setup.pmc), velocities in counts per Isx90 time unit. The program
    starts from wherever the motors are: move them to the start first.
    """
    ms = guard.index(segment_ms, 1, MAX_PVT_MS, "PVT segment time (ms)")
    q, dq = np.asarray(positions, float), np.asarray(velocities, float)
    n = len(spec.motors)
    if q.ndim != 2 or q.shape[1] != n or dq.shape != q.shape or len(q) == 0:
        raise GuardError(f"PVT samples must be (k, {n}) positions and velocities of equal shape")
    cpu = np.asarray(spec.counts_per_unit, float)
    q_counts = q * cpu
    v_counts = dq * cpu * (spec.isx90_ms / 1000.0)
    lines = [f"&{guard.index(spec.cs, 1, 16, 'coordinate system')}"]
    lines += [f"#{guard.index(m, 1, 32, 'motor')}->{a}"
              for m, a in zip(spec.motors, spec.axes, strict=False)]
    lines += [f"OPEN PROG {guard.index(prog, 1, 32767, 'program')} CLEAR", "ABS", f"PVT{ms}"]
    for i, (qi, vi) in enumerate(zip(q_counts, v_counts, strict=True)):
        if last_ms is not None and i == len(q_counts) - 1 and last_ms != ms:
            lines.append(f"PVT{guard.index(last_ms, 1, MAX_PVT_MS, 'PVT segment time (ms)')}")
        lines.append(" ".join(
            f"{a}{guard.number(p, decimals=decimals)}:{guard.number(v, decimals=decimals)}"
            for a, p, v in zip(spec.axes, qi, vi, strict=False)))
    lines.append("CLOSE")
    return "\n".join(lines) + "\n"


def pvt_from_trajectory(prog: int, spec: PvtSpec, trajectory, segment_ms: int) -> str:
    """PVT program for a trajectory object (``.duration`` s, ``.sample(t) -> (q, dq, ddq)``)
    sampled every ``segment_ms``; a last, shorter segment ends exactly at the duration."""
    total_ms = round(trajectory.duration * 1000.0)
    ends = list(range(segment_ms, total_ms + 1, segment_ms))
    if not ends or ends[-1] != total_ms:
        ends.append(total_ms)
    if total_ms < 1:
        raise GuardError("trajectory is shorter than 1 ms")
    last_ms = ends[-1] - (ends[-2] if len(ends) > 1 else 0)
    rows = [trajectory.sample(t / 1000.0) for t in ends]
    return pvt_program(prog, spec, segment_ms, np.array([r[0] for r in rows]),
                       np.array([r[1] for r in rows]), last_ms=last_ms)


# -- download -------------------------------------------------------------------------------------

def writebuffer_packets(lines: Sequence[ProgramLine]) -> list[tuple[bytes, list[ProgramLine]]]:
    """Pack lines, each NUL-terminated, into WRITEBUFFER packets of at most 1024 bytes."""
    packets: list[tuple[bytes, list[ProgramLine]]] = []
    data, members = bytearray(), []
    for line in lines:
        item = line.text.encode("ascii") + WRITEBUFFER_LINE_END
        if len(item) > MAX_WRITEBUFFER_DATA:
            raise ProgramError(f"{line.where}: line longer than one WRITEBUFFER packet")
        if len(data) + len(item) > MAX_WRITEBUFFER_DATA:
            packets.append((bytes(data), members))
            data, members = bytearray(), []
        data += item
        members.append(line)
    if members:
        packets.append((bytes(data), members))
    return packets


@dataclass(frozen=True, slots=True)
class DownloadBlock:
    """An ``OPEN PROG|PLC n … CLOSE`` block of a download: what ``LIST`` should show."""

    kind: str
    number: int
    body: tuple[ProgramLine, ...]


_OPEN = re.compile(r"OPEN\s*(PROG|PLC)\s*(\d+)(\s*CLEAR)?", re.I)


def buffers(lines: Sequence[ProgramLine]) -> list[DownloadBlock]:
    """The program buffers a download opens, with their bodies."""
    found: list[DownloadBlock] = []
    current: tuple[str, int, list[ProgramLine]] | None = None
    for line in lines:
        m = _OPEN.fullmatch(line.text.strip())
        if m:
            if current:
                raise ProgramError(f"{line.where}: OPEN inside an open buffer")
            current = (m.group(1).upper(), int(m.group(2)), [])
        elif normalise(line.text) == "CLOSE":
            if current is None:
                raise ProgramError(f"{line.where}: CLOSE without OPEN")
            found.append(DownloadBlock(current[0], current[1], tuple(current[2])))
            current = None
        elif current is not None:
            current[2].append(line)
    if current is not None:
        raise ProgramError(f"{lines[-1].where}: buffer {current[0]} {current[1]} is never closed")
    return found


def normalise(text: str) -> str:
    """A line as compared with a listing: upper case, no whitespace."""
    return "".join(text.split()).upper()


def listing_mismatch(buffer: DownloadBlock, listed: Sequence[str]) -> str | None:
    """None if ``listed`` (LIST output) matches the downloaded body, else a description naming
    the first differing source line. Whitespace, case, a trailing RETURN and the way the
    controller splits or joins lines do not count."""
    want = [normalise(x.text) for x in buffer.body]
    got = [normalise(x) for x in listed if normalise(x)]
    if got and got[-1] == "RETURN" and (not want or want[-1] != "RETURN"):
        got.pop()
    if want == got or "".join(want) == "".join(got):
        return None
    for i, w in enumerate(want):
        if i >= len(got) or got[i] != w:
            shown = listed[i] if i < len(listed) else "<end of listing>"
            return (f"{buffer.body[i].where}: {buffer.kind} {buffer.number} lists {shown!r} "
                    f"where {buffer.body[i].text!r} was downloaded")
    return f"{buffer.kind} {buffer.number}: listing has extra lines {listed[len(want):]!r}"


def watchdog_defines(*, plc: int, heartbeat_var: int, echo_var: int,
                     timeout_ms: float) -> dict[str, str]:
    """The #define overrides that make firmware_programs/watchdog.pmc match a config's safety
    section (safety.watchdog_plc, heartbeat_var, heartbeat_echo_var, watchdog_timeout_ms)."""
    return {
        "WD_PLC": str(guard.index(plc, 1, 31, "watchdog PLC")),
        "WD_HEARTBEAT": f"P{guard.index(heartbeat_var, 0, 8191, 'heartbeat P-variable')}",
        "WD_ECHO": f"P{guard.index(echo_var, 0, 8191, 'echo P-variable')}",
        "WD_TIMEOUT_MS": guard.number(timeout_ms, decimals=3, limit=60000.0,
                                      what="watchdog timeout (ms)"),
    }
