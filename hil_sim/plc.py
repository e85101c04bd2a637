"""The PMAC program language: scanner, expressions, statements, and their compiled form.

Programs and PLCs are parsed line by line when they are downloaded (a bad line is refused with
ERR003, as the controller refuses it) and compiled on CLOSE into one Python generator
function. Suspension points are ``yield``: a motion program yields each move or dwell to its
runner; both kinds yield at ENDWHILE, which is where a PMAC ends a PLC scan (or waits for the
next servo cycle in a motion program), and a PLC yields once at the end of every pass.

Generated code only ever contains numbers we formatted, fixed helper names and string
literals passed through ``repr`` — never raw text from the host.
"""

from __future__ import annotations

import math
import re
from collections.abc import Callable, Generator, Iterable
from dataclasses import dataclass
from typing import Any

AXES = "XYZABCUVW"

_NUMBER = re.compile(r"\$[0-9A-F]+|\d+\.?\d*(?:E[+-]?\d+)?|\.\d+(?:E[+-]?\d+)?")
_INT = re.compile(r"\d+")
_FUNCS = ("ATAN2", "ASIN", "ACOS", "ATAN", "SQRT", "SIN", "COS", "TAN", "ABS", "INT", "EXP", "LN")
_CMP = (("!=", "!="), ("<>", "!="), ("!>", "<="), ("!<", ">="), (">=", ">="), ("<=", "<="),
        ("==", "=="), ("=", "=="), (">", ">"), ("<", "<"))  # fmt: skip
#: One past the highest number of each variable kind.
VAR_LIMITS = {"I": 8192, "P": 8192, "Q": 8192, "M": 8192}


class PmacSyntaxError(ValueError):
    """A line the controller would refuse; ``code`` is the ERR number it answers."""

    def __init__(self, code: int, text: str) -> None:
        super().__init__(text)
        self.code = code


class Scanner:
    """A cursor over one command line; whitespace between tokens is insignificant."""

    def __init__(self, text: str) -> None:
        self.text = text
        self.up = text.upper()
        self.n = len(text)
        self.i = 0

    def ws(self) -> None:
        i, up = self.i, self.up
        while i < self.n and up[i] in " \t":
            i += 1
        self.i = i

    def at_end(self) -> bool:
        self.ws()
        return self.i >= self.n

    def peek(self, k: int = 1) -> str:
        self.ws()
        return self.up[self.i : self.i + k]

    def accept(self, *words: str) -> str | None:
        """Consume the first of ``words`` that starts here (give longer words first)."""
        self.ws()
        for w in words:
            if self.up.startswith(w, self.i):
                self.i += len(w)
                return w
        return None

    def expect(self, word: str) -> None:
        if not self.accept(word):
            raise PmacSyntaxError(3, f"expected {word!r} at column {self.i + 1}")

    def number(self) -> float | None:
        self.ws()
        m = _NUMBER.match(self.up, self.i)
        if not m:
            return None
        self.i = m.end()
        tok = m.group()
        value = float(int(tok[1:], 16)) if tok[0] == "$" else float(tok)
        if not math.isfinite(value):
            raise PmacSyntaxError(3, f"number {tok} out of range")
        return value

    def integer(self) -> int | None:
        self.ws()
        m = _INT.match(self.up, self.i)
        if not m:
            return None
        self.i = m.end()
        return int(m.group())

    def need_int(self) -> int:
        n = self.integer()
        if n is None:
            raise PmacSyntaxError(3, f"expected a number at column {self.i + 1}")
        return n

    def string(self) -> str:
        """A double-quoted string (case kept); the scanner must sit on its opening quote."""
        self.expect('"')
        end = self.text.find('"', self.i)
        if end < 0:
            raise PmacSyntaxError(3, "unterminated string")
        s = self.text[self.i : end]
        self.i = end + 1
        return s

    def rest(self) -> str:
        s = self.text[self.i :].strip()
        self.i = self.n
        return s


