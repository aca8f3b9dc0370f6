r"""The casadi array API: robustness signals as ``N x 1`` casadi columns (SX, MX or DM).

Infinities never enter a graph
------------------------------
The semantics gives ``+inf``/``-inf`` to empty windows (clipped at the end of the trace), to ``true`` and
``false``, and to whatever they propagate into. An infinity inside a casadi graph is poison for an NLP:
``inf - inf`` is NaN in a value and ``0 * inf`` is NaN in a derivative. So this backend keeps, beside a
signal's expression, a *static* pattern of which samples are known to be infinite (:class:`Masked`); the
expression holds a finite sentinel (``+-BIG``, ``BIG = 1e200``) there. Every elementwise rule and every
window is exact on the finite samples in IEEE arithmetic, because a sentinel is an exact identity:

* ``fmin(x, BIG) = x`` and ``fmax(x, -BIG) = x`` with partial derivative 1 (and 0 for the sentinel);
* ``logaddexp(x, -BIG) = x + log1p(exp(-(x + BIG))) = x + log1p(0) = x``; every derivative through the
  sentinel branch carries the factor ``exp(-(x + BIG)) = 0`` exactly, so it is 0, never NaN.

The pattern is computed with numpy on placeholders (``0`` for a finite sample, ``+-inf`` for a known
infinite one) by the reference rules themselves, so the infinite samples are exactly numpy's. When the
graph leaves the backend (:meth:`CasadiOps.finalize`) those samples become the constants ``+-inf``,
which are not connected to any symbol: their derivatives are 0. Inputs (signals, params) are assumed
finite, as the numpy monitor checks them to be.

Temporal operators in O(n) nodes and O(1) Python calls
------------------------------------------------------
Calling casadi from Python costs tens of microseconds per call whatever the vector length, so every
temporal rule is a handful of vector operations plus ``Function.mapaccum`` (a scan that casadi expands
into the graph in one call):

* a bounded window of length ``L`` is van Herk / Gil-Werman over blocks of ``L`` samples: a prefix and a
  suffix scan inside each block (two ``mapaccum`` over the ``L`` rows of a ``B x L`` reshape), then
  ``W[a] = op(S[a], P[a + L - 1])``, which are *disjoint* ranges, so it is exact for log-sum-exp too
  (about ``3n`` aggregations whatever ``L``);
* an unbounded window is one suffix (future) or prefix (past) scan, ``n`` aggregations;
* ``until``/``since`` (unbounded core) is the recurrence ``U(k) = disj(g_k, conj(f_k, U(k +- 1)))`` as one
  ``mapaccum``, ``n`` steps, for every semantics (the doubling scan of the base class needs ``n log n``).
"""

from __future__ import annotations

import math
from typing import Any, Optional

import casadi as ca
import numpy as np

from stlc.lowering import ArrayOps, Lowering
from stlc.monitor import NumpyOps
from stlc.semantics import LogSumExp, Semantics, Standard

INF = math.inf
BIG = 1e200  # stands for +inf inside a graph; leaves room for the sharpness k up to ~1e100
CASADI_TYPES = (ca.SX, ca.MX, ca.DM)
# The scan Functions (step + mapaccum) by (kind, rows, steps): building one costs about a millisecond
# and an MPC or a test suite asks for the same few again and again.
_STEP_FUNCTIONS: dict[tuple, "ca.Function"] = {}


class Masked:
    """A signal some of whose samples are known, when the graph is built, to be ``+-inf``.

    ``expr`` is the ``n x 1`` expression, holding a finite sentinel (a multiple of ``+-BIG``) at those
    samples; ``known`` is a numpy array, ``+-inf`` there and ``0`` elsewhere.
    """

    __slots__ = ("expr", "known")

    def __init__(self, expr, known: np.ndarray):
        self.expr = expr
        self.known = known

    def __repr__(self) -> str:  # pragma: no cover - debugging aid
        return f"Masked({self.expr}, infinite at {np.flatnonzero(np.isinf(self.known)).tolist()})"


def _sentinel(value: float) -> float:
    if math.isinf(value):
        return BIG if value > 0 else -BIG
    return float(value)


def logaddexp(a, b):
    """``log(e^a + e^b)`` without overflow: ``max(a, b) + log1p(exp(-|a - b|))``. Finite inputs only
    (the sentinels see to that)."""
    return ca.fmax(a, b) + ca.log1p(ca.exp(-ca.fabs(a - b)))


