"""The canonical printer (``stlc fmt``, ``stlc compile``): one spelling per formula.

Dispatches on the node class through the MRO (like sympy's printers). Parentheses are added only where
precedence and associativity need them, plus around comparisons under temporal operators, for the
reader. ``parse(print(phi)) == phi`` holds for every surface formula (a property test checks it).
"""

from __future__ import annotations

from typing import Optional

from . import ir
from .syntax import number_text

# Binding strength, loosest first; mirrors grammar.lark.
IFF, IMPLIES, OR, AND, BINARY_TEMPORAL, PREFIX, COMPARE, SUM, PRODUCT, UNARY, POWER, ATOM = range(12)


ELLIPSIS = "..."


class Printer:
    def __init__(self, dt: Optional[float] = None, max_depth: Optional[int] = None):
        # With dt, a discretised formula's sample bounds are shown back in seconds. With max_depth,
        # a node nested deeper than that prints as '...'.
        self.dt = dt
        self.max_depth = max_depth
        self.elided = False
        self._depth = 0

    def __call__(self, node: ir.Node) -> str:
        return self.text(node)[0]

    def text(self, node) -> tuple[str, int]:
        if self.max_depth is not None and self._depth > self.max_depth:
            self.elided = True
            return ELLIPSIS, ATOM
        for cls in type(node).__mro__:
            rule = getattr(self, "print_" + cls.__name__, None)
            if rule is not None:
                self._depth += 1
                try:
                    return rule(node)
                finally:
                    self._depth -= 1
        raise TypeError(f"cannot print {type(node).__name__}")

    def at(self, node, level: int) -> str:
        """``node`` printed so that it binds at least as tightly as ``level``."""
        s, own = self.text(node)
        return s if own >= level else f"({s})"

    def operand(self, node) -> str:
        """Argument of a temporal operator or ``not``: parenthesise anything looser than a prefix,
        and comparisons too (``always (x > 0)`` reads better than ``always x > 0``)."""
        s, own = self.text(node)
        return s if own >= PREFIX and own != COMPARE else f"({s})"

    # ---- terms
    def print_Const(self, node):
        v = float(node.value)
        return number_text(v), (UNARY if v < 0 else ATOM)

    def print_Name(self, node):
        return node.name, ATOM

    print_SignalRef = print_ParamRef = print_Name

    def print_Neg(self, node):
        return "-" + self.at(node.arg, UNARY), UNARY

    def print_BinOp(self, node):
        level = SUM if node.op in "+-" else PRODUCT
        return f"{self.at(node.lhs, level)} {node.op} {self.at(node.rhs, level + 1)}", level

    def print_Pow(self, node):
        return f"{self.at(node.base, ATOM)} ^ {number_text(node.exponent)}", POWER

    def print_Apply(self, node):
        if node.func == "^":
            return f"{self.at(node.args[0], ATOM)} ^ {self.at(node.args[1], UNARY)}", POWER
        return f"{node.func}({', '.join(self(a) for a in node.args)})", ATOM

    print_Call = print_Apply

    # ---- formulas
    def print_BoolConst(self, node):
        return ("true" if node.value else "false"), ATOM

    def print_Compare(self, node):
        return f"{self.at(node.lhs, SUM)} {node.op} {self.at(node.rhs, SUM)}", COMPARE

    def print_Predicate(self, node):
        term = node.term
        # `a >= b` reads back as `a - b` unless a side is the constant 0 (passes._difference drops it),
        # so a literal `x - 0` keeps the general form and the printed text elaborates to this very node.
        if isinstance(term, ir.BinOp) and term.op == "-" and not (_is_zero(term.lhs) or _is_zero(term.rhs)):
            return f"{self.at(term.lhs, SUM)} >= {self.at(term.rhs, SUM)}", COMPARE
        if isinstance(term, ir.Neg):
            return f"{self.at(term.arg, SUM)} <= 0", COMPARE
        return f"{self.at(term, SUM)} >= 0", COMPARE

    def print_Not(self, node):
        return "not " + self.operand(node.arg), PREFIX

    def _chain(self, node, word, level):
        first, *rest = node.args
        parts = [self.at(first, level)] + [self.at(a, level + 1) for a in rest]
        return f" {word} ".join(parts), level

    def print_And(self, node):
        return self._chain(node, "and", AND)

    def print_Or(self, node):
        return self._chain(node, "or", OR)

    def print_Implies(self, node):
        return f"{self.at(node.lhs, IMPLIES + 1)} implies {self.at(node.rhs, IMPLIES)}", IMPLIES

    def print_Iff(self, node):
        return f"{self.at(node.lhs, IFF)} iff {self.at(node.rhs, IFF + 1)}", IFF

    def interval(self, iv: ir.Interval) -> str:
        lo, hi = iv.lo, iv.hi
        if hi is None and (lo is None or lo == 0 or (isinstance(lo, ir.Const) and lo.value == 0)):
            return ""
        return f"[{self.bound(lo)}, {self.bound(hi)}]"

    def bound(self, b) -> str:
        if b is None:
            return "inf"
        if isinstance(b, ir.Node):
            return self.at(b, SUM)
        if isinstance(b, int) and self.dt is not None:
            return number_text(round(b * self.dt, 12))
        return number_text(b)

    def print_Temporal(self, node):
        if isinstance(node, (ir.Until, ir.Since)):
            return (f"{self.at_binary(node.lhs, BINARY_TEMPORAL)} {node.keyword}{self.interval(node.interval)} "
                    f"{self.operand(node.rhs)}", BINARY_TEMPORAL)
        return f"{node.keyword}{self.interval(node.interval)} {self.operand(node.arg)}", PREFIX

    def at_binary(self, node, level):
        s, own = self.text(node)
        return s if own >= level and own != COMPARE else f"({s})"

    # ---- declarations
    def print_Module(self, node):
        return "\n".join(self(item) for item in node.items), ATOM

    def print_Import(self, node):
        return f'import "{node.path}"', ATOM

    def print_SignalDecl(self, node):
        return f"signal {node.name}", ATOM

    def print_ParamDecl(self, node):
        return f"param {node.name} = {self(node.value)}", ATOM

    def print_Def(self, node):
        params = f"({', '.join(node.params)})" if node.params else ""
        return f"def {node.name}{params} = {self(node.body)}", ATOM

    def print_Extern(self, node):
        return f"extern def {node.name}({', '.join(node.params)})", ATOM

    def print_SpecDecl(self, node):
        return f"spec {node.name} = {self(node.body)}", ATOM


