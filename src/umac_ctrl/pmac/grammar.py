"""Parse what a user types into typed commands (the subset of the command language the
builders cover). Text outside it is refused, never passed through: the terminal sends only
what this parser produced, through the same builders and guard as the service."""

from __future__ import annotations

import re

from umac_ctrl.pmac import commands
from umac_ctrl.pmac.commands import Command
from umac_ctrl.pmac.errors import GuardError
from umac_ctrl.pmac.guard import check_line
from umac_ctrl.pmac.wire import Ctrl

_NUM = r"[+-]?(?:\d+\.?\d*|\.\d+)"
_TOKENS = [
    ("ctrl", r"\^([A-Z])"),
    ("motor", r"#(\d+)((?:[PVF?K]|J/|O" + _NUM + r")+)"),
    ("cs", r"&(\d+)(A|\?\?|B(\d+)R)"),
    ("mdef", r"M(\d+)->(?:([XYDL]):\$([0-9A-F]{1,6})(?:,(\d+)(?:,(\d+)(?:,([US]))?)?)?)?"),
    ("range", r"([IPQM])(\d+)\.\.(\d+)"),
    ("assign", r"([IPQM])(\d+)=(" + _NUM + r")"),
    ("var", r"([IPQM])(\d+)"),
    ("list", r"LIST\s*(PROG|PLC)\s*(\d+)"),
    ("plc", r"(ENABLE|DISABLE)\s*PLC\s*(\d+)"),
    ("ident", r"(VER|CID|TYPE)\b"),
]
_SCANNER = re.compile("|".join(f"(?P<{name}>{rx})" for name, rx in _TOKENS), re.I)
_MOTOR_OP = re.compile(r"[PVF?K]|J/|O(" + _NUM + ")", re.I)
_CTRL = {f"^{chr(c + 64)}": c for c in commands.CONTROL_READS | commands.CONTROL_ACTIONS}


class CommandSyntaxError(GuardError):
    """Text that is not a command of the known grammar; nothing was sent."""


def parse(text: str) -> list[Command]:
    """Typed commands for one line of user input (GuardError/CommandSyntaxError if refused)."""
    check_line(text)  # dangerous words, control characters, ';' are refused before parsing
    out: list[Command] = []
    pos, s = 0, text.strip()
    while pos < len(s):
        if s[pos].isspace():
            pos += 1
            continue
        m = _SCANNER.match(s, pos)
        if m is None:
            raise CommandSyntaxError(f"cannot parse {s[pos:]!r} (not a known command)")
        out.extend(_build(m))
        pos = m.end()
    return out


def _build(m: re.Match[str]) -> list[Command]:
    kind = m.lastgroup
    g = [x for x in m.groups() if x is not None][1:]  # this alternative's own groups
    if kind == "ctrl":
        key = f"^{g[0].upper()}"
        if key not in _CTRL:
            raise CommandSyntaxError(f"{key} is not a control character the terminal sends")
        return [commands.control(Ctrl(_CTRL[key]))]
    if kind == "motor":
        return _motor_ops(int(g[0]), g[1])
    if kind == "cs":
        cs, op = int(g[0]), g[1].upper()
        if op == "A":
            return [commands.abort(cs)]
        if op == "??":
            return [commands.cs_status(cs)]
        return [commands.run_program(cs, int(g[2]))]
    if kind == "mdef":
        if len(g) == 1:
            return [commands.m_definition(int(g[0]))]
        bit = int(g[3]) if len(g) > 3 else None
        width = int(g[4]) if len(g) > 4 else None
        return [commands.define_m(int(g[0]), g[1], int(g[2], 16), bit, width,
                                  g[5] if len(g) > 5 else None)]
    if kind == "range":
        return [commands.get_vars(g[0], int(g[1]), int(g[2]))]
    if kind == "assign":
        value = float(g[2]) if any(c in g[2] for c in ".eE") else int(g[2])
        return [commands.set_var(g[0], int(g[1]), value)]
    if kind == "var":
        return [commands.get_var(g[0], int(g[1]))]
    if kind == "list":
        return [commands.list_program(g[0], int(g[1]))]
    if kind == "plc":
        build = commands.enable_plc if g[0].upper() == "ENABLE" else commands.disable_plc
        return [build(int(g[1]))]
    return [{"VER": commands.version, "CID": commands.card_id,
             "TYPE": commands.card_type}[g[0].upper()]()]


def _motor_ops(motor: int, ops: str) -> list[Command]:
    out: list[Command] = []
    for op in _MOTOR_OP.finditer(ops):
        c = op.group().upper()
        if c in commands.MOTOR_ITEMS:
            out.append(commands.motor_reads([motor], c))
        elif c == "K":
            out.append(commands.kill(motor))
        elif c == "J/":
            out.append(commands.enable(motor))
        else:
            out.append(commands.open_loop(motor, float(op.group(1))))
    return out
