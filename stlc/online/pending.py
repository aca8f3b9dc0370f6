r"""The pending intervals (RoSI) of one monitor, cheap to ask for after every sample.

:func:`stlc.online.intervals.pending_intervals` is the definition: the interval lowering of the
formula over the leaves' values of the last ``W`` samples (the monitor's record), read at the pending
samples. :class:`PendingIntervals` returns exactly its list, with the per-call work cut to what
depends on the new samples and to the array work itself:

* the leaves' values are kept in a numpy buffer of ``2 W`` columns; a call converts only the rows
  recorded since the last call (the record is a deque of tuples, one per sample), and moves the columns still
  in the record to the front when the buffer is full (amortised ``O(1)`` per sample);
* the lowering's steps (each distinct node, children first) are planned once;
* the windows and until run on both rows at once with the numpy monitor's kernels instead of the
  generic padded scans (:class:`FastIntervalOps`, the same values);
* the answer is read off the top's two rows with one ``tolist`` each.

So a call costs ``O(W)`` numpy work in a few dozen array operations, plus ``O(latency)`` to build
the list it returns.
"""

from __future__ import annotations

from collections.abc import Sequence
from itertools import islice

import numpy as np

from .. import ir
from ..evaluator import WINDOWS, rule_of
from ..lowering import Lowering, operands
from ..monitor import NumpyOps, sliding_window
from ..semantics import Standard
from .intervals import IntervalOps

STANDARD = Standard()
INF = float("inf")


class FastIntervalOps(IntervalOps):
    r""":class:`IntervalOps` with its min/max windows and until/since on the numpy monitor's kernels.

    :class:`IntervalOps` pads an array with unknown samples ``[-inf, +inf]`` and runs the generic
    scan. For a min window the padding is the identity (``+inf``) on the upper row and absorbing
    (``-inf``) on the lower one (a max window the other way round), so: the window clipped at the
    ends (identity outside: scipy's filter, or ``accumulate``) on both rows, then the absorbing value
    on the absorbing row wherever the window reaches a padded sample (:meth:`window_extremum`; an
    unbounded past window where the record does not start the trace: the whole row). Until/since:
    the clamp maps composed in place on both rows (:meth:`stlc.monitor.NumpyOps.clamp_scan`; a
    bounded until composes only the doublings its window needs, by the lattice identity there),
    over the same padding."""

    def broadcast(self, x):
        if type(x) is np.ndarray and x.ndim == 2:   # the common case, kept cheap
            return x
        return super().broadcast(x)

    def window_extremum(self, x, lo, hi, kind, future):
        """A bounded window evaluated on the part of ``x`` it reads, straight into the result (as
        :func:`stlc.evaluator.standard_kernel`'s windows): the window ``[k+lo, k+hi]`` reads an
        unknown sample iff ``k + hi >= n`` (the last ``hi`` samples: absorbing on the absorbing
        row), and nothing but unknowns iff ``k + lo >= n`` (there the other row is the identity);
        mirrored for a past window, whose first ``hi`` samples read before the record (absorbing
        unless the record starts the trace) and first ``lo`` nothing (the identity). A window as
        long as the part it reads is a suffix (prefix) ``accumulate``, else scipy's filter."""
        if hi is None:
            return super().window_extremum(x, lo, hi, kind, future)
        x, n = self.broadcast(x), self.n
        identity = INF if kind == "min" else -INF
        out = np.empty((2, n))
        cut = min(lo, n)
        if not cut:
            src, dst, rest = x, out, None
        elif future:
            src, dst, rest = x[:, cut:], out[:, :n - cut], out[:, n - cut:]
        else:
            src, dst, rest = x[:, :n - cut], out[:, cut:], out[:, :cut]
        if n - cut <= hi - lo + 1:   # every window reaches the record's end (start): a suffix (prefix) scan
            ufunc = np.minimum if kind == "min" else np.maximum
            if future:
                ufunc.accumulate(src[:, ::-1], axis=-1, out=dst[:, ::-1])
            else:
                ufunc.accumulate(src, axis=-1, out=dst)
        else:
            sliding_window(src, hi - lo + 1, kind, future, out=dst)
        if rest is not None:
            rest.fill(identity)
        absorbing = out[0 if kind == "min" else 1]
        reach = min(hi, n)
        if future:
            absorbing[n - reach:] = -identity
        elif not self.at_start:
            absorbing[:reach] = -identity
        return out

    def scan(self, x, op, identity, reverse):
        ufunc = {self.minimum: np.minimum, self.maximum: np.maximum}.get(op)
        if ufunc is None or reverse:   # an unbounded future window is never online (E601)
            return super().scan(x, op, identity, reverse)
        out = ufunc.accumulate(self.broadcast(x), axis=-1)
        if not self.at_start:
            out[0 if ufunc is np.minimum else 1] = -identity
        return out

    def clamp_scan(self, f, g, future, length=None):
        left, right = (0, 1) if future else (0 if self.at_start else 1, 0)
        f, g = self.broadcast(f), self.broadcast(g)
        if left or right:
            f = np.concatenate([self.unknown(left), f, self.unknown(right)], axis=1)
            g = np.concatenate([self.unknown(left), g, self.unknown(right)], axis=1)
        return NumpyOps(self.n + left + right).clamp_scan(f, g, future, length)[:, left:left + self.n]

    def clamp_window(self, f, g, length, future):
        return self.minimum(self.window_extremum(g, 0, length - 1, "max", future),
                            self.clamp_scan(f, g, future, length))


