r"""Interval robustness of the samples not final yet (RoSI), and eager verdicts.

After ``j`` samples, the value of sample ``k`` is final once ``k + latency < j``. For a pending ``k``
the final value still depends on samples the monitor has not seen, and on where the trace ends.
:func:`pending_intervals` gives, for each pending ``k``, an interval ``[lo, hi]`` that contains the final
value (what :meth:`OnlineMonitor.finish` would return, or a later update) for *every* continuation of
the trace: any values of the signals, any length. stlc's signals are unbounded (the language declares no
ranges), so an unseen sample can make a predicate anything in ``[-inf, +inf]``: that is the honest range,
and the interval is as tight as the data seen allows under it. ``lo > 0`` means satisfied and ``hi < 0``
violated, whatever comes next (the eager verdict).

How: the same lowering as offline (:class:`stlc.lowering.Lowering` under the standard semantics) over
:class:`IntervalOps`, whose arrays are pairs of rows ``(lo, hi)``. Robustness is monotone in each
operand of ``min``/``max``, of the windows and of ``until``/``since``, so those act on each row; ``not``
swaps and negates the rows; ``iff`` (``-|a - b|``) takes the interval of ``a - b``. The leaves are the
sub-formulas that are final at once (latency 0: predicates and past formulas over them), whose values
the monitor records for the last ``W`` samples. Every node's value at a sample ``>= j`` is unknown,
``[-inf, +inf]``: that covers both an unseen sample and a trace that ends before it (a clipped window
reads the identity, an infinity); it is what :meth:`IntervalOps.shift` fills in past the right end. At
the left end it fills the window's identity when the record starts at sample 0 (clipped, as offline),
else ``[-inf, +inf]`` (data no longer held: sound, only wider). ``W = latency + history`` above the
leaves keeps every pending interval as tight as the whole trace would; an unbounded past window above
a delayed node is capped at ``W = 2 latency + 64`` samples.

:func:`pending_intervals` is the definition, written for clarity (the generic padded scans, the
memoised walk, the record converted whole on each call). The monitor asks
:class:`stlc.online.pending.PendingIntervals`, which returns the same list at a fraction of the cost
(the new rows only, a planned walk, the numpy monitor's window and until kernels); the tests compare
the two after every sample. The per-sample update only appends one tuple of the leaves' values.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from ..lowering import ArrayOps, Lowering
from ..monitor import sliding_extremum
from ..semantics import Standard

INF = math.inf
HISTORY_CAP = 64


class IntervalOps(ArrayOps):
    """Arrays of shape ``(2, n)``: row 0 the lower bounds, row 1 the upper bounds, over the recorded
    samples; ``at_start`` says whether sample 0 of the arrays is sample 0 of the trace."""

    name = "interval"

    def __init__(self, n: int, at_start: bool):
        super().__init__(n)
        self.at_start = at_start

    def unknown(self, width: int) -> np.ndarray:
        out = np.empty((2, width))
        out[0] = -INF
        out[1] = INF
        return out

    def full(self, value):
        return np.full((2, self.n), float(value))

    def broadcast(self, x):
        if np.ndim(x) == 0:
            return self.full(x)
        return x

    def shift(self, x, k, fill):
        """``y[i] = x[i + k]``; past the right end unknown, before the left end ``fill`` (the
        operator's identity) if the arrays start the trace, else unknown."""
        x = self.broadcast(x)
        if k == 0:
            return x
        out = self.unknown(self.n)
        m = min(abs(k), self.n)
        if k > 0:
            out[:, :self.n - m] = x[:, m:]
        else:
            out[:, m:] = x[:, :self.n - m]
            if self.at_start:
                out[:, :m] = fill
        return out

    # The generic scans stop at the arrays' ends, where the trace ends offline; here every window that
    # reaches past the right end reads unknown values, so pad the arrays first (unknown on the right;
    # on the left the identity at the trace's start, else unknown) and cut the result back.
    def scan(self, x, op, identity, reverse):
        if reverse:
            return self._padded(x, 0, 1, identity, lambda ops, y: ArrayOps.scan(ops, y, op, identity, True))
        return self._padded(x, 0 if self.at_start else 1, 0, identity,
                            lambda ops, y: ArrayOps.scan(ops, y, op, identity, False))

    def sliding(self, x, length, op, identity, future):
        left, right = (0, length - 1) if future else (length - 1, 0)
        ufunc = {self.minimum: np.minimum, self.maximum: np.maximum}.get(op)
        if ufunc is None:
            return self._padded(x, left, right, identity,
                                lambda ops, y: ArrayOps.sliding(ops, y, length, op, identity, future))

        def run(ops, y):   # O(n) per row (van Herk / Gil-Werman), the padding keeps it off the ends
            if future:
                return sliding_extremum(y, length, ufunc, identity)
            return sliding_extremum(y[:, ::-1], length, ufunc, identity)[:, ::-1]
        return self._padded(x, left, right, identity, run)

    def clamp_scan(self, f, g, future):
        """The until/since recurrence composed past the arrays' end: one unknown sample there stands for
        every continuation (a composition of clamp maps is a clamp map, any of which it covers)."""
        left, right = (0, 1) if future else (0 if self.at_start else 1, 0)
        f, g = self.broadcast(f), self.broadcast(g)
        if not left and not right:
            return ArrayOps.clamp_scan(self, f, g, future)
        pad = IntervalOps(self.n + left + right, self.at_start)
        fp = np.concatenate([self.unknown(left), f, self.unknown(right)], axis=1)
        gp = np.concatenate([self.unknown(left), g, self.unknown(right)], axis=1)
        return ArrayOps.clamp_scan(pad, fp, gp, future)[:, left:left + self.n]

    def _padded(self, x, left: int, right: int, identity: float, run):
        x = self.broadcast(x)
        if not left and not right:
            return run(self, x)
        head = np.full((2, left), identity) if self.at_start else self.unknown(left)
        y = np.concatenate([head, x, self.unknown(right)], axis=1)
        out = run(IntervalOps(self.n + left + right, self.at_start), y)
        return out[:, left:left + self.n]

    def neg(self, a):
        if np.ndim(a) == 0:
            return -a
        return -a[::-1]

    def minimum(self, a, b):
        return np.minimum(self.broadcast(a), self.broadcast(b))

    def maximum(self, a, b):
        return np.maximum(self.broadcast(a), self.broadcast(b))

    def difference(self, a, b):
        """``a - b`` (``0`` for equal infinities, as offline): ``[a_lo - b_hi, a_hi - b_lo]``, the
        rule being increasing in ``a`` and decreasing in ``b``."""
        a, b = self.broadcast(a), self.broadcast(b)

        def diff(x, y):
            with np.errstate(invalid="ignore"):
                return np.where(np.equal(x, y), 0.0, np.subtract(x, y))
        return np.stack([diff(a[0], b[1]), diff(a[1], b[0])])

    def neg_abs_difference(self, a, b):
        """``-|a - b|``: at most ``0`` if ``[lo, hi]`` of ``a - b`` holds ``0``, else ``-min(|lo|, |hi|)``;
        at least ``-max(|lo|, |hi|)``."""
        d = self.difference(a, b)
        mag_lo, mag_hi = np.abs(d[0]), np.abs(d[1])
        straddles = (d[0] <= 0) & (d[1] >= 0)
        return np.stack([-np.maximum(mag_lo, mag_hi), np.where(straddles, 0.0, -np.minimum(mag_lo, mag_hi))])


def leaves_of(top) -> list:
    """The stream nodes final at once that a delayed node reads: what the monitor records."""
    out, seen = [], set()
    for n in _walk(top):
        if n.latency > 0:
            for c in n.children:
                if c.latency == 0 and c.index not in seen:
                    seen.add(c.index)
                    out.append(c)
    return out


def record_length(top) -> int:
    """``W``: the top's latency plus the history its delayed nodes read above the leaves (capped)."""
    memo: dict[int, float] = {}
    for n in _walk_post(top):
        if n.latency == 0:
            memo[n.index] = 0.0
            continue
        inner = max(memo[c.index] for c in n.children)
        f = n.formula
        if n.kind == "temporal" and not f.future:
            hi = f.interval.hi
            inner = INF if hi is None else inner + hi
        memo[n.index] = inner
    history = memo[top.index]
    if not math.isfinite(history):
        history = top.latency + HISTORY_CAP
    return max(1, top.latency + int(history) + 1)


def pending_intervals(formula, leaves, rows, seen: int, latency: int) -> list[tuple[int, float, float]]:
    """``(k, lo, hi)`` for every pending sample ``k`` (``seen - latency <= k < seen``), from ``rows``:
    the leaves' values of the last ``len(rows)`` samples, oldest first (see the module doc)."""
    if latency == 0 or seen == 0:
        return []
    m = len(rows)
    ops = IntervalOps(m, at_start=(seen == m))
    low = Lowering(ops, Standard(), {})
    values = np.asarray(rows, dtype=float).reshape(m, len(leaves)).T
    for leaf, row in zip(leaves, values):
        low.memo[leaf.formula] = np.stack([row, row])
    top: Any = ops.broadcast(low.lower(formula))
    first = max(0, seen - latency)
    return [(k, float(top[0, k - (seen - m)]), float(top[1, k - (seen - m)])) for k in range(first, seen)]


def _walk(top):
    seen, stack = set(), [top]
    while stack:
        n = stack.pop()
        if n.index in seen:
            continue
        seen.add(n.index)
        yield n
        stack.extend(n.children)


def _walk_post(top):
    return sorted(_walk(top), key=lambda n: n.index)   # StreamNode.index is post-order
