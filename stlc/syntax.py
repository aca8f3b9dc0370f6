"""Parsing: text -> surface IR (:class:`stlc.ir.Module`), with a span on every node.

The lark parser only builds the tree; the transformer below raises nothing. Every check lives in
:mod:`stlc.passes`. Syntax errors become ``E1xx`` diagnostics phrased for people: no lark terminal
name ever reaches a user, and common mistakes from other tools (``&&``, ``->``, ``==``) get a hint.
"""

from __future__ import annotations

import functools
import math
from importlib import resources
from typing import Optional

from . import ir
from .diagnostics import Diagnostic, SpecError

UNARY_TEMPORAL = {
    "always": ir.Always, "G": ir.Always,
    "eventually": ir.Eventually, "F": ir.Eventually,
    "historically": ir.Historically, "H": ir.Historically,
    "once": ir.Once, "O": ir.Once,
}
BINARY_TEMPORAL = {"until": ir.Until, "U": ir.Until, "wuntil": ir.WeakUntil, "since": ir.Since, "S": ir.Since}
KEYWORDS = frozenset(
    {"import", "signal", "param", "def", "extern", "spec", "true", "false", "inf", "not", "and", "or",
     "implies", "iff"} | set(UNARY_TEMPORAL) | set(BINARY_TEMPORAL)
)

# Mistakes people bring from C, Python, rtamt or MTL tools, and what to write instead.
_FOREIGN_OPERATORS = [
    ("&&", "'&&' is not an stlc operator", "write 'and'"),
    ("||", "'||' is not an stlc operator", "write 'or'"),
    ("->", "'->' is not an stlc operator", "write 'implies'"),
    ("<->", "'<->' is not an stlc operator", "write 'iff'"),
    ("==", "equality is not a predicate in stlc (its robustness is not informative)",
     "write 'abs(a - b) <= eps', or 'a >= b and a <= b'"),
    ("!=", "'!=' is not a predicate in stlc", "write 'not (a >= b and a <= b)' or 'abs(a - b) > eps'"),
    ("&", "'&' is not an stlc operator", "write 'and'"),
    ("|", "'|' is not an stlc operator", "write 'or'"),
    ("!", "'!' is not an stlc operator", "write 'not'"),
    ("**", "'**' is not an stlc operator", "write '^' for a power"),
    ("~", "'~' is not an stlc operator", "write 'not'"),
    ("=", "'=' is only used in declarations", "compare with '<=' or '>='"),
]

_TOKEN_WORDS = {"NAME": "a name", "NUMBER": "a number", "STRING": "a quoted path", "$END": "the end of the file"}


@functools.lru_cache(maxsize=1)
def _parser():
    from lark import Lark

    text = resources.files("stlc").joinpath("grammar.lark").read_text()
    return Lark(text, start="module", parser="lalr", propagate_positions=True, maybe_placeholders=True)


def _describe_terminal(name: str) -> str:
    if name in _TOKEN_WORDS:
        return _TOKEN_WORDS[name]
    term = _terminals().get(name)
    if term is not None:
        return f"'{term}'"
    return "something else"


@functools.lru_cache(maxsize=1)
def _terminals() -> dict[str, str]:
    out = {}
    for t in _parser().terminals:
        if t.pattern.type == "str":
            out[t.name] = t.pattern.value
    return out


def _span_of(meta_or_token, file: str) -> ir.Span:
    line = getattr(meta_or_token, "line", None)
    if line is None:
        return ir.Span(file)
    start = getattr(meta_or_token, "start_pos", 0) or 0
    end = getattr(meta_or_token, "end_pos", start + 1) or start + 1
    return ir.Span(file, line, meta_or_token.column, start, end)


def _merge(a: ir.Span, b: ir.Span) -> ir.Span:
    if not a:
        return b
    if not b:
        return a
    return ir.Span(a.file, a.line, a.column, a.start, max(a.end, b.end))