@dataclass(frozen=True)
class Expr:
    """Python source of an expression; ``const`` is set when it is a plain number."""

    src: str
    const: float | None = None


def _num(v: float) -> Expr:
    return Expr(repr(float(v)), float(v))


def parse_var_index(sc: Scanner, letter: str) -> Expr:
    """The index after I/P/Q/M: a number, or a parenthesised expression."""
    n = sc.integer()
    if n is not None:
        if n >= VAR_LIMITS[letter]:
            raise PmacSyntaxError(3, f"{letter}{n} out of range")
        return _num(n)
    if sc.accept("("):
        e = parse_expr(sc)
        sc.expect(")")
        return Expr(f"_ix({e.src}, {VAR_LIMITS[letter]})")
    raise PmacSyntaxError(3, f"expected a {letter}-variable number")


def var_read(letter: str, index: Expr) -> str:
    ix = str(int(index.const)) if index.const is not None else index.src
    return {"P": f"P[{ix}]", "I": f"IG({ix}, 0.0)", "Q": f"QG({ix})", "M": f"MG({ix})"}[letter]


def var_write(letter: str, index: Expr, value: str) -> str:
    ix = str(int(index.const)) if index.const is not None else index.src
    return {"P": f"P[{ix}] = {value}", "I": f"IV[{ix}] = {value}", "Q": f"QS({ix}, {value})",
            "M": f"MS({ix}, {value})"}[letter]  # fmt: skip


def _primary(sc: Scanner) -> Expr:
    sc.ws()
    c = sc.peek()
    if c in ("$", ".") or c.isdigit():
        v = sc.number()
        if v is None:
            raise PmacSyntaxError(3, f"bad number at column {sc.i + 1}")
        return _num(v)
    if c == "(":
        sc.accept("(")
        e = parse_expr(sc)
        sc.expect(")")
        return Expr(f"({e.src})", e.const)
    f = sc.accept(*_FUNCS)
    if f:
        sc.expect("(")
        a = parse_expr(sc)
        if f == "ATAN2":
            sc.expect(",")
            b = parse_expr(sc)
            sc.expect(")")
            return Expr(f"F_ATAN2({a.src}, {b.src})")
        sc.expect(")")
        return Expr(f"F_{f}({a.src})")
    if c in VAR_LIMITS:
        sc.accept(c)
        return Expr(var_read(c, parse_var_index(sc, c)))
    raise PmacSyntaxError(3, f"expected a value at column {sc.i + 1}")


def _unary(sc: Scanner) -> Expr:
    if sc.accept("-"):
        e = _unary(sc)
        return _num(-e.const) if e.const is not None else Expr(f"(-{e.src})")
    if sc.accept("+"):
        return _unary(sc)
    return _primary(sc)


_PYOP = {"+": "+", "-": "-", "*": "*", "/": "/", "%": "%", "&": "&", "|": "|", "^": "^"}


def _binary(sc: Scanner, ops: str, sub: Callable[[Scanner], Expr]) -> Expr:
    left = sub(sc)
    while True:
        sc.ws()
        op = sc.peek()
        # '^' followed by a letter is a control-character reference (CMD^K), not XOR.
        if op not in ops or not op:
            return left
        sc.i += 1
        right = sub(sc)
        if op in "&|^":
            left = Expr(f"float(int({left.src}) {op} int({right.src}))")
        else:
            left = Expr(f"({left.src} {_PYOP[op]} {right.src})")


def parse_expr(sc: Scanner) -> Expr:
    """expr := term (+ - | ^ term)*, term := unary (* / % & unary)*."""
    return _binary(sc, "+-|^", lambda s: _binary(s, "*/%&", _unary))


def parse_condition(sc: Scanner) -> str:
    """A parenthesised condition: comparisons joined by AND / OR."""
    sc.expect("(")
    src = _cond_or(sc)
    sc.expect(")")
    return src


def _cond_or(sc: Scanner) -> str:
    parts = [_cond_and(sc)]
    while sc.accept("OR"):
        parts.append(_cond_and(sc))
    return " or ".join(parts)


