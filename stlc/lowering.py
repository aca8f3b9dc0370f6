r"""The one robustness lowering, shared by every backend.

:class:`Lowering` walks a discretised core formula post-order (like cvxpy's ``canonicalize_tree``) and
returns the robustness *signal*: one value per sample. It dispatches on the node class through the
MRO (``lower_Always``, ..., falling back to a base class's rule), so a backend subclasses it and
overrides only what differs. Shared sub-formulas (equal nodes) are lowered once.

What a backend must provide is the small array API of :class:`ArrayOps`: constants, elementwise
arithmetic, ``minimum``/``maximum``/``logaddexp``, and ``shift``. Everything temporal is written here
against that API:

* a bounded window ``[k+lo, k+hi]`` is a ``shift`` by ``lo`` of a length-``L = hi-lo+1`` window, and a
  length-``L`` window is combined from the disjoint power-of-two blocks of ``L``'s binary expansion
  (``O(n log L)`` elementwise operations; exact for any associative aggregation, log-sum-exp included).
  The numpy backend overrides min/max with the ``O(n)`` van Herk / Gil-Werman algorithm;
* an unbounded window is a prefix/suffix scan;
* ``until`` and ``since`` are defined once, in :meth:`stlc.semantics.Semantics.until` (the composition
  of the maps ``u -> disj(g_j, conj(f_j, u))`` over the window); a semantics says how its maps compose
  through the array primitives here: clamp maps ``u -> max(A, min(B, u))`` in closed form
  (:meth:`ArrayOps.clamp_scan`, an ``O(n log n)`` associative scan, and :meth:`ArrayOps.clamp_window`),
  Moebius maps of ``e^{kU}`` for the smooth semantics (:meth:`ArrayOps.moebius_scan` /
  :meth:`ArrayOps.moebius_window`, vectorised by numpy and torch in :mod:`stlc.smooth_until`), and the
  sequential :meth:`ArrayOps.recurrence` otherwise.
"""

from __future__ import annotations

import math
from typing import Any, Callable, Mapping, Optional

from . import ir
from .semantics import Semantics

INF = math.inf


def integer_power(x, k: int):
    """``x ** k`` for a whole ``k >= 0`` by repeated squaring, with multiplications only.

    Every monitor computes ``^`` this way, on floats (the online monitor) and on arrays (the offline
    one) alike, so both give the same bits on every platform: ``pow()`` from the C library and
    numpy's vectorised ``power`` may differ in the last place (they do for ``x ^ 3`` on numpy 2.4).
    The result is within ``log2(k)`` roundings of the exact power."""
    result = None
    while k:
        if k & 1:
            result = x if result is None else result * x
        k >>= 1
        if k:
            x = x * x
    return 1.0 if result is None else result


