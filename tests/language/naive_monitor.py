"""An independent, deliberately naive STL monitor and a formula generator, for differential tests.

Formulas here are plain tuples (not stlc.ir), so nothing of stlc's parser, passes or lowering is
reused: a formula is rendered to stlc's surface syntax (:func:`to_stlc`) and to rtamt's
(:func:`to_rtamt`), and evaluated here straight from the definitions in stlc/semantics.py's docstring,
by loops over every window (O(n * w), O(n * w^2) for until/since).

Terms::      ("sig", name) ("const", c) ("add"|"sub"|"mul", a, b) ("divc", a, c) ("neg", a)
             ("abs", a) ("sqrtabs", a) ("pow", a, k) ("min"|"max", a, b)
Formulas::   ("cmp", op, lhs, rhs) ("true",) ("false",) ("not", f) ("and"|"or"|"implies"|"iff", f, g)
             ("always"|"eventually"|"historically"|"once", lo, hi, f)
             ("until"|"since", lo, hi, f, g)          # lo, hi in samples; hi None = unbounded
"""

from __future__ import annotations

import math
from typing import Mapping, Optional, Sequence

INF = math.inf
SIGNALS = ("x", "y", "z")
UNARY = ("always", "eventually", "historically", "once")
BINARY = ("until", "since")


# --------------------------------------------------------------------------- aggregations


class StandardAgg:
    name = "standard"

    @staticmethod
    def conj(values: Sequence[float]) -> float:
        return min(values) if values else INF

    @staticmethod
    def disj(values: Sequence[float]) -> float:
        return max(values) if values else -INF

    @staticmethod
    def iff(a: float, b: float) -> float:
        if a == b:  # includes the same infinity on both sides (rtamt/stlc convention: 0)
            return 0.0
        return -abs(a - b)


class LogSumExpAgg:
    """Flat log-sum-exp: ``max_k(xs) = 1/k log sum exp(k x)``, ``min_k(xs) = -max_k(-xs)``."""

    name = "logsumexp"

    def __init__(self, k: float):
        self.k = float(k)

    def disj(self, values: Sequence[float]) -> float:
        if not values:
            return -INF
        scaled = [self.k * v for v in values]
        m = max(scaled)
        if math.isinf(m):
            return m / self.k
        return (m + math.log(sum(math.exp(s - m) for s in scaled))) / self.k

    def conj(self, values: Sequence[float]) -> float:
        return -self.disj([-v for v in values])

    def iff(self, a: float, b: float) -> float:
        d = 0.0 if a == b else a - b   # the same infinity on both sides: difference 0 (semantics.py)
        return -self.disj([d, -d])


# --------------------------------------------------------------------------- evaluation


def term_value(t, sig: Mapping[str, Sequence[float]], k: int) -> float:
    op = t[0]
    if op == "sig":
        return float(sig[t[1]][k])
    if op == "const":
        return float(t[1])
    if op in ("add", "sub", "mul", "min", "max"):
        a, b = term_value(t[1], sig, k), term_value(t[2], sig, k)
        return {"add": a + b, "sub": a - b, "mul": a * b, "min": min(a, b), "max": max(a, b)}[op]
    if op == "divc":
        return term_value(t[1], sig, k) / t[2]
    if op == "neg":
        return -term_value(t[1], sig, k)
    if op == "abs":
        return abs(term_value(t[1], sig, k))
    if op == "sqrtabs":
        return math.sqrt(abs(term_value(t[1], sig, k)))
    if op == "pow":
        return term_value(t[1], sig, k) ** t[2]
    raise ValueError(op)


def evaluate(f, sig: Mapping[str, Sequence[float]], n: int, agg=StandardAgg) -> list[float]:
    """Robustness of ``f`` at every sample ``0 .. n-1``."""
    op = f[0]
    if op == "cmp":
        _, rel, lhs, rhs = f
        out = []
        for k in range(n):
            a, b = term_value(lhs, sig, k), term_value(rhs, sig, k)
            out.append(a - b if rel in (">", ">=") else b - a)
        return out
    if op == "true":
        return [INF] * n
    if op == "false":
        return [-INF] * n
    if op == "not":
        return [-v for v in evaluate(f[1], sig, n, agg)]
    if op in ("and", "or", "implies", "iff"):
        a, b = evaluate(f[1], sig, n, agg), evaluate(f[2], sig, n, agg)
        if op == "and":
            return [agg.conj([p, q]) for p, q in zip(a, b)]
        if op == "or":
            return [agg.disj([p, q]) for p, q in zip(a, b)]
        if op == "implies":
            return [agg.disj([-p, q]) for p, q in zip(a, b)]
        return [agg.iff(p, q) for p, q in zip(a, b)]
    if op in UNARY:
        _, lo, hi, g = f
        x = evaluate(g, sig, n, agg)
        reduce = agg.conj if op in ("always", "historically") else agg.disj
        out = []
        for k in range(n):
            if op in ("always", "eventually"):
                window = range(k + lo, n if hi is None else min(n, k + hi + 1))
            else:
                window = range(0 if hi is None else max(0, k - hi), k - lo + 1)
            out.append(reduce([x[j] for j in window if 0 <= j < n]))
        return out
    if op in BINARY:
        _, lo, hi, g, h = f
        a, b = evaluate(g, sig, n, agg), evaluate(h, sig, n, agg)
        if isinstance(agg, LogSumExpAgg):
            return _smooth_until(op, lo, hi, a, b, n, agg)
        out = []
        for k in range(n):
            terms = []
            if op == "until":
                for kp in range(k + lo, n if hi is None else min(n, k + hi + 1)):
                    terms.append(agg.conj([b[kp]] + [a[j] for j in range(k, kp)]))
            else:
                for kp in range(0 if hi is None else max(0, k - hi), k - lo + 1):
                    terms.append(agg.conj([b[kp]] + [a[j] for j in range(kp + 1, k + 1)]))
            out.append(agg.disj(terms))
        return out
    raise ValueError(op)


