r"""The compiled offline evaluator: a spec's robustness on numpy traces with no per-call set-up.

``ev = doc.compiled(name, dt).evaluator(semantics, params)`` plans, once, everything that does not
depend on the data; ``ev(signals)`` then does the array work and cheap checks only.
:meth:`stlc.Document.robustness` runs the same evaluator (cached per spec, ``dt``, semantics and
params), so both return the same bits.

What is planned once:

* the steps: every distinct node of the shared graph, children first, each with its rule of
  :class:`stlc.lowering.Lowering` (``apply_X``) already chosen and the slots of its operands (so the
  values are those of the one lowering: the same numpy operations in the same order, without the
  memo's look-ups); constants and param values are placed once;
* which terms can be NaN at all. With finite signals, constants and params (all three are checked),
  ``a + b``, ``a - b`` and ``a * b`` are NaN only where an operand is infinite (``inf - inf``,
  ``0 * inf``), ``-a``, ``|a|``, ``min``/``max`` and whole powers only where an operand is NaN;
  ``/``, ``sqrt``, negative powers and externs may produce one from anything. Only the terms that may
  be NaN are checked, by one sum each (a sum is NaN iff an element is NaN or both infinities occur);
  a NaN found sends every term through :func:`stlc.monitor.nan_origin`, the numpy monitor's check,
  for its E402;
* the signal checks of :meth:`stlc.Document.check_signals` for the common case -- a dict of float64
  numpy arrays of shape ``(N,)`` or ``(B, N)``, one ``N`` and ``B``, finite (a sum again: finite iff
  every sample is, or it overflowed), long enough. Anything else (lists, other dtypes, a missing
  signal, a NaN) goes through :meth:`~stlc.Document.check_signals` itself, so the diagnostics are
  its own, word for word.

Under the standard semantics the common steps skip the rule chain (rule -> semantics -> array op):
``a + b``, ``a - b``, ``a * b``, ``-a`` and ``not`` are the operator itself, ``and``/``or`` one
``np.minimum``/``np.maximum`` per operand, and a window ``[lo, hi]`` over ``x`` is evaluated on the
part of ``x`` it reads, straight into the result: for ``always`` (``eventually``: max)

.. math:: y_k = \min_{j \in [k+lo,\, k+hi] \cap [0, N)} x_j = (\text{window } [0, hi-lo] \text{ of } x_{lo:})_k
          \quad (k < N - lo), \qquad y_k = \text{identity} \quad (k \ge N - lo),

(``historically``/``once`` mirrored in time) -- the chain's values (a min or max is one of its
operands) without its shifted copy. The window is an ``accumulate`` (suffix or prefix min/max) where
it reaches the trace's end from every sample (``hi - lo + 1 >= N - lo``, or unbounded), scipy's filter
(:func:`stlc.monitor.sliding_window`) otherwise.

A call returns a fresh array (``-0.0`` read as ``0.0``), of shape ``(N,)`` or ``(B, N)``.
"""

from __future__ import annotations

import math
import operator
from collections.abc import Callable, Mapping
from typing import Any

import numpy as np

from . import ir
from .diagnostics import Diagnostic, TraceError
from .lowering import Lowering, operands
from .monitor import LEAF_TERMS, NumpyOps, robustness_signal, sliding_window
from .semantics import Semantics, Standard

_F64 = np.dtype(np.float64)
_PROPAGATING_CALLS = ("abs", "min", "max")   # NaN in iff NaN in an argument; sqrt and externs are not
_OPERATORS = {"+": operator.add, "-": operator.sub, "*": operator.mul}   # ArrayOps' add, sub, mul
WINDOWS = {ir.Always: "min", ir.Historically: "min", ir.Eventually: "max", ir.Once: "max"}


