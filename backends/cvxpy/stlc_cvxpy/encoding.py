r"""Robustness of a discretised STL formula as linear (LP) or mixed-integer (MILP) constraints.

The encoding reuses the one lowering (:class:`stlc.lowering.Lowering`) with an :class:`ArrayOps` whose
"arrays" are *lazy robustness signals*: element ``k`` of a signal is encoded only when something asks
for it, and then once (the memo is on ``(node, time, bound)``). Terms stay cvxpy expressions of the
user's signals; an atom ``term >= 0`` must be affine in them.

Every value is a linear form over three kinds of columns -- auxiliary continuous variables, binaries,
and the entries of the atoms' cvxpy expressions -- with interval bounds. Each rule returns a value and
appends its auxiliary rows (cvxpy's ``canonicalize_tree``: ``(value, aux_constraints)``); at the end all
rows become two sparse cvxpy constraints ``G u + H z + K a + g <= 0`` and ``E z + e == 0``, so building
a problem costs a few cvxpy objects whatever its size.

Bounds (which one a position needs)
-----------------------------------
The value ``r`` that stands for ``m = max(f_1..f_m)`` (``or``, ``eventually``, ``until``...) or
``min(f_1..f_m)`` is encoded only as strongly as its position needs. From the root, ``bound="lower"``
(the default: ``rho <= robustness`` at every feasible point, with equality reachable, which is what
maximising ``rho`` or constraining ``rho >= r`` needs); ``not`` flips lower and upper; ``iff`` needs
its arguments exactly. Then

* ``r <= min(f_i)`` (lower, min) is the hypograph ``r <= f_i``: no binary;
* ``r <= max(f_i)`` (lower, max) needs a choice: binaries ``z_i`` with ``sum z_i = 1`` (one binary
  ``z, 1-z`` for two arguments) and ``r <= f_i + M_i (1 - z_i)``;
* upper bounds are the mirror image, and ``exact`` takes both sets of rows.

So the LP encoding is the same code with binaries forbidden: it accepts exactly the formulas whose
needed bounds are all hypographs/epigraphs (concave in the signals: ``and``, ``always``,
``historically``, ``not`` over ``or``...), plus any extremum of constants. Anything else raises E510
on the smallest sub-formula that would need a binary.

Big-M
-----
``M_i = hi(r) - lo(f_i)`` (max) or ``hi(f_i) - lo(r)`` (min), from interval arithmetic on the atoms with
the signals' bounds (option ``bounds``, or a cvxpy ``Variable``'s own ``bounds`` attribute). Where a
bound is unknown, ``M = big_m`` (default 1000, stlpy's default too): the encoding is then exact only
while every robustness value involved stays within ``big_m`` of the others. An argument that the bounds
show can never be the extremum is dropped.

Windows
-------
A window extremum at every sample is the van Herk / Gil-Werman decomposition done with variables: the
trace is cut into blocks of the window length ``L``; in-block suffix chains ``S_j = ext(x_j, S_{j+1})``
and prefix chains ``P_j = ext(P_{j-1}, x_j)`` are shared by all windows, and a window is
``ext(S_s, P_e)``: about three two-argument extrema per sample whatever ``L`` (stlpy: ``L`` binaries per
sample). A hypograph window (no binary needed) with ``L <= direct_max`` is encoded directly, ``L`` rows
and one variable. Unbounded windows are chains over the whole trace, ``until``/``since`` the recurrence
``U_k = max(g_k, min(f_k, U_{k+1}))`` with the window decomposition of :mod:`stlc.lowering`.
"""

from __future__ import annotations

import math
import sys
import time as _time
from dataclasses import dataclass
from typing import Any, Mapping, Optional, Sequence

import numpy as np

import cvxpy as cp
import scipy.sparse as sparse

from stlc import ir
from stlc.backend import unsupported_error
from stlc.diagnostics import BackendError, Diagnostic
from stlc.lowering import ArrayOps, Lowering
from stlc.printer import print_formula
from stlc.semantics import Standard

INF = math.inf
LOWER, UPPER, EXACT = 1, -1, 0
BOUNDS = {"lower": LOWER, "upper": UPPER, "exact": EXACT}
DEFAULT_BIG_M = 1000.0
LP_HELP = "use encoding='milp', or the casadi backend"