def _transformer(file: str):
    from lark import Token, v_args
    from lark.visitors import Transformer_NonRecursive as Transformer  # long chains must not hit the stack limit

    def sp(x) -> ir.Span:
        return _span_of(x, file)

    @v_args(meta=True)
    class ToIR(Transformer):
        def module(self, meta, items):
            return ir.Module(tuple(items), file, sp(meta))

        def import_stmt(self, meta, c):
            return ir.Import(str(c[0])[1:-1], sp(meta))

        def signal_decl(self, meta, names):
            return tuple(ir.SignalDecl(str(n), sp(n)) for n in names)

        # A declaration's span covers the whole statement (stlc fmt needs its extent).
        def param_decl(self, meta, c):
            return ir.ParamDecl(str(c[0]), c[1], sp(meta))

        def def_decl(self, meta, c):
            name, params, body = c
            return ir.Def(str(name), tuple(params or ()), body, sp(meta))

        def extern_decl(self, meta, c):
            name, params = c
            return ir.Extern(str(name), tuple(params or ()), sp(meta))

        def spec_decl(self, meta, c):
            return ir.SpecDecl(str(c[0]), c[1], sp(meta))

        def param_list(self, meta, names):
            return tuple(str(n) for n in names if n is not None)

        def iff(self, meta, c):
            return ir.Iff(c[0], c[2], sp(meta))

        def implies(self, meta, c):
            return ir.Implies(c[0], c[2], sp(meta))

        def or_(self, meta, c):
            return ir.Or((c[0], c[2]), sp(meta))

        def and_(self, meta, c):
            return ir.And((c[0], c[2]), sp(meta))

        def not_(self, meta, c):
            return ir.Not(c[1], sp(meta))

        def unary_op(self, meta, c):
            return c[0]

        binary_op = cmp_op = unary_op

        def unary_temporal(self, meta, c):
            op, interval, arg = c
            cls = UNARY_TEMPORAL[str(op)]
            return cls(arg, interval if interval is not None else ir.Interval(ir.Const(0.0), None, sp(op)), sp(meta))

        def binary_temporal(self, meta, c):
            lhs, op, interval, rhs = c
            cls = BINARY_TEMPORAL[str(op)]
            return cls(lhs, rhs, interval if interval is not None else ir.Interval(ir.Const(0.0), None, sp(op)), sp(meta))

        def interval(self, meta, c):
            # An 'inf' upper bound means unbounded (None); an 'inf' lower bound is kept so that the
            # time pass can reject it (E303).
            lo = c[0] if c[0] is not None else ir.Const(math.inf, sp(meta))
            return ir.Interval(lo, c[1], sp(meta))

        def inf(self, meta, c):
            return None

        def compare(self, meta, c):
            return ir.Compare(str(c[1]), c[0], c[2], sp(meta))

        def binop(self, meta, c):
            return ir.BinOp(str(c[1]), c[0], c[2], sp(meta))

        def neg(self, meta, c):
            return ir.Neg(c[1], sp(meta))

        def pow(self, meta, c):
            # The exponent is checked to be a whole number by the type pass; keep the term here.
            return ir.Apply("^", (c[0], c[2]), sp(meta))

        def number(self, meta, c):
            return ir.Const(float(c[0]), sp(c[0]))

        def name(self, meta, c):
            return ir.Name(str(c[0]), sp(c[0]))

        def call(self, meta, c):
            return ir.Apply(str(c[0]), tuple(a for a in c[1:] if a is not None), sp(meta))

        def true(self, meta, c):
            return ir.BoolConst(True, sp(c[0]))

        def false(self, meta, c):
            return ir.BoolConst(False, sp(c[0]))

    del Token
    return ToIR()


def _flatten_signals(module: ir.Module) -> ir.Module:
    items: list[ir.Node] = []
    for item in module.items:
        items.extend(item if isinstance(item, tuple) else (item,))
    return ir.Module(tuple(items), module.file, module.span)


def parse(text: str, file: str = "<string>") -> ir.Module:
    """Parse a whole ``.stl`` file into the surface IR. Raises :class:`SpecError` (E1xx)."""
    from lark.exceptions import UnexpectedInput

    try:
        tree = _parser().parse(text)
    except UnexpectedInput as exc:
        raise SpecError([_syntax_diagnostic(exc, text, file)], {file: text}) from None
    return _flatten_signals(_transformer(file).transform(tree))


def parse_formula(text: str, file: str = "<formula>") -> ir.Node:
    """Parse one formula or term, e.g. for ``--spec 'always (x > 0)'`` or tests."""
    module = parse(f"spec __formula__ = {text}", file)
    return module.items[-1].body  # type: ignore[attr-defined]