def may_be_nan(nodes) -> set:
    """The non-leaf terms among ``nodes`` (post-order) whose value may be NaN when every signal,
    constant and param is finite (see the module docstring for the rules)."""
    infinite: dict[ir.Node, bool] = {}
    nan: dict[ir.Node, bool] = {}
    for node in nodes:
        if not isinstance(node, ir.Term):
            continue
        kids = node.children()
        any_inf = any(infinite.get(c, True) for c in kids)
        any_nan = any(nan.get(c, True) for c in kids)
        if isinstance(node, ir.Const):
            infinite[node], nan[node] = not math.isfinite(node.value), math.isnan(node.value)
        elif isinstance(node, LEAF_TERMS):
            infinite[node], nan[node] = False, False
        elif isinstance(node, ir.Neg) or (isinstance(node, ir.Call) and node.func in _PROPAGATING_CALLS):
            infinite[node], nan[node] = any_inf, any_nan
        elif isinstance(node, ir.BinOp) and node.op in "+-":
            infinite[node] = True   # overflow
            nan[node] = any_nan or (infinite[node.lhs] and infinite[node.rhs])
        elif isinstance(node, ir.BinOp) and node.op == "*":
            infinite[node], nan[node] = True, any_nan or any_inf
        elif isinstance(node, ir.Pow) and node.exponent >= 0:
            infinite[node], nan[node] = True, any_nan
        else:  # division, sqrt, negative powers, externs
            infinite[node], nan[node] = True, True
    return {node for node, flag in nan.items() if flag and not isinstance(node, LEAF_TERMS)}


def may_be_negative_zero(nodes, params: Mapping[str, Any]) -> set:
    """The nodes among ``nodes`` (post-order) whose standard-semantics value may hold ``-0.0``
    (which the result reads as ``+0.0``). ``a - b`` is ``-0.0`` only for ``a = -0.0, b = +0.0``,
    ``a + b`` only for two ``-0.0``, ``-a`` and ``not`` for ``a = +0.0``, ``|a|`` never; min, max,
    windows and until return one of their operands (or an infinity); the rest may."""
    zero: dict[ir.Node, bool] = {}      # may be a zero of either sign
    negative: dict[ir.Node, bool] = {}  # may be -0.0
    for node in nodes:
        kids = operands(node)
        if isinstance(node, (ir.Const, ir.ParamRef)):
            value = float(node.value if isinstance(node, ir.Const) else params[node.name])
            zero[node], negative[node] = value == 0, value == 0 and math.copysign(1.0, value) < 0
        elif isinstance(node, ir.BoolConst):
            zero[node], negative[node] = False, False
        elif isinstance(node, (ir.Neg, ir.Not)):
            zero[node] = negative[node] = zero[kids[0]]
        elif isinstance(node, ir.BinOp) and node.op in "+-":
            a, b = kids
            zero[node] = True
            negative[node] = negative[a] and (negative[b] if node.op == "+" else zero[b])
        elif isinstance(node, ir.Call) and node.func == "abs":
            zero[node], negative[node] = zero[kids[0]], False
        elif isinstance(node, (ir.Predicate, ir.And, ir.Or, ir.Temporal)) or \
                (isinstance(node, ir.Call) and node.func in ("min", "max")):
            zero[node] = any(zero[c] for c in kids)
            negative[node] = any(negative[c] for c in kids)
        elif not isinstance(node, ir.Interval):   # signals, products, quotients, iff, externs
            zero[node] = negative[node] = True
    return {node for node, flag in negative.items() if flag}


def array_valued(nodes) -> set:
    """The terms among ``nodes`` (post-order) that are always a signal-shaped numpy array: they read
    a signal through builtin operations only (a whole power ``^ 0`` is the scalar 1, an extern may
    return anything)."""
    out: set = set()
    for node in nodes:
        builtin = isinstance(node, (ir.Neg, ir.BinOp)) or (isinstance(node, ir.Pow) and node.exponent != 0) \
            or (isinstance(node, ir.Call) and node.func in ("abs", "sqrt", "min", "max"))
        if isinstance(node, ir.SignalRef) or (builtin and any(c in out for c in node.children())):
            out.add(node)
    return out