class ArrayOps:
    """The array API a backend implements. ``n`` is the number of samples of every signal.

    Arrays are 1-D of length ``n`` (or whatever the backend uses, e.g. batch x time for torch);
    scalars (params, constants) may appear wherever an array may.
    """

    name = "abstract"

    def __init__(self, n: int):
        self.n = int(n)

    # ---- what a backend provides --------------------------------------------------------
    def full(self, value: float) -> Any:
        """A constant signal."""
        raise TypeError(f"{type(self).__name__} does not implement full()")

    def shift(self, x, k: int, fill: float) -> Any:
        """``y[i] = x[i + k]`` where ``0 <= i + k < n``, else ``fill``."""
        raise TypeError(f"{type(self).__name__} does not implement shift()")

    def add(self, a, b):
        return a + b

    def sub(self, a, b):
        return a - b

    def mul(self, a, b):
        return a * b

    def div(self, a, b):
        return a / b

    def neg(self, a):
        return -a

    def pow(self, a, k: int):
        """``a ^ k`` for a whole ``k`` (negative: ``1 / a ^ -k``)."""
        return integer_power(a, k) if k >= 0 else self.div(1.0, integer_power(a, -k))

    def abs(self, a):
        return abs(a)

    def sqrt(self, a):
        return a ** 0.5

    def minimum(self, a, b):
        raise TypeError(f"{type(self).__name__} does not implement minimum()")

    def maximum(self, a, b):
        raise TypeError(f"{type(self).__name__} does not implement maximum()")

    def logaddexp(self, a, b):
        raise TypeError(f"{type(self).__name__} does not implement logaddexp()")

    def difference(self, a, b):
        """``a - b``, but ``0`` where ``a`` and ``b`` are the same infinity (``iff`` needs it)."""
        return self.sub(a, b)

    def neg_abs_difference(self, a, b):
        """``-|a - b|``, with ``0`` where ``a`` and ``b`` are the same infinity."""
        return self.neg(self.abs(self.difference(a, b)))

    def broadcast(self, x):
        """Make a term that may be a scalar into a full signal."""
        return x

    # ---- temporal building blocks, generic over the API above ---------------------------
    def window_extremum(self, x, lo: int, hi: Optional[int], kind: str, future: bool):
        op = self.minimum if kind == "min" else self.maximum
        identity = INF if kind == "min" else -INF
        return self.window_reduce(x, lo, hi, op, identity, future)

    def window_logsumexp(self, x, lo: int, hi: Optional[int], future: bool):
        return self.window_reduce(x, lo, hi, self.logaddexp, -INF, future)

    def window_reduce(self, x, lo: int, hi: Optional[int], op: Callable, identity: float, future: bool):
        """Aggregate ``x`` with the associative ``op`` over ``[k+lo, k+hi]`` (future) or
        ``[k-hi, k-lo]`` (past), clipped to the trace; an empty window gives ``identity``."""
        sign = 1 if future else -1
        if hi is None:
            inner = self.scan(x, op, identity, reverse=future)
        else:
            inner = self.sliding(x, hi - lo + 1, op, identity, future)
        return self.shift(inner, sign * lo, identity) if lo else inner

    def scan(self, x, op: Callable, identity: float, reverse: bool):
        """Prefix (``reverse=False``: over ``[0, k]``) or suffix (over ``[k, n-1]``) aggregation,
        by doubling: ``O(n log n)`` elementwise operations."""
        step = 1 if reverse else -1
        out, size = x, 1
        while size < self.n:
            out = op(out, self.shift(out, step * size, identity))
            size *= 2
        return out

    def sliding(self, x, length: int, op: Callable, identity: float, future: bool):
        """``op`` over ``[k, k+length-1]`` (future) or ``[k-length+1, k]`` (past), from the disjoint
        power-of-two blocks of ``length``."""
        if length >= self.n:
            return self.scan(x, op, identity, reverse=future)
        step = 1 if future else -1
        result, offset, block, size = None, 0, x, 1
        remaining = length
        while remaining:
            if remaining & 1:
                part = self.shift(block, step * offset, identity) if offset else block
                result = part if result is None else op(result, part)
                offset += size
            remaining >>= 1
            if remaining:
                block = op(block, self.shift(block, step * size, identity))
                size *= 2
        return result

    # ---- until / since: how the maps u -> disj(g_j, conj(f_j, u)) compose (see Semantics.until)
    def clamp_scan(self, f, g, future: bool):
        """Standard unbounded ``f until g`` (``future``) or ``f since g``: the clamp maps
        ``h_k(u) = max(g_k, min(f_k, u))`` composed to the trace's end by doubling,
        ``h1 o h2 = (max(A1, min(B1, A2)), min(B1, B2))`` with the identity ``(-inf, +inf)``."""
        step = 1 if future else -1
        a, b = self.broadcast(g), self.broadcast(f)
        size = 1
        while size < self.n:
            a2, b2 = self.shift(a, step * size, -INF), self.shift(b, step * size, INF)
            a = self.maximum(a, self.minimum(b, a2))
            b = self.minimum(b, b2)
            size *= 2
        return a

    def clamp_window(self, f, g, length: int, future: bool):
        """Standard ``f until[0, length-1] g``: ``min(max of g over the window, f until g)``, the
        max-min lattice's identity for the composition of the window's clamp maps."""
        return self.minimum(self.window_extremum(g, 0, length - 1, "max", future), self.clamp_scan(f, g, future))

    def moebius_scan(self, f, g, semantics: Semantics, future: bool):
        """Smooth unbounded until: backends with a vectorised Moebius-map scan override this
        (:mod:`stlc.smooth_until`); the fallback is the sequential recurrence."""
        return self.recurrence(f, g, semantics, future)

    def moebius_window(self, f, g, semantics: Semantics, length: int, future: bool):
        """Smooth ``f until[0, length-1] g``: the window's maps composed, here as the recurrence
        cut after ``length`` steps (``length`` vectorised passes); numpy and torch override it with
        the ``O(n log length)`` product of :func:`stlc.smooth_until.smooth_until_window`."""
        step = 1 if future else -1
        u = self.broadcast(g)
        for _ in range(length - 1):
            u = semantics.disj2(self, g, semantics.conj2(self, f, self.shift(u, step, -INF)))
        return u

    def recurrence(self, f, g, semantics: Semantics, future: bool):
        """``U(k) = disj(g_k, conj(f_k, U(k+-1)))``, one sample at a time (for semantics whose maps
        do not compose)."""
        raise TypeError(f"{type(self).__name__} cannot evaluate until/since under {semantics}")