class CasadiOps(ArrayOps):
    """:class:`stlc.lowering.ArrayOps` over casadi columns; see the module docstring."""

    name = "casadi"

    def __init__(self, n: int):
        super().__init__(n)
        self._reference = NumpyOps(self.n)
        self._functions = _STEP_FUNCTIONS

    # ---- the masked representation -------------------------------------------------------
    def _parts(self, x):
        """``(expression, known)``: ``known`` is None when no sample is known to be infinite."""
        if isinstance(x, Masked):
            return x.expr, x.known
        if isinstance(x, (float, int)) and math.isinf(x):
            return self._column(_sentinel(x)), np.full(self.n, float(x))
        return x, None

    @staticmethod
    def _wrap(expr, known: Optional[np.ndarray]):
        if known is None:
            return expr
        known = np.where(np.isnan(known), 0.0, known)
        if not np.isinf(known).any():
            return expr
        return Masked(expr, known)

    def _column(self, value: float):
        return ca.DM.ones(self.n, 1) * value

    def _elementwise(self, symbolic, reference, *args):
        parts = [self._parts(a) for a in args]
        expr = symbolic(*(p[0] for p in parts))
        if all(p[1] is None for p in parts):
            return expr
        # placeholders: a known infinity, a plain number as itself, any other (finite) sample as 0
        stand_ins = [p[1] if p[1] is not None else (float(a) if isinstance(a, (float, int)) else 0.0)
                     for a, p in zip(args, parts)]
        with np.errstate(invalid="ignore", over="ignore", divide="ignore"):
            known = reference(*stand_ins)
        return self._wrap(expr, np.broadcast_to(np.asarray(known, dtype=float), (self.n,)).copy())

    def finalize(self, x):
        """The ``n x 1`` result leaving the backend: known infinities become the constants ``+-inf``."""
        x = self.broadcast(x)
        expr, known = self._parts(x)
        if known is None:
            return expr
        where = np.flatnonzero(np.isinf(known))
        return _put(expr, where, known[where])

    # ---- the array API ---------------------------------------------------------------------
    def full(self, value):
        return float(value) if math.isinf(value) else self._column(float(value))

    def broadcast(self, x):
        if isinstance(x, Masked):
            return x
        if isinstance(x, (float, int)):
            return self.full(x)
        if isinstance(x, np.ndarray):
            x = ca.DM(x)
        if x.shape == (1, 1):
            return ca.repmat(x, self.n, 1)
        return x

    def shift(self, x, k, fill):
        """``y[i] = x[i + k]`` inside the trace, else ``fill`` (a sentinel in the graph)."""
        if k == 0:
            return x
        expr, known = self._parts(self.broadcast(x))
        n = self.n
        m = min(abs(k), n)
        pad = ca.DM.ones(m, 1) * _sentinel(fill)
        if m == n:
            body = pad
        elif k > 0:
            body = ca.vertcat(expr[k:], pad)
        else:
            body = ca.vertcat(pad, expr[:n + k])
        old = np.zeros(n) if known is None else known
        new = np.full(n, fill if math.isinf(fill) else 0.0)
        if m < n:
            if k > 0:
                new[:n - k] = old[k:]
            else:
                new[-k:] = old[:n + k]
        return self._wrap(body, new)

    def add(self, a, b):
        return self._elementwise(lambda x, y: x + y, np.add, a, b)

    def sub(self, a, b):
        # inf - inf (the same infinity on both sides, only in the smooth ``iff``) is taken as 0, the
        # convention the standard ``iff`` uses; the sentinels give exactly that.
        out = self._elementwise(lambda x, y: x - y, np.subtract, a, b)
        return self._same_infinity_is(out, a, b, 0.0)

    def mul(self, a, b):
        return self._elementwise(lambda x, y: x * y, np.multiply, a, b)

    def div(self, a, b):
        return self._elementwise(_numbers_with_numpy(lambda x, y: x / y, _divide), _divide, a, b)

    def neg(self, a):
        return self._elementwise(lambda x: -x, np.negative, a)

    def pow(self, a, k):
        if k < 0:  # 1 / a^-k, so that 0 ^ -k is a division by zero as in the reference monitor
            return self.div(1.0, self.pow(a, -k))
        power = _numbers_with_numpy(lambda x: x ** k, lambda x: np.power(x, float(k)))
        return self._elementwise(power, lambda x: np.power(x, float(k)), a)

    def abs(self, a):
        return self._elementwise(ca.fabs, np.abs, a)

    def sqrt(self, a):
        return self._elementwise(ca.sqrt, np.sqrt, a)

    def minimum(self, a, b):
        return self._elementwise(ca.fmin, np.minimum, a, b)

    def maximum(self, a, b):
        return self._elementwise(ca.fmax, np.maximum, a, b)

    def logaddexp(self, a, b):
        return self._elementwise(logaddexp, np.logaddexp, a, b)

    def neg_abs_difference(self, a, b):
        """``-|a - b|``, exactly ``0`` where both are the same infinity."""
        out = self._elementwise(lambda x, y: -ca.fabs(x - y), lambda x, y: -np.abs(x - y), a, b)
        return self._same_infinity_is(out, a, b, 0.0)

    def _same_infinity_is(self, out, a, b, value: float):
        ka, kb = self._parts(a)[1], self._parts(b)[1]
        if ka is None or kb is None:
            return out
        where = np.flatnonzero(np.isinf(ka) & (ka == kb))
        if not where.size:
            return out
        expr, known = self._parts(self.broadcast(out))
        expr = _put(expr, where, np.full(where.size, value))
        if known is not None:
            known = known.copy()
            known[where] = 0.0
        return self._wrap(expr, known)

    # ---- temporal building blocks ----------------------------------------------------------
    def window_extremum(self, x, lo, hi, kind, future):
        return self._window(x, lo, hi, kind, future)

    def window_logsumexp(self, x, lo, hi, future):
        return self._window(x, lo, hi, "lse", future)

    def _window(self, x, lo: int, hi: Optional[int], kind: str, future: bool):
        """Aggregate over ``[k+lo, k+hi]`` (future) or ``[k-hi, k-lo]`` (past), clipped to the trace;
        ``kind`` is ``min``, ``max`` or ``lse`` (log-sum-exp, whose identity is ``-inf``)."""
        n = self.n
        expr, known = self._parts(self.broadcast(x))
        identity = INF if kind == "min" else -INF
        ref = self._reference.window_extremum(np.zeros(n) if known is None else known, lo, hi,
                                              "min" if kind == "min" else "max", future)
        if not future:
            expr = _reverse(expr, n)
        length = None if hi is None else hi - lo + 1
        if length is None or length >= n:
            aggregated = _scan(self, expr, kind, reverse=True)          # over [a, n-1]
        else:
            aggregated = _van_herk(self, expr, length, kind)             # over [a, a+L-1] clipped
        # result[k] = aggregated[k + lo]; past the end the window is empty (the identity)
        if lo >= n:
            out = self._column(_sentinel(identity))
        elif lo:
            out = ca.vertcat(aggregated[lo:], ca.DM.ones(lo, 1) * _sentinel(identity))
        else:
            out = aggregated
        if not future:
            out = _reverse(out, n)
        return self._wrap(out, ref)

    def clamp_scan(self, f, g, future: bool):
        # one mapaccum of n steps (O(n) nodes) beats the doubling scan's O(n log n) in a graph
        return self.recurrence(f, g, Standard(), future)

    def recurrence(self, f, g, semantics: Semantics, future: bool):
        """``U(k) = disj(g_k, conj(f_k, U(k +- 1)))`` with ``U = -inf`` outside the trace, as one
        ``mapaccum`` of ``n`` steps (``O(n)`` nodes for any semantics)."""
        n = self.n
        ef, kf = self._parts(self.broadcast(f))
        eg, kg = self._parts(self.broadcast(g))
        ref = None
        if kf is not None or kg is not None:
            zeros = np.zeros(n)
            ref = self._reference.recurrence(zeros if kf is None else kf, zeros if kg is None else kg,
                                             Standard(), future)
        key = ("until", semantics, n)
        if key not in self._functions:
            _bound_cache()
            u, a, b = ca.SX.sym("u"), ca.SX.sym("f"), ca.SX.sym("g")
            plain = CasadiOps(1)
            step = ca.Function("until_step", [u, a, b],
                               [semantics.disj2(plain, b, semantics.conj2(plain, a, u))])
            self._functions[key] = step.mapaccum("until_scan", n)
        if future:
            ef, eg = _reverse(ef, n), _reverse(eg, n)
        out = self._functions[key](-BIG, ef.T, eg.T).T
        if future:
            out = _reverse(out, n)
        return self._wrap(out, ref)

    def _scan_function(self, kind: str, rows: int, steps: int) -> ca.Function:
        key = (kind, rows, steps)
        if key not in self._functions:
            _bound_cache()
            u, v = ca.SX.sym("u", rows), ca.SX.sym("v", rows)
            op = {"min": ca.fmin, "max": ca.fmax, "lse": logaddexp}[kind]
            self._functions[key] = ca.Function(f"{kind}_step", [u, v], [op(u, v)]).mapaccum(f"{kind}_scan", steps)
        return self._functions[key]


