"""Compiler passes over the IR: surface -> core -> discretised, plus horizons.

1. :func:`elaborate` resolves names (signals, params, defs, macros, specs, externs), checks types
   (``real`` terms vs ``bool`` formulas) and desugars to the core in one walk, collecting every
   diagnostic:

   * ``a >= b``, ``a > b``  ->  ``Predicate(a - b)``;  ``a <= b``, ``a < b``  ->  ``Predicate(b - a)``
     (strict and non-strict comparisons have the same robustness);
   * ``a implies b``  ->  ``(not a) or b``; nested ``and``/``or`` are flattened; ``not not a`` -> ``a``;
   * macros are expanded; interval bounds are evaluated to seconds with the current param values.

2. :func:`discretise` turns bounds in seconds into whole samples for a period ``dt``; a bound that is
   not a multiple of ``dt`` (to 1e-9 relative) is error E304.

3. :func:`horizon` gives, for every sub-formula, how many samples *after* the current one its value
   depends on (``math.inf`` for unbounded future operators), as in rtamt's horizon pass.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Any, Callable, Iterable, Mapping, Optional

from . import ir
from .diagnostics import Collector, did_you_mean

REAL, BOOL = "real", "bool"
BUILTINS = {"abs": (1, 1), "sqrt": (1, 1), "min": (2, None), "max": (2, None)}
_RELATIVE_TOLERANCE = 1e-9


@dataclass
class Scope:
    """Everything a module (with its imports) declares, by name."""

    signals: dict[str, ir.SignalDecl] = field(default_factory=dict)
    params: dict[str, ir.ParamDecl] = field(default_factory=dict)
    defs: dict[str, ir.Def] = field(default_factory=dict)
    externs: dict[str, ir.Extern] = field(default_factory=dict)
    specs: dict[str, ir.SpecDecl] = field(default_factory=dict)

    def all_names(self) -> list[str]:
        return [*self.signals, *self.params, *self.defs, *self.externs, *self.specs]

    def lookup(self, name: str) -> Optional[ir.Node]:
        for table in (self.signals, self.params, self.defs, self.externs, self.specs):
            if name in table:
                return table[name]
        return None

    def declare(self, item: ir.Node, diags: Collector) -> None:
        name = getattr(item, "name", None)
        if name is None:
            return
        from .syntax import KEYWORDS

        for word in (name, *getattr(item, "params", ())):
            if word in KEYWORDS:
                diags.error("E202", f"'{word}' is a keyword and cannot be used as a name", item.span,
                            f"choose another name, e.g. '{word}_'")
                return
        previous = self.lookup(name)
        if previous is not None:
            where = previous.span
            diags.error("E204", f"'{name}' is already declared at {where.file}:{where.line}:{where.column}",
                        item.span, "give it another name")
            return
        table = {ir.SignalDecl: self.signals, ir.ParamDecl: self.params, ir.Def: self.defs,
                 ir.Extern: self.externs, ir.SpecDecl: self.specs}[type(item)]
        table[name] = item


@dataclass(frozen=True)
class Typed:
    node: ir.Node
    type: str


class _Abort(Exception):
    """Stops elaborating one sub-tree after an error has been recorded."""


class Elaborator:
    """Resolves, type-checks and desugars surface IR against a :class:`Scope`."""

    def __init__(self, scope: Scope, param_values: Mapping[str, float], diags: Collector):
        self.scope = scope
        self.param_values = dict(param_values)
        self.diags = diags
        self._named: dict[str, Typed] = {}
        self._expanded: dict[tuple, Typed] = {}
        self._in_progress: list[str] = []

    # ---------------------------------------------------------------- entry points

    def spec(self, name: str) -> Optional[ir.Formula]:
        decl = self.scope.specs[name]
        try:
            typed = self._named_item(decl, decl.body, name)
        except _Abort:
            return None
        return typed.node if self._expect(typed, BOOL, decl.body.span) else None

    # ---------------------------------------------------------------- helpers

    def _fail(self, code: str, message: str, span: ir.Span, help: Optional[str] = None):
        self.diags.error(code, message, span, help)
        raise _Abort

    def _expect(self, typed: Typed, want: str, span: ir.Span) -> bool:
        if typed.type == want:
            return True
        if want == BOOL:
            self.diags.error("E210", "expected a formula, found a real-valued term", span,
                             "compare it with something, e.g. 'x > 0'")
        else:
            self.diags.error("E211", "expected a real-valued term, found a formula", span,
                             "a formula has a robustness but no value to compute with; use a def of the term")
        return False

    def _real(self, node: ir.Node, bindings) -> ir.Term:
        typed = self.visit(node, bindings)
        if not self._expect(typed, REAL, node.span):
            raise _Abort
        return typed.node  # type: ignore[return-value]

    def _bool(self, node: ir.Node, bindings) -> ir.Formula:
        typed = self.visit(node, bindings)
        if not self._expect(typed, BOOL, node.span):
            raise _Abort
        return typed.node  # type: ignore[return-value]

    def _named_item(self, decl: ir.Node, body: ir.Node, name: str) -> Typed:
        if name in self._named:
            return self._named[name]
        if name in self._in_progress:
            chain = " -> ".join([*self._in_progress[self._in_progress.index(name):], name])
            self._fail("E209", f"'{name}' is defined in terms of itself ({chain})", decl.span)
        self._in_progress.append(name)
        try:
            typed = self.visit(body, {})
        finally:
            self._in_progress.pop()
        self._named[name] = typed
        return typed

    # ---------------------------------------------------------------- the walk

    def visit(self, node: ir.Node, bindings: Mapping[str, Typed]) -> Typed:
        method = getattr(self, "visit_" + type(node).__name__)
        return method(node, bindings)

    def visit_Const(self, node: ir.Const, bindings) -> Typed:
        return Typed(node, REAL)

    def visit_BoolConst(self, node: ir.BoolConst, bindings) -> Typed:
        return Typed(node, BOOL)

    def visit_Name(self, node: ir.Name, bindings) -> Typed:
        name = node.name
        if name in bindings:
            return bindings[name]
        decl = self.scope.lookup(name)
        if isinstance(decl, ir.SignalDecl):
            return Typed(ir.SignalRef(name, node.span), REAL)
        if isinstance(decl, ir.ParamDecl):
            return Typed(ir.ParamRef(name, node.span), REAL)
        if isinstance(decl, ir.Def):
            if decl.params:
                self._fail("E207", f"'{name}' takes {len(decl.params)} argument(s): "
                                   f"write {name}({', '.join(decl.params)})", node.span)
            return self._named_item(decl, decl.body, name)
        if isinstance(decl, ir.SpecDecl):
            typed = self._named_item(decl, decl.body, name)
            return typed
        if isinstance(decl, ir.Extern):
            self._fail("E207", f"extern '{name}' is a function: call it with arguments", node.span)
        candidates = [*bindings, *self.scope.all_names()]
        hint = did_you_mean(name, candidates)
        if hint is None and not self.scope.signals:
            hint = f"declare it with 'signal {name}'"
        self._fail("E201", f"unknown name '{name}'", node.span, hint)
        raise AssertionError  # unreachable

    def visit_Neg(self, node: ir.Neg, bindings) -> Typed:
        arg = self._real(node.arg, bindings)
        if isinstance(arg, ir.Const):
            return Typed(ir.Const(-arg.value, node.span), REAL)
        return Typed(ir.Neg(arg, node.span), REAL)

    def visit_BinOp(self, node: ir.BinOp, bindings) -> Typed:
        lhs, rhs = self._both(node.lhs, node.rhs, bindings, self._real)
        return Typed(ir.BinOp(node.op, lhs, rhs, node.span), REAL)

    def _both(self, a, b, bindings, fn):
        return self._each((a, b), bindings, fn)

    def visit_Apply(self, node: ir.Apply, bindings) -> Typed:
        name = node.func
        if name == "^":
            base = self._real(node.args[0], bindings)
            exponent = self._constant(node.args[1], bindings, "an exponent")
            if not float(exponent).is_integer():
                self._fail("E212", f"the exponent {exponent:g} is not a whole number", node.args[1].span,
                           "use sqrt() for a square root, or write the power as a product")
            return Typed(ir.Pow(base, int(exponent), node.span), REAL)
        if name in BUILTINS and name not in bindings and self.scope.lookup(name) is None:
            lo, hi = BUILTINS[name]
            self._arity(node, lo, hi)
            args = tuple(self._each(node.args, bindings, self._real))
            return Typed(ir.Call(name, args, node.span), REAL)
        decl = self.scope.lookup(name)
        if isinstance(decl, ir.Extern):
            self._arity(node, len(decl.params), len(decl.params))
            args = tuple(self._each(node.args, bindings, self._real))
            return Typed(ir.Call(name, args, node.span), REAL)
        if isinstance(decl, ir.Def):
            if not decl.params:
                self._fail("E206", f"'{name}' takes no arguments", node.span, f"write '{name}' without parentheses")
            self._arity(node, len(decl.params), len(decl.params))
            args = self._each(node.args, bindings, self.visit)
            # A macro applied to the same elaborated arguments is the same formula: expand it once,
            # so macros that use the previous one twice stay linear (and share one node).
            expansion = (name, tuple((a.node, a.type) for a in args))
            if expansion in self._expanded:
                return self._expanded[expansion]
            inner = dict(zip(decl.params, args))
            key = f"{name}(...)"
            if key in self._in_progress:
                # Macros are expanded at their call sites, so a macro that calls itself never ends.
                chain = " -> ".join(k[:-5] for k in self._in_progress[self._in_progress.index(key):] if k.endswith("(...)"))
                self._fail("E209", f"macro '{name}' calls itself ({chain} -> {name})", node.span,
                           "macros are expanded where they are used, so they cannot be recursive")
            self._in_progress.append(key)
            try:
                typed = self._expanded[expansion] = self.visit(decl.body, inner)
                return typed
            except _Abort:
                last = self.diags.items[-1]
                note = f"in the expansion of '{name}' at {node.span.file}:{node.span.line}:{node.span.column}"
                if note not in last.notes and len(last.notes) < 4:
                    self.diags.items[-1] = dataclasses.replace(last, notes=(*last.notes, note))
                raise
            finally:
                self._in_progress.pop()
        if decl is not None:
            self._fail("E206", f"'{name}' is a {_kind(decl)}, not a function", node.span)
        hint = did_you_mean(name, [*BUILTINS, *self.scope.defs, *self.scope.externs])
        self._fail("E201", f"unknown function '{name}'", node.span,
                   hint or "declare it with 'def' (a macro) or 'extern def' (a Python function)")
        raise AssertionError

    def _arity(self, node: ir.Apply, lo: int, hi: Optional[int]) -> None:
        n = len(node.args)
        if n < lo or (hi is not None and n > hi):
            want = str(lo) if lo == hi else (f"at least {lo}" if hi is None else f"{lo} to {hi}")
            self._fail("E205", f"'{node.func}' takes {want} argument(s), {n} given", node.span)

    def _each(self, nodes, bindings, fn):
        # Elaborate every operand even if one fails, so the user sees all the errors at once.
        out, failed = [], False
        for x in nodes:
            try:
                out.append(fn(x, bindings))
            except _Abort:
                failed = True
        if failed:
            raise _Abort
        return out

    def visit_Compare(self, node: ir.Compare, bindings) -> Typed:
        lhs, rhs = self._both(node.lhs, node.rhs, bindings, self._real)
        if node.op in (">", ">="):
            term = _difference(lhs, rhs, node.span)
        else:
            term = _difference(rhs, lhs, node.span)
        return Typed(ir.Predicate(term, node.span), BOOL)

    def visit_Not(self, node: ir.Not, bindings) -> Typed:
        return Typed(_negate(self._bool(node.arg, bindings), node.span), BOOL)

    def _operands(self, node):
        """The operands of a chain ``a and b and c`` (left-nested by the parser), found without
        recursion so that long conjunctions do not exhaust the stack."""
        out, stack = [], [node]
        while stack:
            n = stack.pop()
            if type(n) is type(node):
                stack.extend(reversed(n.args))
            else:
                out.append(n)
        return out

    def _nary(self, cls, node, args):
        flat: list[ir.Formula] = []
        for a in args:
            flat.extend(a.args if isinstance(a, cls) else (a,))
        return Typed(cls(tuple(flat), node.span), BOOL)

    def visit_And(self, node: ir.And, bindings) -> Typed:
        return self._nary(ir.And, node, self._each(self._operands(node), bindings, self._bool))

    def visit_Or(self, node: ir.Or, bindings) -> Typed:
        return self._nary(ir.Or, node, self._each(self._operands(node), bindings, self._bool))

    def visit_Implies(self, node: ir.Implies, bindings) -> Typed:
        lhs, rhs = self._both(node.lhs, node.rhs, bindings, self._bool)
        return self._nary(ir.Or, node, [_negate(lhs, lhs.span), rhs])

    def visit_Iff(self, node: ir.Iff, bindings) -> Typed:
        lhs, rhs = self._both(node.lhs, node.rhs, bindings, self._bool)
        return Typed(ir.Iff(lhs, rhs, node.span), BOOL)

    def _interval(self, interval: ir.Interval, bindings) -> ir.Interval:
        lo = self._constant(interval.lo, bindings, "an interval bound") if interval.lo is not None else 0.0
        hi = self._constant(interval.hi, bindings, "an interval bound") if interval.hi is not None else None
        if math.isnan(lo) or (hi is not None and math.isnan(hi)):
            self._fail("E303", "an interval bound is not a number (NaN)", interval.span)
        if lo < 0 or (hi is not None and hi < 0):
            self._fail("E303", f"negative interval bound in [{_num(lo)}, {_num(hi)}]", interval.span,
                       "bounds are offsets in seconds from now: use a past operator (historically, once, since) "
                       "to look backwards")
        if math.isinf(lo):
            self._fail("E303", "the lower bound of an interval cannot be inf", interval.span)
        if hi is not None and math.isinf(hi):
            hi = None
        if hi is not None and lo > hi:
            self._fail("E301", f"empty interval [{_num(lo)}, {_num(hi)}]: the lower bound exceeds the upper bound",
                       interval.span, f"did you mean [{_num(hi)}, {_num(lo)}]?")
        return ir.Interval(float(lo), None if hi is None else float(hi), interval.span)

    def _unary_temporal(self, node, bindings) -> Typed:
        interval = None
        try:
            interval = self._interval(node.interval, bindings)
        except _Abort:
            pass
        arg = self._bool(node.arg, bindings)
        if interval is None:
            raise _Abort
        return Typed(type(node)(arg, interval, node.span), BOOL)

    visit_Always = visit_Eventually = visit_Historically = visit_Once = _unary_temporal

    def _binary_temporal(self, node, bindings) -> Typed:
        interval = None
        try:
            interval = self._interval(node.interval, bindings)
        except _Abort:
            pass
        lhs, rhs = self._both(node.lhs, node.rhs, bindings, self._bool)
        if interval is None:
            raise _Abort
        return Typed(type(node)(lhs, rhs, interval, node.span), BOOL)

    visit_Until = visit_Since = _binary_temporal

    def visit_WeakUntil(self, node: ir.WeakUntil, bindings) -> Typed:
        """``f wuntil[a, b] g = (f until[a, b] g) or always[0, b] f`` (``always f`` when unbounded)."""
        weak = self._binary_temporal(node, bindings).node
        until = ir.Until(weak.lhs, weak.rhs, weak.interval, node.span)
        held = ir.Always(until.lhs, ir.Interval(0.0, until.interval.hi, node.interval.span), node.span)
        return Typed(ir.Or((until, held), node.span), BOOL)

    # ---------------------------------------------------------------- constants

    def _constant(self, node: ir.Node, bindings, what: str) -> float:
        """Evaluate a constant term (numbers and params) to a float."""
        term = self._real(node, bindings)
        try:
            return evaluate_constant(term, self.param_values)
        except _NotConstant as exc:
            kind = "the extern function" if exc.args[2] == "extern" else "the signal"
            self._fail("E302", f"{what} must be a number or a param, but it depends on {kind} '{exc.args[0]}'",
                       exc.args[1] or node.span)
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            self._fail("E213", f"{what} cannot be evaluated: {exc}", node.span)
        raise AssertionError


class _NotConstant(Exception):
    pass


def evaluate_constant(term: ir.Node, params: Mapping[str, float]) -> float:
    """Value of a term built from numbers and params (raises _NotConstant on a signal)."""
    if isinstance(term, ir.Const):
        return float(term.value)
    if isinstance(term, ir.ParamRef):
        return float(params[term.name])
    if isinstance(term, ir.SignalRef):
        raise _NotConstant(term.name, term.span, "signal")
    if isinstance(term, ir.Neg):
        return -evaluate_constant(term.arg, params)
    if isinstance(term, ir.BinOp):
        a, b = evaluate_constant(term.lhs, params), evaluate_constant(term.rhs, params)
        if term.op == "/" and b == 0:
            raise ZeroDivisionError("division by zero")
        return {"+": a + b, "-": a - b, "*": a * b, "/": a / b if b else math.nan}[term.op]
    if isinstance(term, ir.Pow):
        return evaluate_constant(term.base, params) ** term.exponent
    if isinstance(term, ir.Call) and term.func in BUILTINS:
        args = [evaluate_constant(a, params) for a in term.args]
        if term.func == "sqrt":
            if args[0] < 0:
                raise ValueError("square root of a negative number")
            return math.sqrt(args[0])
        return {"abs": lambda: abs(args[0]), "min": lambda: min(args), "max": lambda: max(args)}[term.func]()
    if isinstance(term, ir.Call):
        raise _NotConstant(term.func, term.span, "extern")
    raise TypeError(type(term).__name__)


def _negate(f: ir.Formula, span: ir.Span) -> ir.Formula:
    """``not f`` with ``not not g = g`` and constants folded (both exact under every semantics)."""
    if isinstance(f, ir.Not):
        return f.arg
    if isinstance(f, ir.BoolConst):
        return ir.BoolConst(not f.value, span)
    return ir.Not(f, span)


def _difference(a: ir.Term, b: ir.Term, span: ir.Span) -> ir.Term:
    if isinstance(b, ir.Const) and b.value == 0:
        return a
    if isinstance(a, ir.Const) and a.value == 0:
        return ir.Neg(b, span)
    return ir.BinOp("-", a, b, span)


def _num(x: Optional[float]) -> str:
    from .syntax import number_text

    return "inf" if x is None else number_text(x)


def _kind(decl: ir.Node) -> str:
    return {ir.SignalDecl: "signal", ir.ParamDecl: "param", ir.SpecDecl: "spec", ir.Def: "def",
            ir.Extern: "extern"}.get(type(decl), "name")


# ------------------------------------------------------------------------- params


def param_values(scope: Scope, overrides: Mapping[str, float], diags: Collector,
                 file: str = "<string>") -> dict[str, float]:
    """Evaluate every param's default (params may use earlier params), then apply overrides."""
    values: dict[str, float] = {}
    busy: list[str] = []
    failed: set[str] = set()

    def value_of(name: str) -> float:
        if name in overrides:
            return float(overrides[name])
        if name in values:
            return values[name]
        if name in failed:
            raise _Abort
        decl = scope.params[name]
        if name in busy:
            chain = " -> ".join([*busy[busy.index(name):], name])
            diags.error("E208", f"param '{name}' depends on itself ({chain})", decl.span)
            failed.update(busy)
            raise _Abort
        busy.append(name)
        sub = Collector()
        elab = Elaborator(scope, _LazyParams(value_of), sub)
        try:
            term = elab._real(decl.value, {})
            values[name] = evaluate_constant(term, _LazyParams(value_of))
        except _NotConstant as exc:
            diags.error("E302", f"param '{name}' must be constant, but it depends on '{exc.args[0]}'", decl.value.span)
            failed.add(name)
            raise _Abort
        except (ZeroDivisionError, ValueError, OverflowError) as exc:
            diags.error("E213", f"param '{name}' cannot be evaluated: {exc}", decl.value.span)
            failed.add(name)
            raise _Abort
        except _Abort:
            failed.add(name)
            raise
        finally:
            diags.items.extend(sub.items)
            busy.pop()
        return values[name]

    for name in overrides:
        if name not in scope.params:
            diags.error("E203", f"unknown param '{name}'", ir.Span(file),
                        help=did_you_mean(name, scope.params) or f"params declared: {', '.join(scope.params) or 'none'}")
    for name in scope.params:
        try:
            values[name] = value_of(name)
        except _Abort:
            pass
    return values