class Lowering:
    """Post-order lowering of a discretised core formula to robustness signals.

    ``signals`` maps each signal name to a backend array; ``params`` maps param names to scalars (or
    backend symbols); ``functions`` maps extern names to callables on backend arrays.
    """

    def __init__(self, ops: ArrayOps, semantics: Semantics, signals: Mapping[str, Any],
                 params: Mapping[str, Any] = (), functions: Mapping[str, Callable] = ()):
        self.ops = ops
        self.semantics = semantics
        self.signals = dict(signals)
        self.params = dict(params)
        self.functions = dict(functions)
        self.memo: dict[ir.Node, Any] = {}

    def __call__(self, node: ir.Node):
        return self.lower(node)

    def lower(self, node: ir.Node):
        try:
            return self.memo[node]
        except KeyError:
            pass
        for cls in type(node).__mro__:
            rule = getattr(self, "lower_" + cls.__name__, None)
            if rule is not None:
                break
        else:  # pragma: no cover - every core class has a rule; tests enforce it
            raise TypeError(f"no lowering rule for {type(node).__name__}")
        value = rule(node)
        self.memo[node] = value
        return value

    # Every rule is ``lower_X(node) = apply_X(node, *operand values)``: ``lower_X`` reads the
    # operands (:func:`operands`, through the memo) and ``apply_X`` combines them. A backend may
    # override either; the compiled numpy evaluator (:mod:`stlc.evaluator`) plans the reads once and
    # calls ``apply_X`` with the values.
    def lower_Const(self, node: ir.Const):
        return float(node.value)

    def lower_SignalRef(self, node: ir.SignalRef):
        return self.signals[node.name]

    def lower_ParamRef(self, node: ir.ParamRef):
        return self.params[node.name]

    def lower_Neg(self, node: ir.Neg):
        return self.apply_Neg(node, self.lower(node.arg))

    def lower_BinOp(self, node: ir.BinOp):
        return self.apply_BinOp(node, self.lower(node.lhs), self.lower(node.rhs))

    def lower_Pow(self, node: ir.Pow):
        return self.apply_Pow(node, self.lower(node.base))

    def lower_Call(self, node: ir.Call):
        return self.apply_Call(node, *[self.lower(a) for a in node.args])

    def lower_Predicate(self, node: ir.Predicate):
        return self.apply_Predicate(node, self.lower(node.term))

    def lower_BoolConst(self, node: ir.BoolConst):
        return self.apply_BoolConst(node)

    def lower_Not(self, node: ir.Not):
        return self.apply_Not(node, self.lower(node.arg))

    def lower_And(self, node: ir.And):
        return self.apply_And(node, *[self.lower(a) for a in node.args])

    def lower_Or(self, node: ir.Or):
        return self.apply_Or(node, *[self.lower(a) for a in node.args])

    def lower_Iff(self, node: ir.Iff):
        return self.apply_Iff(node, self.lower(node.lhs), self.lower(node.rhs))

    def lower_Temporal(self, node: ir.Temporal):
        return self.apply_Temporal(node, *[self.lower(c) for c in operands(node)])

    # ---- terms -------------------------------------------------------------------------
    def apply_Neg(self, node: ir.Neg, a):
        return self.ops.neg(a)

    def apply_BinOp(self, node: ir.BinOp, a, b):
        return getattr(self.ops, _ARITHMETIC[node.op])(a, b)

    def apply_Pow(self, node: ir.Pow, a):
        return self.ops.pow(a, node.exponent)

    def apply_Call(self, node: ir.Call, *args):
        ops = self.ops
        if node.func == "abs":
            return ops.abs(args[0])
        if node.func == "sqrt":
            return ops.sqrt(args[0])
        if node.func in ("min", "max"):
            op = ops.minimum if node.func == "min" else ops.maximum
            out = args[0]
            for a in args[1:]:
                out = op(out, a)
            return out
        return self.functions[node.func](*args)

    # ---- formulas ----------------------------------------------------------------------
    def apply_Predicate(self, node: ir.Predicate, term):
        return self.ops.broadcast(term)

    def apply_BoolConst(self, node: ir.BoolConst):
        return self.ops.full(INF if node.value else -INF)

    def apply_Not(self, node: ir.Not, a):
        return self.ops.neg(a)

    def apply_And(self, node: ir.And, *args):
        return self.semantics.conj(self.ops, list(args))

    def apply_Or(self, node: ir.Or, *args):
        return self.semantics.disj(self.ops, list(args))

    def apply_Iff(self, node: ir.Iff, a, b):
        return self.semantics.iff(self.ops, a, b)

    def apply_Temporal(self, node: ir.Temporal, *args):
        """``always``/``eventually``/``historically``/``once`` (a min or max window) and
        ``until``/``since`` (:meth:`stlc.semantics.Semantics.until`)."""
        lo, hi = node.interval.lo, node.interval.hi
        if isinstance(node, (ir.Until, ir.Since)):
            return self.semantics.until(self.ops, args[0], args[1], lo, hi, node.future)
        kind = "min" if isinstance(node, (ir.Always, ir.Historically)) else "max"
        return self.semantics.window(self.ops, args[0], lo, hi, kind, node.future)


_ARITHMETIC = {"+": "add", "-": "sub", "*": "mul", "/": "div"}


def operands(node: ir.Node) -> tuple:
    """The nodes whose values ``node``'s rule combines, in order: its children but the interval
    (whose bounds, whole samples once discretised, the rule reads itself)."""
    return tuple(c for c in node.children() if not isinstance(c, ir.Interval))