class Evaluator:
    """Robustness of one compiled spec under one semantics and one set of param values.

    ``ev(signals, check_horizon=True)`` (also ``ev.robustness(...)``) takes what
    :meth:`stlc.Document.robustness` takes for the numpy monitor and returns the same array; see
    :meth:`stlc.compiled.CompiledSpec.evaluator`."""

    def __init__(self, spec, semantics: Semantics, params: Mapping[str, Any],
                 functions: Mapping[str, Callable]):
        self.spec, self.semantics = spec, semantics
        self.params, self.functions = dict(params), dict(functions)
        self._document = spec.document
        slot: dict[ir.Node, int] = {}
        self._nodes: list[ir.Node] = []        # one slot per node, in post-order
        self._constants: list[tuple[int, Any]] = []
        self._signal_slots: list[tuple[int, str]] = []
        self._steps: list[tuple[int, Callable, ir.Node, tuple[int, ...]]] = []
        arrays = array_valued(spec.nodes)
        for node in spec.nodes:
            if isinstance(node, ir.Interval):
                continue                   # bounds are whole samples, read by the temporal rules
            if isinstance(node, ir.Predicate) and node.term in arrays:
                slot[node] = slot[node.term]   # apply_Predicate would return the term's array itself
                continue
            i = slot[node] = len(self._nodes)
            self._nodes.append(node)
            if isinstance(node, ir.SignalRef):
                self._signal_slots.append((i, node.name))
            elif isinstance(node, ir.Const):
                self._constants.append((i, float(node.value)))
            elif isinstance(node, ir.ParamRef):
                self._constants.append((i, self.params[node.name]))
            else:
                self._steps.append((i, rule_of(node), node, tuple(slot[c] for c in operands(node))))
        standard = type(semantics) is Standard
        maybe = may_be_nan(spec.nodes)
        self._root = slot[spec.formula]
        # after step s: the values no later step reads (dropped, so that large intermediate arrays
        # are freed as a hand-written evaluation frees them), and whether the step's own value must
        # be checked for NaN
        last_use = {k: s for s, (_, _, _, kids) in enumerate(self._steps) for k in kids}
        keep = {i for i, _ in self._signal_slots} | {i for i, _ in self._constants} | {self._root}
        kernels = [standard and standard_kernel(node, apply) for _, apply, node, _ in self._steps]
        # the root's value is a fresh float64 array if its kernel is a ufunc or a window (no alias of
        # a signal to copy away): only its shape is checked
        self._fresh_root = any(i == self._root and kernel and isinstance(node, (ir.And, ir.Or, *WINDOWS))
                               for (i, _, node, _), kernel in zip(self._steps, kernels))
        # a two-operand and/or writes into its first operand where that is a fresh array of this call
        # (the value of an arithmetic, negation or and/or kernel, which always allocates) read by no
        # later step: one allocation less, its page faults at N = 1e5-1e6 ~a third of a pass
        fresh = {i for (i, _, node, _), kernel in zip(self._steps, kernels)
                 if kernel and isinstance(node, (ir.BinOp, ir.Neg, ir.Not, ir.And, ir.Or))}
        steps = []
        for s, ((i, apply, node, kids), kernel) in enumerate(zip(self._steps, kernels)):
            done = tuple(k for k in set(kids) if last_use[k] == s and k not in keep)
            if kernel and isinstance(node, (ir.And, ir.Or)) and len(kids) == 2 and kids[0] in fresh \
                    and kids[0] in done and kids.count(kids[0]) == 1:
                kernel = _into_first(np.minimum if isinstance(node, ir.And) else np.maximum)
            steps.append((i, kernel or _chain(apply, node), kids, node in maybe, done))
        self._steps = steps
        self._check_output = type(semantics) is not Standard   # Standard: no NaN but from a term
        self._normalise_zero = self._check_output or spec.formula in may_be_negative_zero(spec.nodes, self.params)
        self._min_length = spec.horizon + 1 if math.isfinite(spec.horizon) else 0   # E403 below it
        self._names = spec.signals
        self._lowering = Lowering(NumpyOps(0), semantics, (), self.params, self.functions)

    def __repr__(self) -> str:
        return f"<Evaluator of spec '{self.spec.name}' at dt = {self.spec.dt:g} s, {self.semantics}>"

    def robustness(self, signals: Mapping[str, Any], check_horizon: bool = True) -> np.ndarray:
        """The robustness at every sample: ``(N,)``, or ``(B, N)`` for a batch of ``B`` traces."""
        with np.errstate(invalid="ignore", over="ignore"):   # a sum may overflow; inf - inf is checked
            arrays, n, batch = self._read(signals, check_horizon)
            lowering = self._lowering
            if lowering.ops.n != n:   # the rules keep no state but the length: one per length in a row
                lowering = self._lowering = Lowering(NumpyOps(n), self.semantics, (), self.params, self.functions)
            values: list[Any] = [None] * len(self._nodes)
            for i, value in self._constants:
                values[i] = value
            for i, name in self._signal_slots:
                values[i] = arrays[name]
            for i, run, kids, check, done in self._steps:
                if len(kids) == 1:
                    value = run(lowering, values[kids[0]])
                elif len(kids) == 2:
                    value = run(lowering, values[kids[0]], values[kids[1]])
                else:
                    value = run(lowering, *[values[k] for k in kids])
                if check and _nan_sum(value) and np.isnan(value).any():
                    self._raise_nan(arrays, n, batch)
                values[i] = value
                for k in done:
                    values[k] = None
            return self._finish(values[self._root], arrays, (*batch, n))

    __call__ = robustness

    # ---- the checks and the output
    def _read(self, signals, check_horizon: bool):
        """``(arrays, n, batch)``, exactly as :meth:`stlc.Document.check_signals` (``batch=True``)
        returns them; the common case is checked here, every other one there."""
        if type(signals) is dict:
            fast = self._read_fast(signals, check_horizon)
            if fast is not None:
                return fast
        checked = self._document.check_signals(self.spec.name, signals, self.spec.dt, check_horizon, batch=True)
        return checked.arrays, checked.n, checked.batch

    def _read_fast(self, signals: dict, check_horizon: bool):
        arrays = {}
        n = batch = None
        for name in self._names:
            a = signals.get(name)
            if type(a) is not np.ndarray or a.dtype != _F64:
                return None
            shape = a.shape
            if len(shape) == 2 and not shape[1] == 1 < shape[0]:
                if batch is None:
                    batch = shape[0]
                elif batch != shape[0]:
                    return None
            elif len(shape) != 1:
                return None
            if n is None:
                n = shape[-1]
            elif n != shape[-1]:
                return None
            arrays[name] = a
        if len(arrays) < len(signals):   # the ones the spec does not read still set N and B
            for key, a in signals.items():
                if key in arrays:
                    continue
                if type(a) is not np.ndarray:
                    return None
                if a.ndim in (1, 2):
                    if n is None:
                        n = a.shape[-1]
                    if n != a.shape[-1] or (a.ndim == 2 and batch not in (None, a.shape[0])):
                        return None
                    if a.ndim == 2:
                        batch = a.shape[0]
        if n is None:
            n = 1
        if n == 0 or (check_horizon and n < self._min_length):
            return None
        # one sum per signal finds a NaN or an infinity (which the full check then reports); its
        # inf - inf or overflow is only a "take the slow path" answer, not a warning for the user
        # (robustness() holds the errstate that silences it)
        for a in arrays.values():
            if not math.isfinite(np.add.reduce(a, axis=None)):
                return None
        return arrays, n, () if batch is None else (batch,)

    def _raise_nan(self, arrays, n, batch) -> None:
        """A term is NaN: the numpy monitor's own walk over the same arrays finds every term where a
        NaN arises and raises its E402 (the rare path, so it may recompute)."""
        spec = self.spec
        robustness_signal(spec.formula, arrays, spec.dt, self.semantics, self.params, self.functions,
                          spec.sources, n=n, batch=batch)
        raise AssertionError("a NaN term the numpy monitor does not see")  # pragma: no cover

    def _finish(self, rho, arrays, shape) -> np.ndarray:
        """A fresh float array of ``shape`` with ``+0.0`` for ``-0.0`` (``not`` of a zero), as the
        numpy monitor returns; E404 if NaN is left (a safety net: terms are checked above)."""
        if type(rho) is not np.ndarray or rho.shape != shape or rho.dtype != _F64 or \
                (not self._fresh_root and any(np.may_share_memory(rho, a) for a in arrays.values())):
            rho = np.broadcast_to(np.asarray(rho, dtype=float), shape) + 0.0
        elif self._normalise_zero:   # else no -0.0 can occur (planned): x + 0.0 would be x
            np.add(rho, 0.0, out=rho)
        if self._check_output and _nan_sum(rho):
            bad = np.flatnonzero(np.isnan(rho))
            if bad.size:
                raise TraceError([Diagnostic("E404", f"the robustness is undefined (NaN) at sample {int(bad[0])}",
                                             self.spec.formula.span)], self.spec.sources)
        return rho


