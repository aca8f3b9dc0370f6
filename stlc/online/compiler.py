"""The online monitor's compiler: the :class:`~stlc.compiled.CompiledSpec`'s node graph to stream nodes.

Each distinct node of the compiled graph becomes one :class:`StreamNode` (shared sub-formulas once), and
its latency is the compiled spec's horizon of that node (``compiled.horizon_of``): the one definition of
"how far ahead a value reads" that also gives E403 and the MPC horizon. :mod:`stlc.online.codegen`
writes the per-sample program from these nodes."""

from __future__ import annotations

import copy
import math
from functools import partial
from typing import Any, Callable, Mapping

from .. import ir
from ..diagnostics import Collector
from ..semantics import Semantics
from .semantics_code import SemanticsCode
from .terms import fmax, fmin, is_literal, literal, power, sqrt
from .until import since_op, until_op
from .windows import InlineWindow

INF = math.inf
NAN = math.nan


#: the term functions written inline (every other call is an extern's implementation, called)
BUILTIN_CALLS = ("abs", "sqrt", "min", "max")


class StreamNode:
    """One sub-formula of the monitored formula."""

    __slots__ = ("formula", "kind", "var", "latency", "in_latency", "children", "op", "index", "make")

    def __init__(self, formula, kind, var, latency, in_latency, children, op=None):
        self.formula = formula
        self.kind = kind              # 'pred', 'const', 'not', 'and', 'or', 'iff', 'temporal'
        self.var = var
        self.latency = latency        # value for sample k is final at update k + latency
        self.in_latency = in_latency  # latency of the aligned inputs
        self.children = children
        self.op = op
        self.index = 0
        self.make = None              # () -> a fresh op (Compiler.renew)