class _LazyParams(dict):
    def __init__(self, fn: Callable[[str], float]):
        super().__init__()
        self._fn = fn

    def __getitem__(self, key: str) -> float:
        return self._fn(key)

    def __contains__(self, key) -> bool:  # pragma: no cover - only used through __getitem__
        return True


# ------------------------------------------------------------------------- discretisation


def discretise(formula: ir.Formula, dt: float, diags: Optional[Collector] = None) -> ir.Formula:
    """Replace interval bounds in seconds by whole samples of period ``dt``.

    A bound ``b`` must satisfy ``|b/dt - round(b/dt)| <= 1e-9 * max(1, b/dt)`` (error E304 otherwise).
    """
    own = diags is None
    if diags is None:
        diags = Collector()
    if not (dt > 0 and math.isfinite(dt)):
        diags.error("E305", f"the sampling period must be positive and finite, got {dt!r}")
        diags.raise_if_any()

    memo: dict[int, ir.Node] = {}

    def samples(x: float, span: ir.Span) -> int:
        q = x / dt
        if not math.isfinite(q) or abs(q) > 2 ** 53:
            diags.error("E303", f"the bound {_num(x)} s is too large for the sampling period dt = {_num(dt)} s",
                        span, "use an unbounded interval [a, inf] instead")
            return 0
        k = round(q)
        if abs(q - k) > _RELATIVE_TOLERANCE * max(1.0, abs(q)):
            lo, hi = math.floor(q) * dt, math.ceil(q) * dt
            diags.error("E304", f"the bound {_num(x)} s is not a multiple of the sampling period dt = {_num(dt)} s",
                        span, f"use {_num(round(lo, 12))} or {_num(round(hi, 12))}, or resample the trace")
        return int(k)

    def walk(node: ir.Node) -> ir.Node:
        key = id(node)
        if key in memo:
            return memo[key]
        if isinstance(node, ir.Temporal):
            iv = node.interval
            lo = samples(iv.lo, iv.span)
            hi = None if iv.hi is None else samples(iv.hi, iv.span)
            changes = {"interval": ir.Interval(lo, hi, iv.span)}
        else:
            changes = {}
        for f in dataclasses.fields(node):  # type: ignore[arg-type]
            if f.name in ("interval", "span"):
                continue
            value = getattr(node, f.name)
            if isinstance(value, ir.Formula):
                changes[f.name] = walk(value)
            elif isinstance(value, tuple) and value and isinstance(value[0], ir.Formula):
                changes[f.name] = tuple(walk(v) for v in value)
        out = dataclasses.replace(node, **changes) if changes else node  # type: ignore[type-var]
        memo[key] = out
        return out

    result = walk(formula)
    if own:
        diags.raise_if_any()
    return result  # type: ignore[return-value]


