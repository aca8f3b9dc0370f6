"""The numpy reference monitor: robustness at every sample of a recorded trace.

It is the reference backend: the other backends are tested against it. Sliding minima and maxima use
the van Herk / Gil-Werman algorithm (``O(n)`` whatever the window: scipy.ndimage's filters where scipy
is installed, else the three vectorised passes of :func:`sliding_extremum`), unbounded windows
``np.minimum.accumulate``, and ``until``/``since`` the associative scan of :mod:`stlc.lowering` in
place (``O(n log min(n, w))`` for a window of ``w`` samples, vectorised); under
:class:`~stlc.semantics.LogSumExp` the Moebius-map scan of :mod:`stlc.smooth_until` (``O(n log n)``).
:func:`robustness_signal` walks the formula through the memo (its values feed :func:`culprit`);
:mod:`stlc.evaluator` runs the same rules from a plan made once per spec.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Mapping, Optional, Sequence

import numpy as np

from . import ir
from .diagnostics import Diagnostic, TraceError
from .lowering import INF, ArrayOps, Lowering
from .semantics import Semantics, Standard
from .smooth_until import smooth_until_scan, smooth_until_window

try:   # scipy is optional for the monitor: without it, the numpy van Herk below
    from scipy import ndimage as _ndimage
except ImportError:  # pragma: no cover - scipy is in the lock
    _ndimage = None


class NumpyOps(ArrayOps):
    name = "numpy"

    # Time is the last axis: a signal is (N,), or (B, N) for a batch of B traces evaluated at once.
    def full(self, value):
        return np.full(self.n, float(value))

    def broadcast(self, x):
        if type(x) is np.ndarray and x.ndim:   # the common case, kept cheap
            return x
        if np.ndim(x) == 0:
            return np.full(self.n, float(x))
        return x

    def shift(self, x, k, fill):
        x = self.broadcast(x)
        if k == 0:
            return x
        out = np.empty(x.shape, dtype=np.result_type(x, np.float64))
        m = abs(k)
        if m >= self.n:
            out.fill(fill)
        elif k > 0:
            out[..., :-k] = x[..., k:]
            out[..., -k:] = fill
        else:
            out[..., m:] = x[..., :k]
            out[..., :m] = fill
        return out

    def minimum(self, a, b):
        return np.minimum(a, b)

    def maximum(self, a, b):
        return np.maximum(a, b)

    def logaddexp(self, a, b):
        return np.logaddexp(a, b)

    def abs(self, a):
        return np.abs(a)

    def sqrt(self, a):
        with np.errstate(invalid="ignore"):
            return np.sqrt(a)

    def div(self, a, b):
        """``a / b``, undefined (NaN, then error E402) where ``b == 0``: a robustness of ``+-inf``
        from a zero denominator would read as "satisfied" or "violated" without meaning either."""
        with np.errstate(divide="ignore", invalid="ignore"):
            return np.where(np.equal(b, 0.0), np.nan, np.true_divide(a, b))

    def pow(self, a, k):
        with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
            return super().pow(np.asarray(a, dtype=float), k)

    def difference(self, a, b):
        with np.errstate(invalid="ignore"):
            d = np.subtract(a, b)
        return np.where(np.equal(a, b), 0.0, d)

    def scan(self, x, op, identity, reverse):
        ufunc = {self.minimum: np.minimum, self.maximum: np.maximum, self.logaddexp: np.logaddexp}.get(op)
        if ufunc is None:
            return super().scan(x, op, identity, reverse)
        x = self.broadcast(x)
        if reverse:
            return ufunc.accumulate(x[..., ::-1], axis=-1)[..., ::-1]
        return ufunc.accumulate(x, axis=-1)

    def sliding(self, x, length, op, identity, future):
        ufunc = {self.minimum: np.minimum, self.maximum: np.maximum}.get(op)
        if ufunc is None or length >= self.n:
            return super().sliding(x, length, op, identity, future)
        x = self.broadcast(x)
        if not future:
            return sliding_extremum(x[..., ::-1], length, ufunc, identity)[..., ::-1]
        return sliding_extremum(x, length, ufunc, identity)

    def window_extremum(self, x, lo, hi, kind, future):
        """Min or max over ``[k+lo, k+hi]`` (``future``) or ``[k-hi, k-lo]``: the generic
        :meth:`ArrayOps.window_reduce` with its two numpy cases inlined -- ``accumulate`` for a window
        as long as the trace, scipy's van Herk filter (:func:`sliding_extremum`'s values) otherwise."""
        ufunc, identity = (np.minimum, INF) if kind == "min" else (np.maximum, -INF)
        x = self.broadcast(x)
        if hi is None or hi - lo + 1 >= self.n:
            inner = ufunc.accumulate(x[..., ::-1], axis=-1)[..., ::-1] if future else ufunc.accumulate(x, axis=-1)
        else:
            inner = sliding_window(x, hi - lo + 1, kind, future)
        return self.shift(inner, lo if future else -lo, identity) if lo else inner

    def clamp_scan(self, f, g, future, length=None):
        """:meth:`ArrayOps.clamp_scan` in place on two buffers (the same operations, in the same
        order, without the shifted copies). With ``length``, only the doublings that cover a window of
        ``length`` samples: by the lattice identity of :meth:`clamp_window`,
        ``min(max_{[k, k+L-1]} g, h_k o ... o h_{k+M-1}(-inf))`` is the same for every ``M >= L``."""
        f, g = self.broadcast(f), self.broadcast(g)
        if f.shape == g.shape:
            a, b = np.array(g, dtype=np.float64), np.array(f, dtype=np.float64)
        else:
            a, b = (np.array(v, dtype=np.float64) for v in np.broadcast_arrays(g, f))
        av, bv = (a, b) if future else (a[..., ::-1], b[..., ::-1])   # a since is an until in reversed time
        n, limit, size = self.n, self.n if length is None else min(self.n, length), 1
        while size < limit:
            # past the trace the maps are the identity (-inf, +inf): samples n-size.. keep their values
            head = np.minimum(bv[..., :n - size], av[..., size:])
            np.maximum(av[..., :n - size], head, out=av[..., :n - size])
            size *= 2
            if size < limit:
                np.minimum(bv[..., :n - size // 2], bv[..., size // 2:], out=bv[..., :n - size // 2])
        return a

    def clamp_window(self, f, g, length, future):
        return self.minimum(self.window_extremum(g, 0, length - 1, "max", future),
                            self.clamp_scan(f, g, future, length))

    def moebius_scan(self, f, g, semantics, future):
        """Smooth unbounded until: the Moebius-map doubling scan of :mod:`stlc.smooth_until`
        (vectorised, float64), the same code the torch backend runs. :meth:`recurrence` is the
        sequential loop it is tested against."""
        return smooth_until_scan(*self._float64(f, g), semantics.k, future)

    def moebius_window(self, f, g, semantics, length, future):
        return smooth_until_window(*self._float64(f, g), semantics.k, length, future)

    def _float64(self, f, g):
        """``f`` and ``g`` as float64 arrays of one shape (a trace, or a batch of them)."""
        return np.broadcast_arrays(np.asarray(self.broadcast(f), dtype=np.float64),
                                   np.asarray(self.broadcast(g), dtype=np.float64))

    def recurrence(self, f, g, semantics, future):
        """``U(k) = disj(g_k, conj(f_k, U(k+-1)))``, one sample at a time: the reference for
        :meth:`moebius_scan` (``n`` sequential Python steps)."""
        f, g = np.broadcast_arrays(self.broadcast(f), self.broadcast(g))
        out = np.empty(f.shape)
        order = range(self.n - 1, -1, -1) if future else range(self.n)
        previous = -INF
        for i in order:
            previous = semantics.disj2(self, g[..., i], semantics.conj2(self, f[..., i], previous))
            out[..., i] = previous
        return out


def sliding_window(x: np.ndarray, w: int, kind: str, future: bool, out=None) -> np.ndarray:
    """Min or max (``kind``) over ``[k, k+w-1]`` (``future``) or ``[k-w+1, k]``, clipped to the trace,
    on the last axis. scipy's ``minimum_filter1d``/``maximum_filter1d`` (van Herk / Gil-Werman in C,
    about twice as fast as :func:`sliding_extremum`) where scipy is installed: a min or max is one of
    its operands, so both give the same values; the window is placed by ``origin`` (scipy centres a
    size-``w`` filter at ``w // 2``) and the clipped part reads the identity ``cval``. ``out``: a
    float64 array of ``x``'s shape (a view is fine) to write into, returned."""
    ufunc, identity = (np.minimum, INF) if kind == "min" else (np.maximum, -INF)
    if _ndimage is None:
        y = sliding_extremum(x, w, ufunc, identity) if future else \
            sliding_extremum(x[..., ::-1], w, ufunc, identity)[..., ::-1]
        if out is None:
            return y
        out[...] = y
        return out
    filter1d = _ndimage.minimum_filter1d if kind == "min" else _ndimage.maximum_filter1d
    return filter1d(x, w, axis=-1, output=out, mode="constant", cval=identity,
                    origin=-(w // 2) if future else (w - 1) // 2)


def sliding_extremum(x: np.ndarray, w: int, ufunc, identity: float) -> np.ndarray:
    """``y[i] = ufunc.reduce(x[i : i + w])`` clipped at the end, in ``O(n)`` (van Herk / Gil-Werman).

    Pad to whole blocks of ``w``; within each block take the suffix scan ``S`` and the prefix scan ``P``;
    then the window starting at ``i`` spans the tail of one block and the head of the next, so
    ``y[i] = ufunc(S[i], P[i + w - 1])``.
    """
    n, batch = x.shape[-1], x.shape[:-1]    # time on the last axis
    blocks = -(-n // w) + 1
    padded = np.full((*batch, blocks * w), identity)
    padded[..., :n] = x
    grid = padded.reshape(*batch, blocks, w)
    prefix = ufunc.accumulate(grid, axis=-1).reshape(*batch, blocks * w)
    suffix = ufunc.accumulate(grid[..., ::-1], axis=-1)[..., ::-1].reshape(*batch, blocks * w)
    return ufunc(suffix[..., :n], prefix[..., w - 1:w - 1 + n])


class NumpyLowering(Lowering):
    """The numpy lowering; it also checks every term for NaN, naming the term and the first time."""

    def __init__(self, ops, semantics, signals, params=(), functions=(), dt: float = 1.0, t0: float = 0.0):
        super().__init__(ops, semantics, signals, params, functions)
        self.dt, self.t0 = dt, t0
        self.nan_diagnostics: list[Diagnostic] = []

    def lower(self, node):
        fresh = node not in self.memo
        value = super().lower(node)
        if fresh and isinstance(node, ir.Term) and not isinstance(node, LEAF_TERMS):
            diagnostic = nan_origin(node, self.memo, self.t0, self.dt)
            if diagnostic is not None:
                self.nan_diagnostics.append(diagnostic)
        return value


LEAF_TERMS = (ir.SignalRef, ir.Const, ir.ParamRef)


def nan_origin(node: ir.Term, memo: Mapping[ir.Node, object], t0: float, dt: float) -> Optional[Diagnostic]:
    """E402 if term ``node``'s value (in ``memo``, beside its operands') is NaN somewhere while no
    operand is: the term where the NaN arises, at its first sample. ``None`` otherwise."""
    value = memo[node]
    bad = np.isnan(value)
    if not np.any(bad) or any(np.any(np.isnan(memo[c])) for c in node.children() if c in memo):
        return None
    where = np.unravel_index(int(np.argmax(bad)), np.shape(bad)) if np.ndim(bad) else ()
    k = int(where[-1]) if where else 0
    operands = [memo[c] for c in node.children() if c in memo]
    at_k = [float(np.broadcast_to(v, np.shape(bad))[where]) for v in operands]
    return undefined_term(node, at_k, k, t0 + k * dt)


def undefined_term(node: ir.Term, operands: Sequence[float], k: int, t: float) -> Diagnostic:
    """E402: term ``node`` is undefined at sample ``k`` (time ``t``), given its operands' values
    there; says which operation failed. The online monitor reports through this too."""
    zero_denominator = (isinstance(node, ir.BinOp) and node.op == "/" and operands[1] == 0) or \
        (isinstance(node, ir.Pow) and node.exponent < 0 and operands[0] == 0)
    if zero_denominator:
        what = "division by zero"
    elif isinstance(node, ir.Call) and node.func == "sqrt":
        what = f"square root of a negative number ({operands[0]:g})"
    else:
        what = "this term is undefined (NaN)"
    return Diagnostic("E402", f"{what} at t = {t:g} s (sample {k})", node.span,
                      "guard the operation, e.g. sqrt(max(x, 0)) or a denominator kept away from 0")


def robustness_signal(formula: ir.Formula, signals: Mapping[str, np.ndarray], dt: float,
                      semantics: Semantics = Standard(), params: Mapping[str, float] = (),
                      functions: Mapping[str, Callable] = (), sources=None, *,
                      n: Optional[int] = None, t0: float = 0.0, batch: tuple = ()) -> tuple[np.ndarray, NumpyLowering]:
    """Robustness of a *discretised* core formula at every sample, and the lowering (its memo holds
    every sub-formula's signal, which :func:`culprit` reads). ``n``, the number of samples, defaults
    to the signals' length (1 without signals): pass it for a formula that reads no signal. Signals
    of shape ``(B, N)`` are ``B`` traces evaluated at once (time on the last axis); the result is then
    ``(B, N)`` (``batch`` gives ``(B,)`` for a formula that reads no signal)."""
    arrays = {k: np.asarray(v, dtype=float) for k, v in signals.items()}
    if n is None:
        n = next(iter(arrays.values())).shape[-1] if arrays else 1
    batch = np.broadcast_shapes(batch, *(a.shape[:-1] for a in arrays.values()))
    lowering = NumpyLowering(NumpyOps(n), semantics, arrays, params, functions, dt, t0)
    with np.errstate(invalid="ignore", over="ignore"):
        rho = np.asarray(lowering.lower(formula), dtype=float)
    rho = np.broadcast_to(rho, (*batch, n)) + 0.0  # a copy, and no -0.0 from 'not' of a zero
    if lowering.nan_diagnostics:
        raise TraceError(lowering.nan_diagnostics, sources)
    bad = np.flatnonzero(np.isnan(rho))
    if bad.size:  # a safety net: every NaN should have been traced to a term above
        raise TraceError([Diagnostic("E404", f"the robustness is undefined (NaN) at sample {int(bad[0])}",
                                     formula.span)], sources)
    return rho, lowering


@dataclass(frozen=True)
class Culprit:
    """The atom (or empty window) and the time that decide a robustness value."""

    node: ir.Node
    sample: int
    value: float

    def time(self, dt: float, t0: float = 0.0) -> float:
        """The culprit's time on the trace's own clock (its first sample at ``t0``)."""
        return round(t0 + self.sample * dt, 12) + 0.0

    def describe(self, dt: float, t0: float = 0.0, limit: int = 200) -> str:
        """One line: the atom (printed in at most about ``limit`` characters), its time and value."""
        from .printer import print_formula

        where = f"t = {self.time(dt, t0):g} s"
        text = print_formula(self.node, dt, limit)
        if isinstance(self.node, ir.Temporal):
            why = "the trace ends" if self.node.future else "before the trace starts"
            return f"{text} has an empty window at {where} ({why})"
        return f"{text} at {where} (robustness {self.value + 0.0:g})"


def culprit(node: ir.Node, k: int, lowering: Lowering) -> Optional[Culprit]:
    """Walk down from ``node`` at sample ``k`` to the atom whose value equals the result (standard
    semantics: every min/max returns one of its arguments)."""
    memo = lowering.memo
    n = lowering.ops.n

    def value(x, i):
        v = memo[x]
        return float(v[i]) if np.ndim(v) else float(v)

    def first(indices, child, target):
        for i in indices:
            if 0 <= i < n and value(child, i) == target:
                return i
        return None

    while True:
        target = value(node, k)
        if isinstance(node, (ir.Predicate, ir.BoolConst, ir.Iff)):
            return Culprit(node, k, target)
        if isinstance(node, ir.Not):
            node = node.arg
            continue
        if isinstance(node, (ir.And, ir.Or)):
            nxt = next((a for a in node.args if value(a, k) == target), None)
            if nxt is None:
                return Culprit(node, k, target)
            node = nxt
            continue
        if isinstance(node, (ir.Always, ir.Eventually, ir.Historically, ir.Once)):
            lo, hi = node.interval.lo, node.interval.hi
            span = range(k + lo, n if hi is None else min(n, k + hi + 1)) if node.future else \
                range(k - lo, -1 if hi is None else max(-1, k - hi - 1), -1)
            i = first(span, node.arg, target)
            if i is None:
                return Culprit(node, k, target)
            node, k = node.arg, i
            continue
        if isinstance(node, (ir.Until, ir.Since)):
            lo, hi = node.interval.lo, node.interval.hi
            step = 1 if node.future else -1
            last = (n - 1 if hi is None else min(n - 1, k + hi)) if node.future else (0 if hi is None else max(0, k - hi))
            found = None
            for kp in range(k + step * lo, last + step, step):
                if not 0 <= kp < n:
                    break
                if value(node.rhs, kp) == target:
                    found = (node.rhs, kp)
                    break
                between = range(k, kp, step) if node.future else range(k, kp, step)
                j = first(between, node.lhs, target)
                if j is not None and value(node.rhs, kp) >= target:
                    found = (node.lhs, j)
                    break
            if found is None:
                return Culprit(node, k, target)
            node, k = found
            continue
        return Culprit(node, k, target)