def print_formula(node: ir.Node, dt: Optional[float] = None, limit: Optional[int] = None) -> str:
    """The canonical text of ``node``; with ``limit``, at most about that many characters: the
    deepest parts are elided as '...' (the nesting is cut at the deepest level that fits).

    A formula built from shared definitions can print exponentially long, so its printed size is
    counted first on the shared graph (linear), and only a bounded depth is ever printed."""
    if limit is None or printed_size(node) <= limit:
        return Printer(dt)(node)
    best = ELLIPSIS
    for depth in range(1, 64):  # each level at most doubles the text: this stops after ~log2(limit) prints
        printer = Printer(dt, max_depth=depth)
        text = printer(node)
        if len(text) > limit:
            break
        best = text
        if not printer.elided:
            break
    return best


def printed_size(node: ir.Node) -> float:
    """An upper bound on ``len(print_formula(node))`` (up to a constant per node), counted without
    printing: each node's own text plus its children's."""
    from .passes import fold

    return fold(node, lambda n, kids: 16 + len(getattr(n, "name", "") or getattr(n, "func", "") or "")
                + sum(kids))


def format_source(text: str, file: str = "<string>") -> str:
    """``stlc fmt``: the file printed canonically. Comments are kept (a comment on a declaration's
    lines follows it), signals declared on one line stay on one line, and any run of blank lines
    between declarations becomes one blank line."""
    from .syntax import parse

    module = parse(text, file)
    comments = _comments(text)
    printer = Printer()
    # (first line, last line, text) for each declaration, with signal lists merged.
    entries: list[list] = []
    for item in module.items:
        first = item.span.line
        last = text.count("\n", 0, max(item.span.start, item.span.end - 1)) + 1
        if isinstance(item, ir.SignalDecl) and entries and entries[-1][3] == "signal" and entries[-1][0] == first:
            entries[-1][2] += ", " + item.name
            continue
        body = f"signal {item.name}" if isinstance(item, ir.SignalDecl) else printer(item)
        entries.append([first, last, body, "signal" if isinstance(item, ir.SignalDecl) else ""])
    events = []
    claimed = set()
    for first, last, body, _ in entries:
        trailing = [c for line, c in comments if first <= line <= last]
        claimed.update(line for line, _ in comments if first <= line <= last)
        events.append((first, last, body + ("  " + " ".join(trailing) if trailing else "")))
    events += [(line, line, c) for line, c in comments if line not in claimed]
    events.sort()
    source_lines = text.splitlines()
    out: list[str] = []
    previous_last = None
    for first, last, body in events:
        if previous_last is not None and any(not source_lines[j].strip() for j in range(previous_last, first - 1)):
            out.append("")
        out.append(body)
        previous_last = last
    return "\n".join(out) + "\n" if out else ""


def _comments(text: str) -> list[tuple[int, str]]:
    """(line, comment) for every ``#`` comment outside a string."""
    out = []
    for number, line in enumerate(text.splitlines(), 1):
        in_string = False
        for j, ch in enumerate(line):
            if ch == '"':
                in_string = not in_string
            elif ch == "#" and not in_string:
                out.append((number, line[j:].rstrip()))
                break
    return out


def _is_zero(term) -> bool:
    return isinstance(term, ir.Const) and term.value == 0