def _smooth_until(op, lo, hi, f, g, n, agg) -> list[float]:
    """Smooth until/since as stlc defines it (``Semantics.until``), written as plain loops: with
    ``h_j(u) = disj(g_j, conj(f_j, u))``, ``core(k) = h_k(h_{k+1}(... h_{k+hi-lo}(-inf)))`` (to the
    trace's end when unbounded), then ``conj(conj f over [k, k+lo-1], core(k+lo))`` (mirrored in time
    for since). Every window is composed afresh: O(n * w)."""
    if op == "since":  # mirror time
        return _smooth_until("until", lo, hi, f[::-1], g[::-1], n, agg)[::-1]
    core = []
    for k in range(n):
        last = n - 1 if hi is None else min(n - 1, k + hi - lo)
        u = -INF
        for j in range(last, k - 1, -1):
            u = agg.disj([g[j], agg.conj([f[j], u])])
        core.append(u)
    if lo == 0:
        return core
    out = []
    for k in range(n):
        held = agg.conj([f[j] for j in range(k, min(n, k + lo))])
        shifted = core[k + lo] if k + lo < n else -INF
        out.append(agg.conj([held, shifted]))
    return out


# --------------------------------------------------------------------------- rendering


def _num(c: float) -> str:
    c = float(c)
    return str(int(c)) if c.is_integer() else repr(c)


def term_to_stlc(t) -> str:
    op = t[0]
    if op == "sig":
        return t[1]
    if op == "const":
        return _num(t[1]) if t[1] >= 0 else f"(-{_num(-t[1])})"
    if op in ("add", "sub", "mul"):
        sym = {"add": "+", "sub": "-", "mul": "*"}[op]
        return f"({term_to_stlc(t[1])} {sym} {term_to_stlc(t[2])})"
    if op == "divc":
        return f"({term_to_stlc(t[1])} / {_num(t[2])})"
    if op == "neg":
        return f"(-{term_to_stlc(t[1])})"
    if op == "abs":
        return f"abs({term_to_stlc(t[1])})"
    if op == "sqrtabs":
        return f"sqrt(abs({term_to_stlc(t[1])}))"
    if op == "pow":
        return f"({term_to_stlc(t[1])} ^ {t[2]})"
    if op in ("min", "max"):
        return f"{op}({term_to_stlc(t[1])}, {term_to_stlc(t[2])})"
    raise ValueError(op)


def _bounds(lo: int, hi: Optional[int], dt: float) -> str:
    def sec(v):
        return _num(round(v * dt, 10))

    return f"[{sec(lo)}, {'inf' if hi is None else sec(hi)}]"


def to_stlc(f, dt: float = 1.0) -> str:
    op = f[0]
    if op == "cmp":
        return f"({term_to_stlc(f[2])} {f[1]} {term_to_stlc(f[3])})"
    if op in ("true", "false"):
        return op
    if op == "not":
        return f"(not {to_stlc(f[1], dt)})"
    if op in ("and", "or", "implies", "iff"):
        return f"({to_stlc(f[1], dt)} {op} {to_stlc(f[2], dt)})"
    if op in UNARY:
        return f"({op}{_bounds(f[1], f[2], dt)} {to_stlc(f[3], dt)})"
    if op in BINARY:
        return f"({to_stlc(f[3], dt)} {op}{_bounds(f[1], f[2], dt)} {to_stlc(f[4], dt)})"
    raise ValueError(op)


def term_to_rtamt(t) -> str:
    op = t[0]
    if op == "sig":
        return t[1]
    if op == "const":
        return _num(t[1])
    if op in ("add", "sub", "mul"):
        sym = {"add": "+", "sub": "-", "mul": "*"}[op]
        return f"({term_to_rtamt(t[1])} {sym} {term_to_rtamt(t[2])})"
    if op == "abs":
        return f"abs({term_to_rtamt(t[1])})"
    raise ValueError(f"no rtamt rendering for {op}")