# ------------------------------------------------------------------------- horizons


def fold(root: ir.Node, rule: Callable[[ir.Node, list], Any]) -> Any:
    """``rule(node, [value of each child])``, bottom-up, each distinct node computed once; the
    root's value.

    Elaborated formulas share sub-formulas (a ``def`` used twice is one node), so a plain recursion
    is exponential in the nesting of such definitions; this walk is linear in the size of the shared
    graph, and iterative, so deep formulas do not exhaust Python's stack."""
    return fold_all(root, rule)[root]


def fold_all(root: ir.Node, rule: Callable[[ir.Node, list], Any]) -> dict:
    """:func:`fold`'s value of every distinct node, in post-order (children before parents)."""
    memo: dict[ir.Node, Any] = {}
    stack: list[tuple[ir.Node, bool]] = [(root, False)]
    while stack:
        node, expanded = stack.pop()
        if node in memo:
            continue
        kids = node.children()
        if expanded:
            memo[node] = rule(node, [memo[c] for c in kids])
            continue
        stack.append((node, True))
        stack.extend((c, False) for c in reversed(kids) if c not in memo)
    return memo


def reach_rule(look_future: bool) -> Callable[[ir.Node, list], float]:
    """The :func:`fold` rule of :func:`horizon` (``look_future``) or :func:`history`."""
    def rule(node: ir.Node, values: list) -> float:
        inner = max((v for c, v in zip(node.children(), values) if isinstance(c, ir.Formula)), default=0)
        if not isinstance(node, ir.Temporal) or node.future != look_future:
            return inner
        hi = node.interval.hi
        return math.inf if hi is None else hi + inner
    return rule