class Compiler:
    """Stream nodes, term code and the operator objects of one compiled spec (see the module doc)."""

    def __init__(self, compiled, semantics: Semantics, params: Mapping[str, float],
                 functions: Mapping[str, Callable], diags: Collector, realtime: bool = False):
        formula = compiled.formula
        self.compiled = compiled
        self.horizon_of = compiled.horizon_of
        self.sem = SemanticsCode(semantics, realtime)
        self.realtime = realtime
        self.params = dict(params)
        self.functions = dict(functions)
        self.diags = diags
        self.nodes: dict[ir.Node, StreamNode] = {}
        self.order: list[StreamNode] = []
        self.terms: dict[ir.Node, str] = {}
        self.term_lines: list[str] = []
        self.term_nodes: list[tuple[ir.Node, str]] = []   # (term, var) in evaluation order
        self.signals: list[str] = []
        self.signal_vars: dict[str, str] = {}
        self.predicates: list[str] = []
        self.nan_free: set[str] = set()   # predicate vars that cannot be NaN when every signal is finite
        self.ns: dict[str, Any] = {"INF": INF, "NAN": NAN, "_pow": power, "_sqrt": sqrt,
                                   "_fmin": fmin, "_fmax": fmax, "abs": abs, **self.sem.helpers}
        self.counter = 0
        self.sources: dict = {}   # (dt, recorded vars) -> the generated program (stlc.online.codegen)
        self.check(formula)
        self.delay_names: dict[tuple[int, int], str] = {}   # (child index, delay) -> name of its ring
        if not diags:
            self.top = self.build()
            for n in self.order:
                if n.kind in ("pred", "const"):
                    continue
                for c in n.children:
                    d = n.in_latency - c.latency
                    if d and (c.index, d) not in self.delay_names:
                        self.delay_names[(c.index, d)] = f"_dl{len(self.delay_names)}"

    def renew(self) -> "Compiler":
        """A copy with fresh operator state: the same terms, nodes and code, new op objects (the
        only state a monitor changes), so a second monitor of a spec is built without compiling."""
        new = copy.copy(self)
        order: list[StreamNode] = []
        for n in self.order:
            m = StreamNode(n.formula, n.kind, n.var, n.latency, n.in_latency,
                           [order[c.index] for c in n.children], n.make() if n.make else None)
            m.index, m.make = n.index, n.make
            order.append(m)
        new.order = order
        new.nodes = {f: order[n.index] for f, n in self.nodes.items()}
        new.top = order[self.top.index]
        return new

    def latency(self, f: ir.Formula) -> int:
        """The compiled spec's horizon of ``f``: its value at ``k`` is final with sample ``k + latency``."""
        return int(self.horizon_of[f])

    # ---- what the online monitor cannot do, all reported at once
    def check(self, formula: ir.Formula) -> None:
        seen = set()

        def walk(node):
            if id(node) in seen:
                return
            seen.add(id(node))
            if isinstance(node, ir.Temporal) and node.future and node.interval.hi is None:
                self.diags.error("E601", *unbounded_message(node))
            if isinstance(node, ir.Until) and not self.sem.exact and node.interval is not None:
                if node.interval.hi is not None:
                    self.diags.error(
                        "E603", f"'until' cannot be monitored online under {self.sem.semantics} yet: the "
                                "online monitor streams only the standard until", node.span,
                        "use the standard semantics online, a 'since' (past) instead, or check offline")
            for c in node.children():
                if isinstance(c, ir.Formula):
                    walk(c)

        walk(formula)

    def fresh(self, prefix: str) -> str:
        self.counter += 1
        return f"{prefix}{self.counter}"

    # ---- terms: straight-line source, one local per distinct sub-term
    def term(self, node: ir.Node) -> str:
        if node in self.terms:
            return self.terms[node]
        if isinstance(node, ir.Const):
            code = literal(node.value)
            self.terms[node] = code
            return code
        if isinstance(node, ir.ParamRef):
            code = literal(self.params[node.name])
            self.terms[node] = code
            return code
        if isinstance(node, ir.SignalRef):
            if node.name not in self.signal_vars:
                var = f"s{len(self.signals)}"
                self.signals.append(node.name)
                self.signal_vars[node.name] = var
            self.terms[node] = self.signal_vars[node.name]
            return self.terms[node]
        var = self.fresh("t")
        if isinstance(node, ir.Neg):
            expr = f"-{self.term(node.arg)}"
        elif isinstance(node, ir.BinOp):
            x, y = self.term(node.lhs), self.term(node.rhs)
            if node.op == "/":
                if is_literal(y) and float(eval(y, dict(self.ns))) != 0:
                    expr = f"{x} / {y}"
                else:
                    expr = f"{x} / {y} if {y} else NAN"  # undefined, as offline: E402
            else:
                expr = f"{x} {node.op} {y}"
        elif isinstance(node, ir.Pow):
            x = self.term(node.base)
            k = node.exponent
            expr = "1.0" if k == 0 else (x if k == 1 else (f"{x} * {x}" if k == 2 else f"_pow({x}, {k})"))
        elif isinstance(node, ir.Call):
            args = [self.term(a) for a in node.args]
            if node.func == "abs":
                expr = f"abs({args[0]})"
            elif node.func == "sqrt":
                expr = f"_sqrt({args[0]})"
            elif node.func in ("min", "max"):
                fn = "_fmin" if node.func == "min" else "_fmax"
                expr = args[0]
                for a in args[1:]:
                    expr = f"{fn}({expr}, {a})"
            else:
                fn = self.functions.get(node.func)
                if fn is None:
                    self.diags.error("E232", f"extern '{node.func}' has no implementation for the online monitor",
                                     node.span, f"register one on floats: doc.register('{node.func}', fn, "
                                                f"backend='online') (a numpy one is used if it takes floats)")
                    fn = _missing
                name = f"_ext_{node.func}"
                self.ns[name] = _float_result(fn)
                expr = f"{name}({', '.join(args)})"
        else:  # pragma: no cover - every core term class is handled
            raise TypeError(f"no online rule for {type(node).__name__}")
        kids = [self.terms[c] for c in node.children() if c in self.terms]
        if not isinstance(node, ir.Call) or node.func in BUILTIN_CALLS:
            if all(is_literal(c) for c in kids):
                # A sub-term of numbers and params: fold it now (the same float operations as per sample).
                code = literal(eval(expr, dict(self.ns)))
                self.terms[node] = code
                return code
        self.term_lines.append(f"{var} = {expr}")
        self.term_nodes.append((node, var))
        self.terms[node] = var
        return var

    # ---- formulas: one StreamNode per node of the compiled graph, children first
    def build(self) -> StreamNode:
        """A :class:`StreamNode` for every formula node of ``compiled.nodes`` (post-order, so each
        node's children exist when it is built; shared nodes once); returns the top one."""
        for f in self.compiled.nodes:
            if isinstance(f, ir.Formula):
                self.node(f)
        return self.nodes[self.compiled.formula]

    def node(self, f: ir.Formula) -> StreamNode:
        sem = self.sem
        lat = self.latency(f)
        if isinstance(f, ir.Predicate):
            var = self.term(f.term)
            if not var.isidentifier():  # a constant predicate: give it a local
                v = self.fresh("t")
                self.term_lines.append(f"{v} = {var}")
                var = v
            self.predicates.append(var)
            if nan_free(f.term):
                self.nan_free.add(var)
            n = StreamNode(f, "pred", var, 0, 0, [])
        elif isinstance(f, ir.BoolConst):
            var = self.fresh("t")
            self.term_lines.append(f"{var} = {'INF' if f.value else '(-INF)'}")
            self.nan_free.add(var)
            n = StreamNode(f, "const", var, 0, 0, [])
        elif isinstance(f, (ir.Not, ir.And, ir.Or, ir.Iff)):
            kids = [self.nodes[c] for c in f.children() if isinstance(c, ir.Formula)]
            kind = {ir.Not: "not", ir.And: "and", ir.Or: "or", ir.Iff: "iff"}[type(f)]
            n = StreamNode(f, kind, self.fresh("v"), lat, lat, kids)
        elif isinstance(f, ir.Temporal):
            iv = f.interval
            lo, hi = int(iv.lo), (None if iv.hi is None else int(iv.hi))
            if isinstance(f, (ir.Until, ir.Since)):
                kids = [self.nodes[f.lhs], self.nodes[f.rhs]]
            else:
                kids = [self.nodes[f.arg]]
            lin = max(c.latency for c in kids)
            if sem.exact and not self.realtime and hi is not None\
                    and isinstance(f, (ir.Always, ir.Eventually, ir.Historically, ir.Once)):
                make = partial(_inline_window, lo, hi, isinstance(f, (ir.Always, ir.Historically)), f.future, lin)
            elif isinstance(f, (ir.Always, ir.Eventually)):
                make = partial(sem.future_window, lo, hi, isinstance(f, ir.Always))
            elif isinstance(f, (ir.Historically, ir.Once)):
                make = partial(sem.past_window, lo, hi, isinstance(f, ir.Historically))
            elif isinstance(f, ir.Until):
                make = partial(until_op, lo, hi, self.realtime)
            else:
                make = partial(since_op, lo, hi, sem)
            op = make()
            if lin + op.delay != lat:  # pragma: no cover - the operators' delays are the horizon's rule
                raise RuntimeError(f"online delay {lin + op.delay} of {type(f).__name__} differs from its "
                                   f"horizon {lat}")
            n = StreamNode(f, "temporal", self.fresh("v"), lat, lin, kids, op)
            n.make = make
        else:  # pragma: no cover
            raise TypeError(f"no online rule for {type(f).__name__}")
        n.index = len(self.order)
        self.nodes[f] = n
        self.order.append(n)
        return n