# Column keys: 3*i for auxiliary variable i, 3*j+1 for binary j, 3*a+2 for atom entry a.
_AUX, _BIN, _ATOM = 0, 1, 2


class Form:
    """``sum coef[c] * column_c + const``, known to lie in ``[lo, hi]``; ``constant`` when it depends
    on no decision variable (only on cvxpy Parameters)."""

    __slots__ = ("coef", "const", "lo", "hi", "constant")

    def __init__(self, coef: dict, const: float, lo: float, hi: float, constant: bool = False):
        self.coef, self.const, self.lo, self.hi, self.constant = coef, const, lo, hi, constant

    def __neg__(self) -> "Form":
        return Form({k: -v for k, v in self.coef.items()}, -self.const, -self.hi, -self.lo, self.constant)

    def minus(self, other: "Form") -> "Form":
        coef = dict(self.coef)
        for k, v in other.coef.items():
            coef[k] = coef.get(k, 0.0) - v
        return Form(coef, self.const - other.const, self.lo - other.hi, self.hi - other.lo,
                    self.constant and other.constant)


def _const_form(c: float) -> Form:
    return Form({}, float(c), float(c), float(c), True)


class NeedsBinary(Exception):
    """Internal: the LP encoding met an extremum that would need a binary."""

    def __init__(self, kind: str, bound: int):
        self.kind, self.bound = kind, bound


@dataclass
class Stats:
    """Sizes of the encoding (the user's signal variables and dynamics are not counted)."""

    variables: int = 0       # auxiliary continuous variables + binaries
    binaries: int = 0
    constraints: int = 0     # scalar rows: inequalities + equalities
    atoms: int = 0           # distinct atom entries (predicate values at a sample) used
    build_s: float = 0.0

    def as_dict(self) -> dict:
        return {"variables": self.variables, "binaries": self.binaries, "constraints": self.constraints,
                "atoms": self.atoms, "build_s": self.build_s}


