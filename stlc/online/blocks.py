r"""A block of samples at once: the per-sample program's effect, computed node by node with numpy.

:meth:`OnlineMonitor.update_many` feeds ``B`` samples ``j_0 .. j_0 + B - 1``. At step ``j`` the
generated code gives each node ``n`` the value of sample ``j - d(n)`` (``d`` its latency), reading each
child through a delay ring of ``d(n) - d(child)`` steps. :class:`BlockKernel` computes those values for
the ``B`` steps at once, as arrays, and leaves every piece of state -- rings, windows, the sample count
-- exactly as ``B`` calls would, so per-sample updates, further blocks and :meth:`finish` continue
unchanged:

* predicates: the same term source, run once on the columns (numpy's ``+ - *`` and ``abs`` are the
  same IEEE operations as Python's on floats; ``^ k`` the same repeated squaring);
* ``not``/``and``/``or``/``iff``: elementwise ``-``, ``minimum``, ``maximum``, ``-|a - b|``;
* a delay of ``d``: the ring's ``d`` held values, then the block (the ring keeps the last ``d``);
* an inline window (``min``/``max`` over the last ``L`` inputs): the sliding extremum
  (:func:`stlc.monitor.sliding_extremum`) of the window's last ``L - 1`` inputs followed by the block's,
  then the block lists rebuilt from the last inputs (:class:`~stlc.online.windows.InlineWindow`'s
  state is a function of them and of the input count).

Values are identical to the per-sample path (min/max select, the arithmetic is the same). A spec with
an operator that keeps other state (``until``, ``since``, log-sum-exp or realtime windows), a term that
may be undefined (division, roots, externs) or a predicate that is NaN in the block runs the generated
per-sample loop instead (the same results, without a call per sample).
"""

from __future__ import annotations

import numpy as np

from .. import ir
from ..trace import TIME_TOLERANCE
from ..monitor import sliding_extremum
from .codegen import code_object
from .windows import InlineWindow

_SCALAR_ONLY = (" if ", "_sqrt(", "_fmin(", "_fmax(", "_ext_")


def vectorisable(comp) -> bool:
    """Whether :class:`BlockKernel` can run this compiled formula (see the module doc)."""
    if not comp.sem.exact:
        return False
    if any(n.kind == "temporal" and not isinstance(n.op, InlineWindow) for n in comp.order):
        return False
    if any(isinstance(t, ir.Pow) and t.exponent < 0 for t, _ in comp.term_nodes):
        return False
    return not any(s in line for line in comp.term_lines for s in _SCALAR_ONLY)


def numpy_block(mon, j0: int, t0: float, t_prev, times, columns, n: int):
    """``mon.update_many``'s block through its :class:`BlockKernel`, or ``None`` (nothing fed) if a value
    is not a finite number or a time is off the grid: then the per-sample loop finds the sample."""
    try:
        arrays = [np.asarray(columns[s]) for s in mon.signals]
        ts = None if times is None else np.asarray(times)
    except (ValueError, TypeError):
        return None
    if any(a.ndim != 1 or a.dtype.kind not in "iuf" or not np.isfinite(a).all() for a in arrays):
        return None
    first = None
    if ts is not None:
        if ts.dtype.kind not in "iuf":
            return None
        ts = ts.astype(float, copy=False)
        if t_prev is None:
            first = t0 = float(ts[0]) - j0 * mon.dt
        e = ts - t0 - (j0 + np.arange(n)) * mon.dt
        off = mon.dt * TIME_TOLERANCE
        if ((e > off) | (e < -off))[0 if first is None else 1:].any():
            return None
    if not mon._kernel.stale:   # else the windows' true state is the kernel's (see materialise)
        mon._sync()
    values = mon._kernel.run(j0, [a.astype(float, copy=False) for a in arrays], n,
                              mon._record if mon.intervals else None)
    if values is None:
        return None
    mon._set_time(first, float(ts[-1]) if ts is not None else t_prev)
    return mon._stamped(values, j0, t0)