def horizon(formula: ir.Node) -> float:
    """Future horizon in samples (of a discretised formula) or seconds (of a core formula).

    ``hrz(atom) = 0``; boolean connectives take the max; ``always/eventually[a,b] f`` adds ``b``;
    ``f until[a,b] g`` adds ``b`` to the max of both; past operators add nothing (they look back).
    Unbounded future operators give ``inf``.
    """
    return fold(formula, reach_rule(look_future=True))


def history(formula: ir.Node) -> float:
    """Past horizon: how many samples *before* the current one the value depends on (the mirror
    image of :func:`horizon`: past operators add their bound, future ones nothing)."""
    return fold(formula, reach_rule(look_future=False))


def subformulas(formula: ir.Node) -> Iterable[ir.Node]:
    """Post-order walk, each distinct (by equality) node once; linear in the shared graph."""
    out: list[ir.Node] = []
    fold(formula, lambda node, _: out.append(node))
    return out


def signals_of(node: ir.Node) -> set[str]:
    return {n.name for n in subformulas(node) if isinstance(n, ir.SignalRef)}


def params_of(node: ir.Node) -> set[str]:
    return {n.name for n in subformulas(node) if isinstance(n, ir.ParamRef)}


def externs_of(node: ir.Node) -> set[str]:
    return {n.func for n in subformulas(node) if isinstance(n, ir.Call) and n.func not in BUILTINS}