def _cond_and(sc: Scanner) -> str:
    parts = [_comparison(sc)]
    while sc.accept("AND"):
        parts.append(_comparison(sc))
    return " and ".join(parts)


def _comparison(sc: Scanner) -> str:
    start = sc.i
    if sc.accept("("):
        # Either a nested condition or a parenthesised left operand: try the condition first.
        try:
            inner = _cond_or(sc)
            sc.expect(")")
            return f"({inner})"
        except PmacSyntaxError:
            sc.i = start
    left = parse_expr(sc)
    sc.ws()
    for tok, py in _CMP:
        if sc.accept(tok):
            right = parse_expr(sc)
            return f"({left.src} {py} {right.src})"
    raise PmacSyntaxError(3, f"expected a comparison at column {sc.i + 1}")


# ---------------------------------------------------------------- statements


@dataclass(frozen=True)
class Stmt:
    """One parsed statement: ``kind`` is code | if | else | endif | while | endwhile."""

    kind: str
    src: str = ""


_KEYWORD_STMTS = ("ENDWHILE", "ENDW", "ENDIF", "ENDI", "ELSE", "WHILE", "IF")
_MOTION_MODES = ("LINEAR", "RAPID")
_MOTION_PARAMS = ("TA", "TS", "TM", "F", "DWELL", "DELAY")


def parse_statements(line: str, *, motion: bool) -> list[Stmt]:
    """All statements of one buffer line (a motion program when ``motion``, else a PLC)."""
    sc = Scanner(line)
    out: list[Stmt] = []
    while not sc.at_end():
        out.extend(_statement(sc, motion))
    return out


def _statement(sc: Scanner, motion: bool) -> list[Stmt]:
    kw = sc.accept(*_KEYWORD_STMTS)
    if kw in ("IF", "WHILE"):
        cond = parse_condition(sc)
        kind = kw.lower()
        if kw == "IF" and not sc.at_end():
            # One-line IF: the statements after the condition are its body.
            body: list[Stmt] = []
            while not sc.at_end():
                body.extend(_statement(sc, motion))
            return [Stmt(kind, cond), *body, Stmt("endif")]
        return [Stmt(kind, cond)]
    if kw:
        return [Stmt({"ENDWHILE": "endwhile", "ENDW": "endwhile", "ENDIF": "endif",
                      "ENDI": "endif", "ELSE": "else"}[kw])]  # fmt: skip
    if sc.accept("CMD"):
        if sc.accept("^"):
            ch = sc.peek()
            if not ch.isalpha():
                raise PmacSyntaxError(3, "CMD^ needs a letter")
            sc.i += 1
            return [Stmt("code", f"CTRL({ord(ch) - 64})")]
        return [Stmt("code", f"CMD({sc.string()!r})")]
    if sc.accept("SEND"):
        sc.accept("S", "P", "R")  # SENDS/SENDP/SENDR: port choice, all to the response port
        return [Stmt("code", f"SEND({sc.string()!r})")]
    if sc.accept("ADDRESS", "ADR"):
        parts = []
        while True:
            if sc.accept("#"):
                parts.append(f"ADDR_MOTOR({sc.need_int()})")
            elif sc.accept("&"):
                parts.append(f"ADDR_CS({sc.need_int()})")
            else:
                break
        if not parts:
            raise PmacSyntaxError(3, "ADDRESS needs #n or &n")
        return [Stmt("code", p) for p in parts]
    word = sc.accept("ENABLE", "ENA", "DISABLE", "DIS")
    if word:
        sc.expect("PLC")
        nums = parse_int_list(sc)
        fn = "ENABLE_PLC" if word.startswith("EN") else "DISABLE_PLC"
        return [Stmt("code", f"{fn}({nums!r})")]
    if sc.accept("RETURN", "RET", "STOP"):
        return [Stmt("code", "return")]
    if motion:
        stmt = _motion_statement(sc)
        if stmt is not None:
            return [stmt]
    letter = sc.peek()
    if letter in VAR_LIMITS:
        sc.accept(letter)
        index = parse_var_index(sc, letter)
        if not sc.accept("==", "="):
            raise PmacSyntaxError(3, "a statement must assign a value")
        value = parse_expr(sc)
        return [Stmt("code", var_write(letter, index, value.src))]
    raise PmacSyntaxError(3, f"unrecognised statement at column {sc.i + 1}: {sc.text[sc.i:]!r}")