def _nan_sum(value) -> bool:
    """True if ``value`` may hold a NaN: its sum is NaN (also for ``+inf`` beside ``-inf``)."""
    total = np.add.reduce(value, axis=None) if type(value) is np.ndarray else value
    return bool(np.isnan(total))


def _chain(apply: Callable, node: ir.Node) -> Callable:
    """The step ``(lowering, *operands) -> value`` that runs ``node``'s rule."""
    return lambda lowering, *args: apply(lowering, node, *args)


def standard_kernel(node: ir.Node, apply: Callable):
    """``node``'s step ``(lowering, *operands) -> value`` under the standard semantics without the
    rule chain, equal to ``apply(lowering, node, *operands)`` (see the module docstring), or ``None``
    where the chain runs (division, powers, calls, ``iff``, predicates, until, since)."""
    if isinstance(node, ir.BinOp) and node.op in _OPERATORS:
        op = _OPERATORS[node.op]
        return lambda lowering, a, b: op(a, b)
    if isinstance(node, (ir.Neg, ir.Not)):
        return lambda lowering, a: -a
    if isinstance(node, (ir.And, ir.Or)) and len(node.args) >= 2:   # one operand: the chain returns it
        ufunc = np.minimum if isinstance(node, ir.And) else np.maximum
        if len(node.args) == 2:
            return lambda lowering, a, b: ufunc(a, b)
        return lambda lowering, *args: _fold(ufunc, args)
    kind = WINDOWS.get(type(node))
    if kind is not None:
        return _window_kernel(node, apply, kind)
    return None