class BlockKernel:
    """Runs blocks for one monitor: ``comp`` its compiler, ``ns`` the generated code's namespace,
    ``rings`` its delay rings by name, ``load`` the generated closure that takes the windows' state
    back from their op objects and sets the sample count."""

    def __init__(self, comp, ns, rings, load):
        self.comp = comp
        # Below this many samples the per-block numpy calls (and the O(window) work of each window)
        # cost more than the generated loop's per-sample statements (measured: bench/online.py).
        self.min_block = 256 + sum(n.op.L for n in comp.order if isinstance(n.op, InlineWindow)) // 4
        self.rings = rings
        self.load = load
        self.terms = code_object("\n".join(comp.term_lines) or "pass", "<stlc.online block terms>")
        self.ns = ns
        self.lazy: dict = {}        # windows whose lists a block has not written yet
        self.count = 0
        self.checked = [p for p in comp.predicates if p not in comp.nan_free]

    def run(self, j0: int, arrays: list, n: int, record=None):
        """Feed ``n`` samples (``arrays``: one float column per signal) from sample ``j0``; returns the
        top node's values that became final, or ``None`` (nothing changed) if a predicate is NaN."""
        comp = self.comp
        env = {comp.signal_vars[s]: a for s, a in zip(comp.signals, arrays)}
        with np.errstate(all="ignore"):
            exec(self.terms, self.ns, env)
        steps = np.arange(j0, j0 + n)
        value: dict[int, np.ndarray] = {}
        for node in comp.order:
            if node.kind in ("pred", "const"):
                value[node.index] = np.broadcast_to(np.asarray(env[node.var], dtype=float), (n,))
        if self.checked and np.isnan(sum(np.asarray(env[v], dtype=float) for v in self.checked)).any():
            return None   # maybe undefined: the per-sample loop finds the sample and the term (E402)
        for node in comp.order:
            if node.kind in ("pred", "const"):
                continue
            args = [self._aligned(c, node.in_latency, value, steps) for c in node.children]
            if node.kind == "not":
                out = -args[0]
            elif node.kind == "and":
                out = args[0]
                for a in args[1:]:
                    out = np.minimum(out, a)
            elif node.kind == "or":
                out = args[0]
                for a in args[1:]:
                    out = np.maximum(out, a)
            elif node.kind == "iff":
                with np.errstate(invalid="ignore"):
                    out = np.where(args[0] == args[1], 0.0, -np.abs(args[0] - args[1]))
            else:
                out = self._window(node, args[0], steps)
            value[node.index] = out
        self._write_rings(value, steps)
        if record is not None and self.leaves:
            record.extend(zip(*(value[leaf.index].tolist() for leaf in self.leaves)))
        self.count = j0 + n
        self.load(self.count, bool(self.lazy))
        top = comp.top
        first = max(0, top.latency - j0)
        return value[top.index][first:].tolist()

    leaves: tuple = ()   # the nodes whose values the monitor records (intervals=True)

    def _aligned(self, child, target: int, value, steps) -> np.ndarray:
        """The child's values delayed by ``target - latency``: step ``j`` reads its value of step
        ``j - d`` (the ring's slot ``j mod d`` for the steps before the block)."""
        d = target - child.latency
        x = value[child.index]
        if not d:
            return x
        ring = self.rings[self.comp.delay_names[(child.index, d)]]
        start = int(steps[0]) % d
        held = np.asarray(ring[start:] + ring[:start], dtype=float)   # steps j0-d .. j0-1, oldest first
        return np.concatenate([held, x])[:len(steps)]

    def _write_rings(self, value, steps) -> None:
        """Each ring's slots ``j mod d`` of the block's last ``d`` steps (from the child's first value on)."""
        end = int(steps[-1]) + 1
        for (ci, d), name in self.comp.delay_names.items():
            ring = self.rings[name]
            c = min(d, len(steps), max(0, end - self.comp.order[ci].latency))
            if not c:
                continue
            vals = value[ci][len(steps) - c:].tolist()
            start = (end - c) % d
            first = min(c, d - start)
            ring[start:start + first] = vals[:first]
            ring[:c - first] = vals[first:]

    def _window(self, node, x: np.ndarray, steps) -> np.ndarray:
        """Push the inputs of the steps ``j >= in_latency`` of the block into the window's state and
        return its outputs (undefined, and unused, at the steps before)."""
        op: InlineWindow = node.op
        valid = x[steps >= node.in_latency]
        m = len(valid)
        out = np.full(len(steps), op.ident)
        if not m:
            return out
        if op.delay_ring:   # a past window [k-b, k-a]: the inputs of a steps ago first
            ring, a = op.delay_ring, op.a
            held = ring[op.dpos:] + ring[:op.dpos]
            both = np.concatenate([np.asarray(held, dtype=float), valid])
            valid, rest = both[:m], both[m:].tolist()
            op.dpos = dpos = (op.dpos + m) % a
            ring[dpos:] = rest[:a - dpos]
            ring[:dpos] = rest[a - dpos:]
        L = op.L
        before = max(0, int(steps[0]) - node.in_latency)       # inputs pushed before the block
        cached = op.block_tail
        if cached is not None and cached[0] == before:
            tail = cached[1]              # the last block's inputs, untouched since (lists maybe lazy)
        else:                             # the lists: the previous block and the current one so far
            tail = np.asarray(op.prev + op.cur[:op.pos], dtype=float)
        # len(tail) >= L always (the first prev is L identities): L - 1 of history for the window
        both = np.concatenate([tail, valid])
        z = both[len(tail) - (L - 1):]
        ufunc = np.minimum if op.is_min else np.maximum
        out[len(out) - m:] = sliding_extremum(z, L, ufunc, op.ident)[:m]
        # the last 2L - 1 inputs fix the block lists (materialise): keep them, write the lists lazily
        op.block_tail = (before + m, both[max(0, len(both) - (2 * L - 1)):])
        self.lazy[id(op)] = op
        return out

    def materialise(self) -> None:
        """Write the block lists (and scalars) of every window a block left lazy, from the inputs it
        kept: the current block's ``total mod L`` inputs, the last complete block and its suffix
        extrema; then hand them to the generated code."""
        for op in self.lazy.values():
            total, z = op.block_tail
            L, n = op.L, len(z)
            pos = total % L
            ufunc = np.minimum if op.is_min else np.maximum
            op.cur[:pos] = z[n - pos:].tolist()
            op.run = float(ufunc.reduce(z[n - pos:])) if pos else op.ident
            if total - pos >= L:                   # a complete block exists (else prev stays the identity)
                block = z[n - pos - L:n - pos]
                op.prev[:] = block.tolist()
                op.suf[:L] = ufunc.accumulate(block[::-1])[::-1].tolist()
            op.pos = pos
        self.lazy = {}
        self.load(self.count, False)

    @property
    def stale(self) -> bool:
        return bool(self.lazy)