def to_rtamt(f) -> str:
    op = f[0]
    if op == "cmp":
        return f"({term_to_rtamt(f[2])} {f[1]} {_num(f[3][1])})"
    if op == "not":
        return f"(not {to_rtamt(f[1])})"
    if op in ("and", "or", "iff"):
        return f"({to_rtamt(f[1])} {op} {to_rtamt(f[2])})"
    if op == "implies":
        return f"({to_rtamt(f[1])} -> {to_rtamt(f[2])})"
    if op in UNARY:
        lo, hi = f[1], f[2]
        iv = "" if (hi is None and lo == 0) else (f"[{lo},{hi}]" if hi is not None else None)
        if iv is None:
            raise ValueError("rtamt has no [a, inf) interval")
        return f"({op}{iv}({to_rtamt(f[3])}))"
    if op in BINARY:
        lo, hi = f[1], f[2]
        if hi is None and lo > 0:
            raise ValueError("rtamt has no [a, inf) interval")
        iv = "" if hi is None else f"[{lo},{hi}]"
        return f"(({to_rtamt(f[3])}) {op}{iv} ({to_rtamt(f[4])}))"
    raise ValueError(op)


# --------------------------------------------------------------------------- hypothesis strategies


def strategies():
    """Hypothesis strategies (imported lazily so this module stays importable without hypothesis)."""
    from hypothesis import strategies as st

    small = st.sampled_from([-2.0, -1.0, -0.5, 0.0, 0.5, 1.0, 1.5, 2.0])

    def terms(rtamt: bool):
        leaves = st.one_of(st.sampled_from(SIGNALS).map(lambda s: ("sig", s)),
                           st.sampled_from([0.0, 0.5, 1.0, 2.0]).map(lambda c: ("const", c)))

        def extend(inner):
            options = [st.tuples(st.sampled_from(["add", "sub", "mul"]), inner, inner),
                       st.tuples(st.just("abs"), inner)]
            if not rtamt:
                options += [st.tuples(st.just("neg"), inner), st.tuples(st.just("sqrtabs"), inner),
                            st.tuples(st.just("divc"), inner, st.sampled_from([2.0, -4.0, 0.5])),
                            st.tuples(st.just("pow"), inner, st.sampled_from([2, 3])),
                            st.tuples(st.sampled_from(["min", "max"]), inner, inner)]
            return st.one_of(*options)

        return st.recursive(leaves, extend, max_leaves=3)

    def bounds(allow_lo_unbounded: bool):
        lo = st.integers(0, 3)

        @st.composite
        def make(draw):
            a = draw(lo)
            if draw(st.integers(0, 3)) == 0:
                if a > 0 and not allow_lo_unbounded:
                    a = 0
                return a, None
            return a, a + draw(st.integers(0, 4))

        return make()

    def formulas(rtamt: bool = False, max_leaves: int = 6):
        atoms = st.builds(lambda op, t, c: ("cmp", op, t, ("const", c)),
                          st.sampled_from(["<", "<=", ">", ">="]), terms(rtamt), small)
        if not rtamt:
            atoms = st.one_of(atoms, atoms, atoms, st.sampled_from([("true",), ("false",)]))

        def extend(inner):
            unary = st.builds(lambda op, b, f: (op, b[0], b[1], f), st.sampled_from(UNARY),
                              bounds(allow_lo_unbounded=not rtamt), inner)
            binary = st.builds(lambda op, b, f, g: (op, b[0], b[1], f, g), st.sampled_from(BINARY),
                               bounds(allow_lo_unbounded=not rtamt), inner, inner)
            boolean = st.builds(lambda op, f, g: (op, f, g),
                                st.sampled_from(["and", "or", "implies", "iff"]), inner, inner)
            return st.one_of(st.builds(lambda f: ("not", f), inner), boolean, unary, binary)

        return st.recursive(atoms, extend, max_leaves=max_leaves)

    def traces(min_n: int = 1, max_n: int = 12):
        @st.composite
        def make(draw):
            n = draw(st.integers(min_n, max_n))
            values = st.sampled_from([-3.0, -2.0, -1.5, -1.0, -0.5, 0.0, 0.25, 0.5, 1.0, 2.0, 3.0])
            return {s: draw(st.lists(values, min_size=n, max_size=n)) for s in SIGNALS}

        return make()

    return terms, formulas, traces


def assert_close(actual, expected, tol: float = 1e-9, context: str = "") -> None:
    """Sample-by-sample equality: infinities exactly, finite values to ``tol`` (absolute+relative)."""
    actual = [float(v) for v in actual]
    expected = [float(v) for v in expected]
    assert len(actual) == len(expected), f"{context}: length {len(actual)} != {len(expected)}"
    for k, (a, e) in enumerate(zip(actual, expected)):
        if math.isnan(e) or math.isnan(a) or math.isinf(e) or math.isinf(a):
            ok = (a == e) or (math.isnan(a) and math.isnan(e))
        else:
            ok = abs(a - e) <= tol * max(1.0, abs(e))
        assert ok, f"{context}: sample {k}: got {a!r}, expected {e!r}\n  got      {actual}\n  expected {expected}"