def _motion_statement(sc: Scanner) -> Stmt | None:
    mode = sc.accept(*_MOTION_MODES)
    if mode:
        return Stmt("code", f"MODE({mode!r}, 0.0)")
    if sc.accept("PVT"):
        return Stmt("code", f"MODE('PVT', {parse_expr(sc).src})")
    if sc.accept("SPLINE1", "SPLINE"):
        return Stmt("code", f"MODE('PVT', {parse_expr(sc).src})")
    word = sc.accept("INC", "ABS")
    if word:
        axes = ""
        if sc.accept("("):
            while not sc.accept(")"):
                a = sc.peek()
                if a not in AXES or not a:
                    raise PmacSyntaxError(3, "bad axis list")
                sc.i += 1
                axes += a
                sc.accept(",")
        return Stmt("code", f"INCABS({word == 'INC'!r}, {axes or AXES!r})")
    param = sc.accept(*_MOTION_PARAMS)
    if param:
        value = parse_expr(sc)
        if param in ("DWELL", "DELAY"):
            return Stmt("code", f"yield DWELL({value.src})")
        return Stmt("code", f"PARAM({param!r}, {value.src})")
    if sc.peek() in tuple(AXES) and sc.peek():
        targets, vels = [], []
        while sc.peek() in tuple(AXES) and sc.peek():
            a = sc.peek()
            sc.i += 1
            targets.append(f"{a!r}: {parse_expr(sc).src}")
            if sc.accept(":"):
                vels.append(f"{a!r}: {parse_expr(sc).src}")
        return Stmt("code", f"yield MOVE({{{', '.join(targets)}}}, {{{', '.join(vels)}}})")
    return None


def parse_int_list(sc: Scanner) -> list[int]:
    """``n``, ``n..m`` or ``n,m,…`` (ranges and lists of PLC/program numbers)."""
    first = sc.need_int()
    if sc.accept(".."):
        last = sc.need_int()
        return list(range(first, last + 1))
    nums = [first]
    while sc.accept(","):
        nums.append(sc.need_int())
    return nums


# ---------------------------------------------------------------- compilation


def checked_index(value: float, limit: int) -> int:
    """A computed variable index (``P(P1+1)``), checked against the variable's range."""
    i = int(value)
    if not 0 <= i < limit:
        raise IndexError(f"variable index {i} out of range")
    return i


_TRIG_NAMES = ("F_SIN", "F_COS", "F_TAN", "F_ASIN", "F_ACOS", "F_ATAN", "F_ATAN2", "F_SQRT",
               "F_ABS", "F_INT", "F_EXP", "F_LN")  # fmt: skip


def expression_functions(iv: dict[int, float]) -> dict[str, Callable]:
    """The expression functions; trig honours I15 (0: degrees, the default; 1: radians)."""

    def to_rad(x: float) -> float:
        return x if iv.get(15, 0.0) else math.radians(x)

    def from_rad(x: float) -> float:
        return x if iv.get(15, 0.0) else math.degrees(x)

    funcs = (
        lambda x: math.sin(to_rad(x)),
        lambda x: math.cos(to_rad(x)),
        lambda x: math.tan(to_rad(x)),
        lambda x: from_rad(math.asin(x)),
        lambda x: from_rad(math.acos(x)),
        lambda x: from_rad(math.atan(x)),
        lambda y, x: from_rad(math.atan2(y, x)),
        math.sqrt,
        abs,
        lambda x: float(math.floor(x)),
        math.exp,
        math.log,
    )
    return dict(zip(_TRIG_NAMES, funcs, strict=True))