class Model:
    """The columns and rows of one encoding."""

    def __init__(self, n: int, lp: bool, big_m: float, memo: bool = True):
        self.n, self.lp, self.big_m, self.memo = n, lp, float(big_m), memo
        self.n_aux = 0
        self.n_bin = 0
        self.atom_exprs: list = []
        self.atom_offsets: list[int] = []
        self.atom_size = 0
        self.atoms_used: set = set()
        self.rows: list[tuple[dict, float]] = []     # sum coef * col + const <= 0
        self.eqs: list[tuple[dict, float]] = []      # sum coef * col + const == 0

    # ---- columns
    def aux(self, lo: float, hi: float) -> Form:
        key = 3 * self.n_aux + _AUX
        self.n_aux += 1
        return Form({key: 1.0}, 0.0, lo, hi)

    def binary(self) -> int:
        key = 3 * self.n_bin + _BIN
        self.n_bin += 1
        return key

    def add_atom(self, expr) -> int:
        self.atom_exprs.append(expr)
        self.atom_offsets.append(self.atom_size)
        self.atom_size += int(np.prod(expr.shape)) if expr.shape else 1
        return len(self.atom_exprs) - 1

    def atom_key(self, atom: int, t: int) -> int:
        key = 3 * (self.atom_offsets[atom] + t) + _ATOM
        self.atoms_used.add(key)
        return key

    # ---- rows
    def leq(self, a: Form, b: Form, slack: Optional[dict] = None, slack_const: float = 0.0) -> None:
        """``a - b + slack <= 0``."""
        coef = dict(a.coef)
        for k, v in b.coef.items():
            coef[k] = coef.get(k, 0.0) - v
        if slack:
            for k, v in slack.items():
                coef[k] = coef.get(k, 0.0) + v
        coef = {k: v for k, v in coef.items() if v != 0.0}
        self.rows.append((coef, a.const - b.const + slack_const))

    # ---- the one rule that needs care: an extremum
    def extremum(self, kind: str, values: Sequence, bound: int):
        """``min`` or ``max`` of values (floats or forms), encoded as strongly as ``bound`` needs."""
        is_min = kind == "min"
        identity, absorbing = (INF, -INF) if is_min else (-INF, INF)
        consts = [v for v in values if not isinstance(v, Form)]
        forms, seen = [], set()
        for v in values:
            if isinstance(v, Form) and id(v) not in seen:
                seen.add(id(v))
                forms.append(v)
        if consts:
            c = min(consts) if is_min else max(consts)
            if c == absorbing or not forms:
                return float(c)
            if c != identity:
                forms.append(_const_form(c))
        if not forms:
            return identity
        # Drop the arguments that the bounds show never decide the result.
        if len(forms) > 1:
            if is_min:
                best = min(range(len(forms)), key=lambda i: forms[i].hi)
                cut = forms[best].hi
                forms = [f for i, f in enumerate(forms) if i == best or f.lo < cut]
            else:
                best = max(range(len(forms)), key=lambda i: forms[i].lo)
                cut = forms[best].lo
                forms = [f for i, f in enumerate(forms) if i == best or f.hi > cut]
        if len(forms) == 1:
            return forms[0] if forms[0].coef else forms[0].const
        free = (bound == LOWER) if is_min else (bound == UPPER)
        needs_choice = bound == EXACT or not free
        if needs_choice and self.lp:
            if all(f.constant for f in forms):
                return self._constant_extremum(kind, forms)
            raise NeedsBinary(kind, bound)
        lo = (min if is_min else max)(f.lo for f in forms)
        hi = (min if is_min else max)(f.hi for f in forms)
        r = self.aux(lo, hi)
        if bound == EXACT or free:
            for f in forms:   # r <= f_i (min) or f_i <= r (max)
                self.leq(r, f) if is_min else self.leq(f, r)
        if needs_choice:
            m = len(forms)
            if m == 2:
                z = self.binary()
                choices = [({z: 1.0}, 0.0), ({z: -1.0}, 1.0)]   # z_1 = z, z_2 = 1 - z: (coef, const)
            else:
                keys = [self.binary() for _ in forms]
                self.eqs.append(({k: 1.0 for k in keys}, -1.0))
                choices = [({k: 1.0}, 0.0) for k in keys]
            for f, (zc, z0) in zip(forms, choices):
                big = (f.hi - lo) if is_min else (hi - f.lo)
                if not math.isfinite(big):
                    big = self.big_m
                big = max(big, 0.0)
                # max: r - f + M (1 - z_i) ... written as r - f - M (1 - z_i) <= 0, i.e. + M z_i - M.
                slack = {k: big * v for k, v in zc.items()}
                slack_const = big * z0 - big
                if is_min:
                    self.leq(f, r, slack, slack_const)      # f - r - M (1 - z_i) <= 0
                else:
                    self.leq(r, f, slack, slack_const)      # r - f - M (1 - z_i) <= 0
        return r

    def _constant_extremum(self, kind, forms):
        """An extremum of Parameter-dependent values: a constant cvxpy expression, a new atom."""
        exprs = cp.hstack([self.form_expr(f) for f in forms])
        expr = cp.min(exprs) if kind == "min" else cp.max(exprs)
        atom = self.add_atom(cp.reshape(expr, (1,), order="F"))
        lo = (min if kind == "min" else max)(f.lo for f in forms)
        hi = (min if kind == "min" else max)(f.hi for f in forms)
        return Form({self.atom_key(atom, 0): 1.0}, 0.0, lo, hi, True)

    def form_expr(self, f: Form):
        out = f.const
        for k, v in f.coef.items():
            kind, index = k % 3, k // 3
            if kind != _ATOM:  # pragma: no cover - only atom-only forms reach here
                raise ValueError("form_expr needs an atom-only form")
            atom = max(i for i, off in enumerate(self.atom_offsets) if off <= index)
            e = self.atom_exprs[atom]
            out = out + v * (e[index - self.atom_offsets[atom]] if e.shape else e)
        return out

    # ---- assembly
    def assemble(self, forms: Sequence) -> tuple[Any, list, Any, Any]:
        """The cvxpy vector expression of ``forms``, the constraints, and the variables ``(u, z)``."""
        u = cp.Variable(self.n_aux, name="stl_aux") if self.n_aux else None
        z = cp.Variable(self.n_bin, boolean=True, name="stl_bin") if self.n_bin else None
        atoms = None
        if self.atom_exprs:
            parts = [e if len(e.shape) == 1 else cp.reshape(e, (max(1, e.size),), order="F")
                     for e in self.atom_exprs]
            atoms = parts[0] if len(parts) == 1 else cp.hstack(parts)
        sizes = {_AUX: self.n_aux, _BIN: self.n_bin, _ATOM: self.atom_size}
        columns = {_AUX: u, _BIN: z, _ATOM: atoms}

        def affine(rows):
            data = {k: ([], [], []) for k in (_AUX, _BIN, _ATOM)}
            const = np.zeros(len(rows))
            for i, (coef, c) in enumerate(rows):
                const[i] = c
                for key, v in coef.items():
                    d = data[key % 3]
                    d[0].append(i)
                    d[1].append(key // 3)
                    d[2].append(v)
            expr = const
            for kind, (ri, ci, vi) in data.items():
                if ri:
                    mat = sparse.csr_matrix((vi, (ri, ci)), shape=(len(rows), sizes[kind]))
                    expr = expr + mat @ columns[kind]
            return expr

        constraints = []
        if self.rows:
            constraints.append(affine(self.rows) <= 0)
        if self.eqs:
            constraints.append(affine(self.eqs) == 0)
        vector = affine([(f.coef, f.const) for f in forms]) if forms else None
        return vector, constraints, u, z


# ---------------------------------------------------------------------------- lazy signals


class Signal:
    """A lazy robustness signal: ``get(k, bound)`` encodes sample ``k`` once (per bound)."""

    __slots__ = ("fn", "cache", "origin", "ops")

    def __init__(self, ops: "EncodingOps", fn, origin: Optional[ir.Node] = None):
        self.fn, self.ops, self.cache = fn, ops, {}
        self.origin = origin if origin is not None else ops.origin

    def get(self, k: int, bound: int):
        cache = self.cache
        v = cache.get((k, bound))
        if v is None and bound != EXACT:
            v = cache.get((k, EXACT))   # an exact value is both bounds
        if v is not None:
            return v
        try:
            v = self.fn(k, bound)
        except NeedsBinary as exc:
            raise self.ops.lp_error(self.origin, exc) from None
        if self.ops.model.memo:
            cache[(k, bound)] = v
        return v


class EncodingOps(ArrayOps):
    """The array API over lazy signals (formulas) and cvxpy expressions (terms)."""

    name = "cvxpy"

    def __init__(self, n: int, model: Model, encoding: str, windows: str = "auto", direct_max: int = 16):
        super().__init__(n)
        self.model = model
        self.encoding = encoding
        self.windows = windows
        self.direct_max = direct_max
        self.origin: Optional[ir.Node] = None
        self.chains: dict = {}

    # ---- constants and element-wise structure
    def full(self, value):
        v = float(value)
        return Signal(self, lambda k, b: v)

    def constant_signal(self, values: np.ndarray) -> Signal:
        values = np.broadcast_to(np.asarray(values, dtype=float), (self.n,))
        return Signal(self, lambda k, b: float(values[k]))

    def shift(self, x, k, fill):
        if k == 0:
            return x
        n = self.n
        return Signal(self, lambda i, b: x.get(i + k, b) if 0 <= i + k < n else fill)

    def _ext_signal(self, kind, xs):
        model = self.model
        return Signal(self, lambda k, b: model.extremum(kind, [x.get(k, b) for x in xs], b))

    # ---- terms (cvxpy or numpy) and formulas (signals) share these entry points
    @staticmethod
    def _is_cvx(x) -> bool:
        return isinstance(x, cp.Expression)

    def neg(self, a):
        if isinstance(a, Signal):
            def fn(k, b):
                v = a.get(k, -b)
                return -v
            return Signal(self, fn)
        return -a

    def mul(self, a, b):
        if self._is_cvx(a) and self._is_cvx(b):
            return cp.multiply(a, b)
        return a * b

    def div(self, a, b):
        if not self._is_cvx(a) and not self._is_cvx(b):
            with np.errstate(divide="ignore", invalid="ignore"):
                return np.true_divide(a, b)
        return a / b

    def pow(self, a, k):
        if self._is_cvx(a):
            return cp.power(a, k)
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return np.power(np.asarray(a, dtype=float), k)

    def abs(self, a):
        return cp.abs(a) if self._is_cvx(a) else np.abs(a)

    def sqrt(self, a):
        if self._is_cvx(a):
            return cp.sqrt(a)
        with np.errstate(invalid="ignore"):
            return np.sqrt(a)

    def minimum(self, a, b):
        if isinstance(a, Signal) or isinstance(b, Signal):
            return self._ext_signal("min", [a, b])
        return cp.minimum(a, b) if self._is_cvx(a) or self._is_cvx(b) else np.minimum(a, b)

    def maximum(self, a, b):
        if isinstance(a, Signal) or isinstance(b, Signal):
            return self._ext_signal("max", [a, b])
        return cp.maximum(a, b) if self._is_cvx(a) or self._is_cvx(b) else np.maximum(a, b)

    def neg_abs_difference(self, a, b):
        model = self.model

        def fn(k, bound):
            x, y = a.get(k, EXACT), b.get(k, EXACT)
            if not isinstance(x, Form) and not isinstance(y, Form):
                return 0.0 if x == y else -abs(x - y)
            if not isinstance(x, Form) or not isinstance(y, Form):
                c = x if not isinstance(x, Form) else y
                if math.isinf(c):
                    return -INF
            x = x if isinstance(x, Form) else _const_form(x)
            y = y if isinstance(y, Form) else _const_form(y)
            d = x.minus(y)
            return model.extremum("min", [d, -d], bound)
        return Signal(self, fn)

    # ---- windows
    def window_extremum(self, x, lo, hi, kind, future):
        n = self.n
        identity = INF if kind == "min" else -INF
        length = None if hi is None else hi - lo + 1
        base = (lo % length) if (future and length) else 0
        origin = self.origin

        def fn(k, b):
            if future:
                s, e = k + lo, (n - 1 if hi is None else min(k + hi, n - 1))
            else:
                e, s = k - lo, (0 if hi is None else max(k - hi, 0))
            if s > e or s >= n or e < 0:
                return identity
            return self.range_extremum(x, kind, s, e, length, base, b, origin)
        return Signal(self, fn)

    def range_extremum(self, x, kind, s, e, length, base, b, origin=None):
        model = self.model
        if s == e:
            return x.get(s, b)
        if length is None:   # an unbounded window: one block, the whole trace
            return self._chain(x, kind, "S" if e == self.n - 1 else "P", None, 0, origin).get(s if e == self.n - 1 else e, b)
        free = (b == LOWER) if kind == "min" else (b == UPPER)
        direct = self.windows == "direct" or length <= 2 or (free and self.windows == "auto"
                                                             and length <= self.direct_max)
        if not direct:
            block_s, block_e = (s - base) // length, (e - base) // length
            start = max(0, base + block_s * length)
            end = min(self.n - 1, base + (block_s + 1) * length - 1)
            if block_s == block_e:
                if s == start:
                    return self._chain(x, kind, "P", length, base, origin).get(e, b)
                if e == end:
                    return self._chain(x, kind, "S", length, base, origin).get(s, b)
            else:
                return model.extremum(kind, [self._chain(x, kind, "S", length, base, origin).get(s, b),
                                             self._chain(x, kind, "P", length, base, origin).get(e, b)], b)
        return model.extremum(kind, [x.get(j, b) for j in range(s, e + 1)], b)

    def _chain(self, x, kind, side, length, base, origin=None):
        """In-block suffix (``S``) or prefix (``P``) extrema of ``x``; ``length=None``: one block."""
        key = (id(x), kind, side, length, base)
        chain = self.chains.get(key)
        if chain is not None:
            return chain[0]
        n, model = self.n, self.model

        def block(j):
            if length is None:
                return 0, n - 1
            q = (j - base) // length
            return max(0, base + q * length), min(n - 1, base + (q + 1) * length - 1)

        if side == "S":
            def fn(j, b):
                if j == block(j)[1]:
                    return x.get(j, b)
                return model.extremum(kind, [x.get(j, b), sig.get(j + 1, b)], b)
        else:
            def fn(j, b):
                if j == block(j)[0]:
                    return x.get(j, b)
                return model.extremum(kind, [sig.get(j - 1, b), x.get(j, b)], b)
        sig = Signal(self, fn, origin)
        self.chains[key] = (sig, x)   # keep x alive so its id stays unique
        return sig

    def clamp_scan(self, f, g, future):
        """``U_k = max(g_k, min(f_k, U_{k+-1}))``, ``-inf`` outside the trace."""
        n, model, step = self.n, self.model, (1 if future else -1)

        def fn(k, b):
            nxt = k + step
            tail = sig.get(nxt, b) if 0 <= nxt < n else -INF
            return model.extremum("max", [g.get(k, b), model.extremum("min", [f.get(k, b), tail], b)], b)
        sig = Signal(self, fn)
        return sig

    def logaddexp(self, a, b):  # pragma: no cover - the backend refuses other semantics first
        raise TypeError("the cvxpy backend encodes only the standard semantics")

    # ---- errors
    def lp_error(self, node, exc: NeedsBinary) -> BackendError:
        node = node if node is not None else ir.BoolConst(True)
        keyword = getattr(node, "keyword", None) or {ir.And: "and", ir.Or: "or", ir.Iff: "iff",
                                                      ir.Not: "not"}.get(type(node), "this formula")
        if exc.bound == EXACT:
            reason = (f"'{keyword}' sits under 'iff', which needs its exact value; a minimum or maximum of "
                      f"values that depend on the decision variables is exact only with binaries")
        elif exc.bound == UPPER:
            reason = (f"under a negation, '{keyword}' needs an upper bound of a {exc.kind}imum of values that "
                      f"depend on the decision variables, which is not concave in them")
        else:
            reason = (f"'{keyword}' takes a maximum of values that depend on the decision variables, which is "
                      f"convex, not concave, in them; maximising robustness through it is not an LP")
        return unsupported_error(node, "cvxpy (lp)", reason, help=LP_HELP)


# ---------------------------------------------------------------------------- interval bounds of terms


def _interval_mul(a, b):
    with np.errstate(invalid="ignore"):
        prods = np.array([a[0] * b[0], a[0] * b[1], a[1] * b[0], a[1] * b[1]], dtype=float)
    prods = np.nan_to_num(prods, nan=0.0, posinf=INF, neginf=-INF)
    return prods.min(axis=0), prods.max(axis=0)


def term_interval(node: ir.Node, bounds: Mapping[str, tuple], params: Mapping[str, Any], n: int):
    """Elementwise ``(lo, hi)`` arrays bounding a term, by interval arithmetic."""
    unknown = (np.full(n, -INF), np.full(n, INF))

    def point(v):
        v = np.broadcast_to(np.asarray(v, dtype=float), (n,))
        return v, v

    def walk(t):
        if isinstance(t, ir.Const):
            return point(t.value)
        if isinstance(t, ir.SignalRef):
            return bounds.get(t.name, unknown)
        if isinstance(t, ir.ParamRef):
            v = params.get(t.name)
            try:
                return point(float(v))
            except (TypeError, ValueError):
                return unknown
        if isinstance(t, ir.Neg):
            lo, hi = walk(t.arg)
            return -hi, -lo
        if isinstance(t, ir.BinOp):
            a, b = walk(t.lhs), walk(t.rhs)
            if t.op == "+":
                return a[0] + b[0], a[1] + b[1]
            if t.op == "-":
                return a[0] - b[1], a[1] - b[0]
            if t.op == "*":
                return _interval_mul(a, b)
            if t.op == "/":
                if np.all((b[0] > 0) | (b[1] < 0)):
                    with np.errstate(divide="ignore"):
                        return _interval_mul(a, (1.0 / b[1], 1.0 / b[0]))
                return unknown
        if isinstance(t, ir.Pow):
            lo, hi = walk(t.base)
            if np.array_equal(lo, hi):
                with np.errstate(all="ignore"):
                    return point(np.power(lo, t.exponent))
            return unknown
        return unknown

    lo, hi = walk(node)
    return np.broadcast_to(lo, (n,)).astype(float), np.broadcast_to(hi, (n,)).astype(float)


# ---------------------------------------------------------------------------- the lowering


class EncodingLowering(Lowering):
    """The shared lowering; only atoms (affine check, bounds) and n-ary ``and``/``or`` differ."""

    def __init__(self, ops: EncodingOps, signals, params, functions, bounds):
        super().__init__(ops, Standard(), signals, params, functions)
        self.bounds = bounds

    def lower(self, node):
        ops = self.ops
        previous, ops.origin = ops.origin, node
        try:
            return super().lower(node)
        except (ValueError, TypeError, cp.error.DCPError) as exc:
            if isinstance(node, ir.Term) and not isinstance(exc, BackendError):
                raise unsupported_error(node, f"cvxpy ({ops.encoding})", f"cvxpy cannot build this term: {exc}",
                                        help="write the predicate affinely in the signals, or use the casadi "
                                             "backend") from None
            raise
        finally:
            ops.origin = previous

    def lower_And(self, node):
        return self.ops._ext_signal("min", [self.lower(a) for a in node.args])

    def lower_Or(self, node):
        return self.ops._ext_signal("max", [self.lower(a) for a in node.args])

    def lower_Predicate(self, node):
        ops, n = self.ops, self.ops.n
        value = self.lower(node.term)
        if isinstance(value, cp.Expression):
            if value.is_constant() and not value.parameters():
                value = np.asarray(value.value, dtype=float)
            elif not value.is_affine():
                culprit = self._smallest_non_affine(node.term)
                raise unsupported_error(
                    node, f"cvxpy ({ops.encoding})",
                    f"the predicate is not affine in the signals ('{print_formula(culprit)}' is "
                    f"{value.curvature.lower() if culprit is node.term else 'not affine'})",
                    help="write it as affine predicates (a box or half-planes instead of a disc), or use the "
                         "casadi backend")
        if not isinstance(value, cp.Expression):
            return ops.constant_signal(value)
        if value.shape not in ((), (n,), (1,)):
            raise BackendError([Diagnostic("E411", f"the predicate has shape {value.shape}; every signal must "
                                                   f"have shape ({n},)", node.span)])
        scalar = value.shape in ((), (1,))
        model = ops.model
        atom = model.add_atom(value if value.shape else cp.reshape(value, (1,), order="F"))
        lo, hi = term_interval(node.term, self.bounds, self.params, n)
        constant = value.is_constant()
        return Signal(ops, lambda k, b: Form({model.atom_key(atom, 0 if scalar else k): 1.0}, 0.0,
                                             float(lo[k]), float(hi[k]), constant))

    def _smallest_non_affine(self, term):
        for child in term.children():
            v = self.memo.get(child)
            if isinstance(v, cp.Expression) and not v.is_affine():
                return self._smallest_non_affine(child)
        return term


# ---------------------------------------------------------------------------- public entry point


@dataclass
class Encoding:
    """The robustness of a spec as cvxpy objects.

    * ``rho`` -- robustness at ``times[0]`` (default ``t = 0``): an affine cvxpy scalar expression over
      auxiliary variables, binaries and the signals, or a plain float where the formula is constant
      there (``inf`` for ``true``...). With ``bound="lower"`` (default) every feasible point has
      ``rho <= robustness(signals)`` and the maximum over the auxiliary variables is exact: maximise
      ``rho``, or constrain ``rho >= r``. ``"upper"`` is the mirror image (for falsification),
      ``"exact"`` pins ``rho`` to the robustness at every feasible point.
    * ``values`` -- the same at each of ``times``.
    * ``constraints`` -- the cvxpy constraints that define them (at most two: inequalities, equalities).
    * ``stats`` -- :class:`Stats`; ``aux``/``binaries`` the cvxpy variables (``None`` if unused);
      ``vector`` the non-constant entries of ``values`` as one cvxpy vector (``None`` if there are none).
    """

    rho: Any
    values: tuple
    times: tuple
    constraints: list
    stats: Stats
    encoding: str
    aux: Any = None
    binaries: Any = None
    vector: Any = None

    def problem(self, objective=None, constraints: Sequence = ()) -> cp.Problem:
        """``maximise rho + objective`` subject to the encoding and ``constraints``."""
        rho = self.rho if isinstance(self.rho, cp.Expression) else 0.0
        return cp.Problem(cp.Maximize(rho + (objective if objective is not None else 0.0)),
                          [*self.constraints, *constraints])


def encode(formula: ir.Formula, signals: Mapping[str, Any], *, encoding: str = "milp",
           params: Mapping[str, Any] = (), functions: Mapping[str, Any] = (),
           bounds: Optional[Mapping[str, Any]] = None, big_m: float = DEFAULT_BIG_M,
           times: Any = None, bound: str = "lower", windows: str = "auto", direct_max: int = 16,
           memo: bool = True, n: Optional[int] = None) -> Encoding:
    """Encode a *discretised* core formula over ``signals`` (cvxpy expressions of shape ``(N,)``, or
    numpy arrays, which count as constants).

    ``times``: ``None`` (just ``t = 0``), ``"all"``, or a sequence of samples. ``bounds``: signal name ->
    ``(lo, hi)`` (scalars or length-``N`` arrays) for tight big-M. ``windows``: ``"auto"``, ``"direct"``
    (one extremum per window, as stlpy does) or ``"vanherk"``. ``memo=False`` re-encodes a shared
    sub-formula at each use (for measuring what the memo saves).
    """
    if encoding not in ("lp", "milp"):
        raise BackendError([Diagnostic("E504", f"the cvxpy backend has no encoding '{encoding}'",
                                       help="use encoding='lp' or encoding='milp'")])
    if bound not in BOUNDS:
        raise ValueError(f"bound must be one of {sorted(BOUNDS)}, got {bound!r}")
    start = _time.perf_counter()
    if n is None:
        shapes = [np.shape(v) if not isinstance(v, cp.Expression) else v.shape for v in signals.values()]
        n = shapes[0][0] if shapes and shapes[0] else 1
    model = Model(n, encoding == "lp", big_m, memo)
    ops = EncodingOps(n, model, encoding, windows, direct_max)
    sig_bounds = _signal_bounds(signals, bounds or {}, n)
    lowering = EncodingLowering(ops, signals, dict(params), dict(functions), sig_bounds)
    root = lowering.lower(formula)
    if times is None:
        times = (0,)
    elif isinstance(times, str):
        if times != "all":
            raise ValueError(f"times must be None, 'all' or a sequence of samples, got {times!r}")
        times = tuple(range(n))
    else:
        times = tuple(int(t) for t in times)
    polarity = BOUNDS[bound]
    limit = sys.getrecursionlimit()
    sys.setrecursionlimit(max(limit, 20000 + 60 * n))
    try:
        # Future chains recurse forwards, past ones backwards: force from the end to keep it shallow.
        order = sorted(times, reverse=True)
        values_by_t = {t: root.get(t, polarity) for t in order}
    finally:
        sys.setrecursionlimit(limit)
    raw = [values_by_t[t] for t in times]
    forms = [v for v in raw if isinstance(v, Form)]
    vector, constraints, u, z = model.assemble(forms)
    out, i = [], 0
    for v in raw:
        if isinstance(v, Form):
            out.append(vector[i])
            i += 1
        else:
            out.append(float(v))
    rows = len(model.rows) + len(model.eqs)
    stats = Stats(model.n_aux + model.n_bin, model.n_bin, rows, len(model.atoms_used),
                  _time.perf_counter() - start)
    return Encoding(out[0], tuple(out), times, constraints, stats, encoding, u, z, vector)


def _signal_bounds(signals, given, n):
    out = {}
    for name, value in signals.items():
        if name in given:
            lo, hi = given[name]
        elif isinstance(value, cp.Variable) and value.attributes.get("bounds") is not None:
            lo, hi = value.attributes["bounds"]
        elif not isinstance(value, cp.Expression):
            lo = hi = np.asarray(value, dtype=float)
        else:
            continue
        lo = np.broadcast_to(np.asarray(lo if lo is not None else -INF, dtype=float), (n,))
        hi = np.broadcast_to(np.asarray(hi if hi is not None else INF, dtype=float), (n,))
        out[name] = (lo, hi)
    return out