def _bound_cache(limit: int = 256) -> None:
    if len(_STEP_FUNCTIONS) >= limit:
        _STEP_FUNCTIONS.clear()


def _divide(x, y):
    """``x / y`` on numbers, undefined (NaN) where ``y == 0``, as in the reference monitor."""
    return np.where(np.equal(y, 0.0), np.nan, np.divide(x, y))


def _numbers_with_numpy(symbolic, numeric):
    """``symbolic`` on casadi values; on plain numbers ``numeric`` (IEEE: ``1/0 = inf``, not an exception)."""
    def apply(*args):
        if all(isinstance(a, (float, int)) for a in args):
            with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
                return float(numeric(*(float(a) for a in args)))
        return symbolic(*args)
    return apply


def _identity_sentinel(kind: str) -> float:
    return BIG if kind == "min" else -BIG


def take(expr, index) -> Any:
    """``expr[index]`` as a column, also for an empty ``index`` (casadi gives a 1 x 0 there for 1 x 1)."""
    index = [int(i) for i in index]
    if not index:
        return type(expr)(0, 1) if isinstance(expr, CASADI_TYPES) else ca.DM(0, 1)
    out = expr[index]
    return out if out.shape[1] == 1 else out.T


def _reverse(expr, n: int):
    return take(expr, range(n - 1, -1, -1))