def compiler_for(compiled, semantics: Semantics, params: Mapping[str, float],
                 functions: Mapping[str, Callable], diags: Collector, realtime: bool = False) -> Compiler:
    """The :class:`Compiler` of a spec (and semantics, param values, extern implementations,
    realtime), built once and kept on ``compiled`` (measured: 0.3 ms of a ~0.4 ms construction for f1
    of bench/online.py). It is shared: its operators are never fed, a monitor runs on its own
    :meth:`~Compiler.renew`. A compile that reported errors is not kept."""
    try:
        key = (semantics, tuple(sorted(params.items())), tuple(sorted(functions.items())), bool(realtime))
        hash(key)
    except TypeError:   # an unhashable extern implementation: build every time
        key = None
    kept = compiled._online.get(key) if key is not None else None
    if kept is not None:
        return kept
    comp = Compiler(compiled, semantics, params, functions, diags, realtime)
    if key is not None and not diags:
        kept = compiled._online
        if len(kept) >= _KEPT:   # bounded: e.g. a param swept over many values, a fresh lambda per call
            kept.pop(next(iter(kept)))
        kept[key] = comp
    return comp


_KEPT = 16   # compiles kept per compiled spec (the oldest goes first)


def _inline_window(lo: int, hi: int, is_min: bool, future: bool, lin: int) -> InlineWindow:
    op = InlineWindow(lo, hi, is_min, future)
    op.lin = lin
    return op


def nan_free(term: ir.Node) -> bool:
    """Whether ``term`` is certainly not NaN when every signal is finite: sums and differences where
    at most one side can overflow to an infinity (``inf - inf`` is the only NaN of ``+``/``-``), and
    negation and ``abs`` of those. Conservative: anything else (products, divisions, roots, externs)
    keeps its per-sample NaN check."""
    return _nan_class(term) is not None


def _nan_class(t: ir.Node):
    """``"finite"`` (finite for finite signals), ``"inf"`` (maybe infinite, never NaN) or ``None``."""
    if isinstance(t, ir.SignalRef):
        return "finite"
    if isinstance(t, (ir.Const, ir.ParamRef)):
        return "finite" if isinstance(t, ir.ParamRef) or math.isfinite(float(t.value)) else "inf"
    if isinstance(t, ir.Neg) or (isinstance(t, ir.Call) and t.func == "abs"):
        return _nan_class(t.children()[0])
    if isinstance(t, ir.BinOp) and t.op in "+-":
        a, b = _nan_class(t.lhs), _nan_class(t.rhs)
        if a is None or b is None or (a == "inf" and b == "inf"):
            return None
        return "inf"
    return None


def _missing(*args):  # pragma: no cover - only reached after a reported E232
    raise RuntimeError("extern without implementation")


def _float_result(fn):
    def call(*args):
        return float(fn(*args))
    return call


def unbounded_message(node: ir.Temporal) -> tuple[str, ir.Span, str]:
    kw = node.keyword
    dual = {"always": "historically", "eventually": "once", "until": "since"}[kw]
    example = {"always": "always[0, 5] (...)", "eventually": "eventually[0, 5] (...)",
               "until": "f until[0, 5] g"}[kw]
    message = (f"'{kw}' without an upper bound cannot be monitored online: its value at time t depends on the "
               f"whole future of the trace, so it would never become final before the trace ends")
    help = (f"give it a bounded interval (e.g. {example}: final 5 s later), or look back with the past dual "
            f"'{dual}' (final at once), or check the recorded trace offline with 'stlc check' without --online")
    return message, node.span, help