class PendingIntervals:
    """``self(rows, seen, latency)``: what ``pending_intervals(formula, leaves, rows, seen,
    latency)`` returns, for one monitor's record ``rows`` (a deque of at most ``width`` tuples)."""

    def __init__(self, formula: ir.Formula, leaves: Sequence, width: int):
        self._n_leaves = len(leaves)
        # each leaf's intervals [v, v] (exact: final at once), (2, samples); the kernels never
        # write into their operands, so the steps read views of them
        self._buffers = [np.empty((2, 2 * width)) for _ in leaves]
        self._views = [memoryview(b) for b in self._buffers]   # a sample's two writes without numpy's indexing
        self._end = 0          # columns filled
        self._seen = 0         # samples converted into the buffer
        slot = {leaf.formula: i for i, leaf in enumerate(leaves)}
        self._steps: list[tuple[int, object, ir.Node, tuple[int, ...]]] = []
        self._slots = len(slot)
        self._lowering: tuple = (None, None)   # ((m, at_start), the Lowering over FastIntervalOps)
        self.width = width
        self._stamps: tuple = (0, [], None)   # (first k, [t0 + k dt from there], (t0, dt))
        if leaves:   # else the formula is final at once (latency 0): nothing is ever pending
            self._plan(formula, slot)
            self._root = slot[formula]

    def _plan(self, node: ir.Node, slot: dict) -> None:
        """Every distinct node above the leaves, children first, with its rule and operand slots."""
        if node in slot:
            return
        kids = operands(node)
        for kid in kids:
            self._plan(kid, slot)
        slot[node] = self._slots
        self._slots += 1
        rule = rule_of(node)
        if isinstance(node, (ir.And, ir.Or)) and len(kids) == 2:   # min/max, row by row (monotone)
            rule = _pair_rule(np.minimum if isinstance(node, ir.And) else np.maximum)
        elif type(node) in WINDOWS:   # what the standard semantics' window calls
            rule = _window_rule(node.interval.lo, node.interval.hi, WINDOWS[type(node)], node.future)
        self._steps.append((slot[node], rule, node, tuple(slot[k] for k in kids)))

    def __call__(self, rows, seen: int, latency: int, t0: float | None = None,
                 dt: float = 1.0) -> list[tuple[float, float, float]]:
        """``(k, lo, hi)`` for each pending ``k``; with ``t0``, ``(t0 + k dt, lo, hi)`` (the same
        floats as the monitor's ``time_of(k)``: one product and one sum each)."""
        if latency == 0 or seen == 0:
            return []
        m = len(rows)
        values: list = self._columns(rows, seen, m) + [None] * (self._slots - self._n_leaves)
        key = (m, seen == m)
        if self._lowering[0] != key:   # the ops keep no state but the length and the start flag
            self._lowering = key, Lowering(FastIntervalOps(m, at_start=key[1]), STANDARD, {})
        low = self._lowering[1]
        for i, rule, node, kids in self._steps:   # the walk's rules on the same values
            if len(kids) == 1:
                values[i] = rule(low, node, values[kids[0]])
            elif len(kids) == 2:
                values[i] = rule(low, node, values[kids[0]], values[kids[1]])
            else:
                values[i] = rule(low, node, *[values[k] for k in kids])
        top = low.ops.broadcast(values[self._root])
        first = max(0, seen - latency)
        lo, hi = top[:, first - (seen - m):].tolist()
        labels = range(first, seen) if t0 is None else self._times(first, seen, t0, dt)
        return list(zip(labels, lo, hi))

    def _times(self, first: int, seen: int, t0: float, dt: float) -> list[float]:
        """``[t0 + k dt for k in range(first, seen)]``, sliced from a block of stamps computed once
        per ``2 W`` samples (each one product and one sum, as ``time_of``)."""
        base, stamps, key = self._stamps
        if key != (t0, dt) or first < base or seen > base + len(stamps):
            base = first
            stamps = (t0 + np.arange(base, base + 2 * self.width) * dt).tolist()   # sliced as a list
            self._stamps = base, stamps, (t0, dt)
        return stamps[first - base:seen - base]

    def _columns(self, rows, seen: int, m: int) -> list[np.ndarray]:
        """Each leaf's intervals over the last ``m`` samples, ``(2, m)``, from the new rows only."""
        new = seen - self._seen
        if new < 0 or new > m or self._end < m - new:   # another record, or too much is new: all of it
            self._end = 0
            new = m
        end = self._end
        if new:
            if end + new > 2 * self.width:   # full: move the columns still in the record to the front
                keep = m - new
                for buffer in self._buffers:
                    buffer[:, :keep] = buffer[:, end - keep:end]
                end = keep
            if new == 1:   # the common case, a call per sample
                for view, value in zip(self._views, rows[-1]):
                    view[0, end] = view[1, end] = value
            else:
                tail = list(islice(reversed(rows), new))[::-1]   # the deque's last `new` rows
                values = np.asarray(tail, dtype=float).reshape(new, self._n_leaves).T
                for buffer, row in zip(self._buffers, values):
                    buffer[:, end:end + new] = row
            end = self._end = end + new
        self._seen = seen
        return [buffer[:, end - m:end] for buffer in self._buffers]


def _pair_rule(ufunc):
    """The rule of a two-operand ``and`` (``or``): ``Standard.conj`` (``disj``) is one ``np.minimum``
    (``np.maximum``) of the operands."""
    return lambda lowering, node, a, b: ufunc(a, b)


def _window_rule(lo, hi, kind, future):
    """The rule of a min/max window: ``Standard.window``, which is the ops' ``window_extremum``."""
    return lambda lowering, node, x: lowering.ops.window_extremum(x, lo, hi, kind, future)