# What a compiled buffer may call; the runner's environment provides each (None if unused).
ENV_NAMES = ("P", "IV", "QG", "QS", "MG", "MS", "CMD", "CTRL", "SEND", "ADDR_MOTOR", "ADDR_CS",
             "ENABLE_PLC", "DISABLE_PLC", "MODE", "INCABS", "PARAM", "MOVE", "DWELL")  # fmt: skip
_ALL_NAMES = (*ENV_NAMES, "IG", "_ix", *_TRIG_NAMES)


@dataclass
class Program:
    """A compiled buffer: ``start(env)`` returns a fresh generator running it once."""

    source: str
    factory: Callable[[dict[str, Any]], Callable[[], Generator[Any, None, None]]]

    def bind(self, env: Any) -> Callable[[], Generator[Any, None, None]]:
        """The buffer bound to ``env`` (attributes named as ENV_NAMES)."""
        names: dict[str, Any] = {name: getattr(env, name, None) for name in ENV_NAMES}
        names["IG"] = env.IV.get
        names["_ix"] = checked_index
        names.update(expression_functions(env.IV))
        return self.factory(names)


def compile_buffer(lines: Iterable[str], *, motion: bool) -> Program:
    """Compile a buffer's lines; raises PmacSyntaxError (ERR009) on a structure error."""
    body: list[str] = []
    depth = 2
    stack: list[str] = []
    for line in lines:
        for st in parse_statements(line, motion=motion):
            pad = "    " * depth
            if st.kind in ("if", "while"):
                body += [f"{pad}{st.kind} {st.src}:", f"{pad}    pass"]
                stack.append(st.kind)
                depth += 1
            elif st.kind == "else":
                if not stack or stack[-1] != "if":
                    raise PmacSyntaxError(9, "ELSE without IF")
                stack[-1] = "else"
                body += [f"{'    ' * (depth - 1)}else:", f"{pad}pass"]
            elif st.kind == "endif":
                if not stack or stack[-1] not in ("if", "else"):
                    raise PmacSyntaxError(9, "ENDIF without IF")
                stack.pop()
                depth -= 1
            elif st.kind == "endwhile":
                if not stack or stack[-1] != "while":
                    raise PmacSyntaxError(9, "ENDWHILE without WHILE")
                body.append(f"{pad}yield None")  # a PMAC ends the scan / servo cycle here
                stack.pop()
                depth -= 1
            else:
                body.append(f"{pad}{st.src}")
    if stack:
        raise PmacSyntaxError(9, f"{stack[-1].upper()} without its end")
    code = ["def _make(E):"]
    code += [f"    {name} = E[{name!r}]" for name in _ALL_NAMES]
    code += ["    def _run():", "        if False:", "            yield None", *body]
    code.append("    return _run")
    source = "\n".join(code) + "\n"
    namespace: dict[str, Any] = {}
    exec(compile(source, "<pmac buffer>", "exec"), namespace)
    return Program(source, namespace["_make"])


def normalise_line(line: str) -> str:
    """A buffer line as LIST prints it: upper case outside strings, no comment, single spaces."""
    out, in_str = [], False
    for ch in line:
        if ch == '"':
            in_str = not in_str
        elif ch == ";" and not in_str:
            break
        out.append(ch if in_str else ch.upper())
    text = "".join(out)
    parts = re.split(r'("[^"]*")', text)
    return "".join(p if p.startswith('"') else re.sub(r"[ \t]+", " ", p) for p in parts).strip()


class PlcRunner:
    """One enabled PLC: each ``scan()`` runs one pass, or up to the next ENDWHILE."""

    def __init__(self, program: Program, env: Any) -> None:
        self._run = program.bind(env)
        self._gen: Generator[Any, None, None] | None = None

    def scan(self) -> None:
        """One scan; a pass that ends (or RETURNs) starts again at the top next scan."""
        if self._gen is None:
            self._gen = self._run()
        try:
            next(self._gen)
        except StopIteration:
            self._gen = None