def _put(expr, where: np.ndarray, values: np.ndarray):
    """``expr`` with the samples ``where`` replaced by the constants ``values`` (not connected to any
    symbol, so their derivatives are 0)."""
    if not len(where):
        return expr
    n = expr.shape[0]
    keep = np.setdiff1d(np.arange(n), where)
    stacked = ca.vertcat(take(expr, keep), ca.DM(np.asarray(values, dtype=float)))
    position = np.empty(n, dtype=int)
    position[keep] = np.arange(keep.size)
    position[where] = keep.size + np.arange(len(where))
    return take(stacked, position)


def _scan(ops: CasadiOps, expr, kind: str, reverse: bool):
    """Prefix (``reverse=False``, over ``[0, k]``) or suffix (over ``[k, n-1]``) aggregation."""
    n = ops.n
    if reverse:
        expr = _reverse(expr, n)
    out = ops._scan_function(kind, 1, n)(_identity_sentinel(kind), expr.T).T
    return _reverse(out, n) if reverse else out


def _van_herk(ops: CasadiOps, expr, length: int, kind: str):
    """``W[a] = op over [a, a + length - 1]`` (clipped at ``n - 1``) for ``a = 0 .. n-1``.

    Blocks of ``length`` samples, padded with the identity sentinel (an exact no-op); ``P`` is the
    prefix and ``S`` the suffix scan inside each block; a window starting inside a block is the tail
    ``S[a]`` of that block and the head ``P[a + length - 1]`` of the next (disjoint), and a window
    starting at a block's first sample is that whole block, ``S[a]``.
    """
    n, L = ops.n, length
    blocks = -(-n // L) + 1
    ident = _identity_sentinel(kind)
    padded = ca.vertcat(expr, ca.DM.ones(blocks * L - n, 1) * ident)
    rows = ca.reshape(padded, L, blocks).T                     # blocks x L: row c is block c
    scan = ops._scan_function(kind, blocks, L)
    prefix = scan(ca.DM.ones(blocks, 1) * ident, rows)           # blocks x L
    backwards = list(range(L - 1, -1, -1))
    suffix = scan(ca.DM.ones(blocks, 1) * ident, rows[:, backwards])[:, backwards]
    flat_prefix = ca.reshape(prefix.T, blocks * L, 1)
    flat_suffix = ca.reshape(suffix.T, blocks * L, 1)
    starts = np.arange(n)
    inner = starts[starts % L != 0]
    first = starts[starts % L == 0]
    op = {"min": ca.fmin, "max": ca.fmax, "lse": logaddexp}[kind]
    joined = op(take(flat_suffix, inner), take(flat_prefix, inner + L - 1))
    stacked = ca.vertcat(joined, take(flat_suffix, first))
    position = np.empty(n, dtype=int)
    position[inner] = np.arange(inner.size)
    position[first] = inner.size + np.arange(first.size)
    return take(stacked, position)


class CasadiLowering(Lowering):
    """The shared lowering with casadi's array API; ``lower_formula`` returns the ``n x 1`` signal.

    One rule differs: under :class:`LogSumExp` an ``and``/``or`` of ``m`` arguments is aggregated flat,
    ``-(1/k) logsumexp(-k x_1, ..., -k x_m)``, instead of as nested pairs. The value is the same (log-sum-exp
    is associative; the pairs' ``-(1/k)`` and ``-k`` cancel) to rounding, with about half the nodes.
    """

    def _flat(self, node, sign: float):
        if type(self.semantics) is not LogSumExp or len(node.args) < 3:
            return None
        ops, k = self.ops, self.semantics.k
        out = None
        for a in node.args:
            term = ops.mul(self.lower(a), sign * k)
            out = term if out is None else ops.logaddexp(out, term)
        return ops.mul(out, sign / k)

    def lower_And(self, node):
        out = self._flat(node, -1.0)
        return super().lower_And(node) if out is None else out

    def lower_Or(self, node):
        out = self._flat(node, 1.0)
        return super().lower_Or(node) if out is None else out

    def lower_formula(self, node) -> Any:
        return self.ops.finalize(self.lower(node))