def _syntax_diagnostic(exc, text: str, file: str) -> Diagnostic:
    from lark.exceptions import UnexpectedCharacters, UnexpectedEOF

    line = getattr(exc, "line", None) or 1
    column = getattr(exc, "column", None) or 1
    pos = getattr(exc, "pos_in_stream", None)
    if pos is None:
        pos = len(text)
    if line < 0 or column < 0:  # end of input
        lines = text.splitlines() or [""]
        line, column, pos = len(lines), len(lines[-1]) + 1, len(text)
    expected = sorted(getattr(exc, "expected", None) or getattr(exc, "accepts", None) or [])
    words = sorted({_describe_terminal(e) for e in expected} - {"something else"})
    in_formula = "'and'" in words or "'+'" in words or isinstance(exc, UnexpectedCharacters)
    # The parser may have accepted the first character of a two-character operator ('-' of '->',
    # '*' of '**'), so look one character back too.
    for back in (0, 1):
        start = pos - back
        if start < 0 or (back and column - back < 1):
            continue
        rest = text[start:start + 3]
        for op, message, hint in _FOREIGN_OPERATORS:
            if rest.startswith(op) and (back == 0 or len(op) > 1) and (in_formula or op not in ("=", "==")):
                return Diagnostic("E102", message, ir.Span(file, line, column - back, start, start + len(op)), hint)
    if isinstance(exc, UnexpectedCharacters):
        ch = text[pos] if pos < len(text) else ""
        interval = _colon_interval(text, pos) if ch == ":" else None
        if interval is not None:
            lo, hi, written = interval
            return Diagnostic("E101", "unexpected ':' in an interval; stlc separates the bounds with a comma",
                              ir.Span(file, line, column, pos, pos + 1),
                              f"write [{lo}, {hi}] instead of {written} (bounds in seconds, both ends closed)")
        return Diagnostic("E101", f"unexpected character {ch!r}", ir.Span(file, line, column, pos, pos + 1))
    token = getattr(exc, "token", None)
    if isinstance(exc, UnexpectedEOF) or (token is not None and token.type == "$END"):
        got = "end of file"
        end = pos
    else:
        value = str(token) if token is not None else text[pos:pos + 1]
        got = f"'{value}'" if token is None or token.type != "NAME" else f"the name '{value}'"
        if token is not None and token.type == "NAME" and value in KEYWORDS:
            got = f"the keyword '{value}'"
        end = pos + max(1, len(value))
    help_text = None
    if "']'" in words:
        help_text = "an interval is written [lo, hi] with bounds in seconds, e.g. always[0, 2.5]"
    elif "')'" in words and len(words) <= 3:
        help_text = "is a ')' missing?"
    elif token is not None and token.type in ("NAME",) and len(expected) > 0 and "'='" in words:
        help_text = None
    message = f"unexpected {got}"
    if words and len(words) <= 8:
        message += "; expected " + _or_list(words)
    return Diagnostic("E101", message, ir.Span(file, line, column, pos, end), help_text)


def _colon_interval(text: str, pos: int) -> Optional[tuple[str, str, str]]:
    """``(lo, hi, as written)`` for an rtamt-style interval ``[a:b]`` (or ``[a:b)``) whose ':' is at
    ``pos``, else ``None``."""
    open_ = text.rfind("[", 0, pos)
    line_end = text.find("\n", pos)
    line_end = len(text) if line_end < 0 else line_end
    ends = [i for i in (text.find("]", pos, line_end), text.find(")", pos, line_end)) if i >= 0]
    if open_ < 0 or not ends or "\n" in text[open_:pos] or "]" in text[open_:pos]:
        return None
    close = min(ends)
    if ":" in text[pos + 1:close]:
        return None
    lo, hi = text[open_ + 1:pos].strip(), text[pos + 1:close].strip()
    return lo or "0", hi or "inf", text[open_:close + 1]


def _or_list(words: list[str]) -> str:
    if len(words) == 1:
        return words[0]
    return ", ".join(words[:-1]) + " or " + words[-1]


def number_text(x: float) -> str:
    """Shortest text that reads back as the same float (``1``, ``0.5``, ``1e-06``)."""
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    if float(x).is_integer() and abs(x) < 1e15:
        return str(int(x))
    return repr(float(x))