def _into_first(ufunc):
    """``ufunc(a, b)`` written into ``a`` when ``a`` is a float64 array that ``b`` broadcasts into
    (the caller owns ``a``); else a fresh result, as the plain kernel."""
    def run(lowering, a, b):
        if type(a) is np.ndarray and a.dtype == _F64 and \
                (type(b) is float or (type(b) is np.ndarray and b.shape == a.shape)):
            return ufunc(a, b, out=a)
        return ufunc(a, b)
    return run


def _fold(ufunc, args):
    out = args[0]
    for a in args[1:]:
        out = ufunc(out, a)
    return out


def _window_kernel(node: ir.Temporal, apply: Callable, kind: str) -> Callable:
    """The min/max window of ``node`` (see the module docstring); anything but a float64 array goes
    through the chain."""
    lo, hi, future = node.interval.lo, node.interval.hi, node.future
    ufunc, identity = (np.minimum, math.inf) if kind == "min" else (np.maximum, -math.inf)
    length = math.inf if hi is None else hi - lo + 1

    def run(lowering, x):
        if type(x) is not np.ndarray or x.dtype != _F64 or not x.ndim:
            return apply(lowering, node, x)
        n = x.shape[-1]
        if lo >= n:
            return np.full(x.shape, identity)
        out = np.empty(x.shape)
        if future:   # y[k] reads x[k+lo:]; the last lo samples read nothing
            src, dst, rest = x[..., lo:], out[..., :n - lo], out[..., n - lo:]
        else:        # y[k] reads x[:k-lo+1]; the first lo samples read nothing
            src, dst, rest = x[..., :n - lo], out[..., lo:], out[..., :lo]
        if length >= n - lo:   # every window reaches the end (start) of the trace
            if future:
                ufunc.accumulate(src[..., ::-1], axis=-1, out=dst[..., ::-1])
            else:
                ufunc.accumulate(src, axis=-1, out=dst)
        else:
            sliding_window(src, length, kind, future, out=dst)
        rest.fill(identity)
        return out
    return run


def rule_of(node: ir.Node) -> Callable:
    """The ``apply_X`` rule of :class:`stlc.lowering.Lowering` for ``node``'s class, found through the
    MRO as ``Lowering.lower`` finds ``lower_X``: ``rule(lowering, node, *operand_values)``."""
    for cls in type(node).__mro__:
        rule = getattr(Lowering, "apply_" + cls.__name__, None)
        if rule is not None:
            return rule
    raise TypeError(f"no lowering rule for {type(node).__name__}")  # pragma: no cover - tests cover every class
