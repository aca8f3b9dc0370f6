"""The online monitor's compiler: the discretised formula to straight-line Python over its operators."""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping

from .. import ir
from ..diagnostics import Collector
from ..semantics import Semantics
from .semantics_code import SemanticsCode
from .terms import fmax, fmin, is_literal, literal, power, sqrt
from .until import since_op, until_op
from .windows import InlineWedge

INF = math.inf
NAN = math.nan


class StreamNode:
    """One sub-formula of the monitored formula."""

    __slots__ = ("formula", "kind", "var", "latency", "in_latency", "children", "op", "index")

    def __init__(self, formula, kind, var, latency, in_latency, children, op=None):
        self.formula = formula
        self.kind = kind              # 'pred', 'const', 'not', 'and', 'or', 'iff', 'temporal'
        self.var = var
        self.latency = latency        # value for sample k is final at update k + latency
        self.in_latency = in_latency  # latency of the aligned inputs
        self.children = children
        self.op = op
        self.index = 0


class Compiler:
    def __init__(self, formula: ir.Formula, semantics: Semantics, params: Mapping[str, float],
                 functions: Mapping[str, Callable], diags: Collector, realtime: bool = False):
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
        self.ns: dict[str, Any] = {"INF": INF, "NAN": NAN, "_pow": power, "_sqrt": sqrt,
                                   "_fmin": fmin, "_fmax": fmax, "abs": abs, **self.sem.helpers}
        self.counter = 0
        self.check(formula)
        self.delay_names: dict[tuple[int, int], str] = {}   # (child index, delay) -> name of its deque
        if not diags:
            self.top = self.node(formula)
            for n in self.order:
                if n.kind in ("pred", "const"):
                    continue
                for c in n.children:
                    d = n.in_latency - c.latency
                    if d and (c.index, d) not in self.delay_names:
                        self.delay_names[(c.index, d)] = f"_dl{len(self.delay_names)}"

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
        if not isinstance(node, ir.Call) or node.func in ("abs", "sqrt", "min", "max"):
            if all(is_literal(c) for c in kids):
                # A sub-term of numbers and params: fold it now (the same float operations as per sample).
                code = literal(eval(expr, dict(self.ns)))
                self.terms[node] = code
                return code
        self.term_lines.append(f"{var} = {expr}")
        self.term_nodes.append((node, var))
        self.terms[node] = var
        return var

    # ---- formulas: one _Node each (shared sub-formulas once)
    def node(self, f: ir.Formula) -> StreamNode:
        if f in self.nodes:
            return self.nodes[f]
        sem = self.sem
        if isinstance(f, ir.Predicate):
            var = self.term(f.term)
            if not var.isidentifier():  # a constant predicate: give it a local
                v = self.fresh("t")
                self.term_lines.append(f"{v} = {var}")
                var = v
            self.predicates.append(var)
            n = StreamNode(f, "pred", var, 0, 0, [])
        elif isinstance(f, ir.BoolConst):
            var = self.fresh("t")
            self.term_lines.append(f"{var} = {'INF' if f.value else '(-INF)'}")
            n = StreamNode(f, "const", var, 0, 0, [])
        elif isinstance(f, (ir.Not, ir.And, ir.Or, ir.Iff)):
            kids = [self.node(c) for c in f.children() if isinstance(c, ir.Formula)]
            lat = max(c.latency for c in kids)
            kind = {ir.Not: "not", ir.And: "and", ir.Or: "or", ir.Iff: "iff"}[type(f)]
            n = StreamNode(f, kind, self.fresh("v"), lat, lat, kids)
        elif isinstance(f, ir.Temporal):
            iv = f.interval
            lo, hi = int(iv.lo), (None if iv.hi is None else int(iv.hi))
            if isinstance(f, (ir.Until, ir.Since)):
                kids = [self.node(f.lhs), self.node(f.rhs)]
            else:
                kids = [self.node(f.arg)]
            lin = max(c.latency for c in kids)
            if sem.exact and not self.realtime and hi is not None\
                    and isinstance(f, (ir.Always, ir.Eventually, ir.Historically, ir.Once)):
                op = InlineWedge(lo, hi, isinstance(f, (ir.Always, ir.Historically)), f.future)
                op.lin = lin
            elif isinstance(f, (ir.Always, ir.Eventually)):
                op = sem.future_window(lo, hi, isinstance(f, ir.Always))
            elif isinstance(f, (ir.Historically, ir.Once)):
                op = sem.past_window(lo, hi, isinstance(f, ir.Historically))
            elif isinstance(f, ir.Until):
                op = until_op(lo, hi, self.realtime)
            else:
                op = since_op(lo, hi, sem)
            n = StreamNode(f, "temporal", self.fresh("v"), lin + op.delay, lin, kids, op)
        else:  # pragma: no cover
            raise TypeError(f"no online rule for {type(f).__name__}")
        n.index = len(self.order)
        self.nodes[f] = n
        self.order.append(n)
        return n

    # ---- the per-sample function
    def body(self, warm: bool) -> list[str]:
        """Lines computing every sub-formula of this sample from the signal locals ``s0, s1, ...``;
        ``warm`` adds the guards of the first samples (``j`` is the sample's index)."""
        lines = list(self.term_lines)
        if self.predicates:
            total = " + ".join(self.predicates)
            lines.append(f"_c = {total}")
            values = "".join(self.signal_vars[x] + ", " for x in self.signals)
            lines.append(f"if _c != _c: _nan_found(j, ({values}))")
        emitted: set = set()

        def aligned(child: StreamNode, target_latency: int, out: list) -> str:
            d = target_latency - child.latency
            if d == 0:
                return child.var
            key = (child.index, d)
            name = self.delay_names[key]
            var = f"{child.var}_d{d}"
            if key not in emitted:
                emitted.add(key)
                if warm:
                    out.append(f"if j >= {child.latency}: {name}.append({child.var})")
                    out.append(f"if j >= {target_latency}: {var} = {name}.popleft()")
                else:
                    out.append(f"{name}.append({child.var})")
                    out.append(f"{var} = {name}.popleft()")
            return var

        for n in self.order:
            if n.kind in ("pred", "const"):
                continue
            body: list[str] = []
            pre: list[str] = []
            args = [aligned(c, n.in_latency, pre) for c in n.children]
            if n.kind == "not":
                body.append(f"{n.var} = -{args[0]}")
            elif n.kind == "and":
                body += self.sem.fold(n.var, args, "min")
            elif n.kind == "or":
                body += self.sem.fold(n.var, args, "max")
            elif n.kind == "iff":
                body += self.sem.iff_code(n.var, args[0], args[1])
            else:
                if isinstance(n.op, InlineWedge):
                    arg = args[0]
                    if not arg.isidentifier():
                        body.append(f"_x{n.index} = {arg}")
                        arg = f"_x{n.index}"
                    body += n.op.lines(f"_w{n.index}", arg, n.var)
                else:
                    body.append(f"{n.var} = _push{n.index}({', '.join(args)})")
            lines += pre
            if warm and n.in_latency > 0:
                lines.append(f"if j >= {n.in_latency}:")
                lines += ["    " + b for b in body]
            else:
                lines += body
        return lines

    def program(self) -> str:
        """Source of ``_factory()``, which returns the monitor's closures sharing one state:
        ``update(t, vals)``, ``step(vals)``, ``run(columns)`` (a whole trace), ``state()``, ``close()``."""
        sv = [self.signal_vars[s] for s in self.signals]
        loads = [f"{v} = vals[{s!r}]" for s, v in zip(self.signals, sv)]
        if sv:
            loads += [f"_c = {' + '.join(sv)}", "if _c - _c != 0.0: _bad_input(vals, j)"]
        top, lat = self.top.var, self.top.latency
        steady, warm = self.body(False), self.body(True)

        def block(lines, depth):
            return ["    " * depth + ln for ln in [*lines, "pass"]]

        out = ["def _factory():",
               "    j = 0", "    t0 = 0.0", "    t_prev = None", "    closed = False",
               "    def update(t, vals):",
               "        nonlocal j, t0, t_prev",
               "        if closed: _closed()",
               "        prev = t_prev",
               "        if t is not None:",
               "            if prev is not None:",
               "                _e = t - t0 - j * DT",
               "                if _e > OFF_GRID or _e < -OFF_GRID: _time_error(t, prev, j)",
               "            else:",
               "                t0 = t - j * DT",
               "            t_prev = t",
               "        try:",
               *block(loads, 3),
               *(block(steady, 3) if lat == 0 else [
                   f"            if j >= {lat}:",
                   *block(steady, 4),
                   "            else:",
                   *block(warm, 4),
                   "                j += 1",
                   "                return []"]),
               "        except KeyError as exc:",
               "            t_prev = prev",
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               "            t_prev = prev",
               "            _bad_input(vals, j)",
               "            raise",
               "        except BaseException:",
               "            t_prev = prev",
               "            raise",
               f"        k = j - {lat}",
               "        j += 1",
               f"        return [(t0 + k * DT, {top})]",
               "    def step(vals):",
               "        nonlocal j",
               "        if closed: _closed()",
               "        try:",
               *block(loads, 3),
               *(block(steady, 3) if lat == 0 else [
                   f"            if j >= {lat}:",
                   *block(steady, 4),
                   "            else:",
                   *block(warm, 4),
                   "                j += 1",
                   "                return None"]),
               "        except KeyError as exc:",
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               "            _bad_input(vals, j)",
               "            raise",
               "        j += 1",
               f"        return {top}",
               "    def run(columns, out):",
               "        nonlocal j",
               "        append = out.append",
               f"        for {', '.join(sv) + ',' if sv else '_'} in {'zip(*columns)' if sv else 'columns[0]'}:",
               f"            if j >= {lat}:",
               *block(steady, 4),
               f"                append({top})",
               "            else:",
               *block(warm, 4),
               "            j += 1",
               "    def state():",
               "        return j, t0, t_prev, closed",
               "    def close():",
               "        nonlocal closed",
               "        closed = True",
               "    return update, step, run, state, close",
               ""]
        return "\n".join(out)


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
