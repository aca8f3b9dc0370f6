"""Windowed min/max and log-sum-exp operators of the online monitor (Lemire's monotone wedge,
two-stack sliding aggregation); each a :class:`~stlc.online.stream.StreamOp`."""

from __future__ import annotations

import math
from collections import deque
from typing import Optional

from ..semantics import logaddexp
from .stream import StreamOp, delayed, no_outputs
from .terms import literal

INF = math.inf


def future_extremum(a: int, b: int, is_min: bool) -> StreamOp:
    """``min`` (``max``) of x over ``[k+a, k+b]``: Lemire's wedge; output k is final with input k+b."""
    vals: deque = deque()
    idx: deque = deque()
    j = 0
    ident = INF if is_min else -INF

    # Two copies that differ only in the comparison: this is the per-sample hot path, and a
    # comparison passed as a function would cost a Python call per deque element.
    if is_min:
        def push(x):
            nonlocal j
            while vals and vals[-1] >= x:
                vals.pop()
                idx.pop()
            vals.append(x)
            idx.append(j)
            k = j - b
            j += 1
            if k < 0:
                return None
            s = k + a
            while idx[0] < s:
                idx.popleft()
                vals.popleft()
            return vals[0]
    else:
        def push(x):
            nonlocal j
            while vals and vals[-1] <= x:
                vals.pop()
                idx.pop()
            vals.append(x)
            idx.append(j)
            k = j - b
            j += 1
            if k < 0:
                return None
            s = k + a
            while idx[0] < s:
                idx.popleft()
                vals.popleft()
            return vals[0]

    def finish():
        out = []
        for k in range(max(0, j - b), j):
            s = k + a
            while idx and idx[0] < s:
                idx.popleft()
                vals.popleft()
            out.append(vals[0] if vals else ident)
        return out

    return StreamOp(push, finish, lambda: [len(vals)], b - a + 1, b)


def past_extremum(a: int, b: Optional[int], is_min: bool) -> StreamOp:
    """``min`` (``max``) of x over ``[k-b, k-a]`` (``b = None``: ``[0, k-a]``), final at once."""
    ident = INF if is_min else -INF
    delay: deque = deque()
    if b is None:
        acc = ident

        if is_min:
            def push(x):
                nonlocal acc
                if a:
                    delay.append(x)
                    if len(delay) <= a:
                        return acc
                    x = delay.popleft()
                if x < acc:
                    acc = x
                return acc
        else:
            def push(x):
                nonlocal acc
                if a:
                    delay.append(x)
                    if len(delay) <= a:
                        return acc
                    x = delay.popleft()
                if x > acc:
                    acc = x
                return acc

        return StreamOp(push, no_outputs, lambda: [len(delay)], max(a, 1), 0)

    vals: deque = deque()
    idx: deque = deque()
    width = b - a
    j = 0  # index of the next value entering the window (time - a)

    if is_min:
        def push(x):
            nonlocal j
            if a:
                delay.append(x)
                if len(delay) <= a:
                    return ident
                x = delay.popleft()
            while vals and vals[-1] >= x:
                vals.pop()
                idx.pop()
            vals.append(x)
            idx.append(j)
            s = j - width
            j += 1
            while idx[0] < s:
                idx.popleft()
                vals.popleft()
            return vals[0]
    else:
        def push(x):
            nonlocal j
            if a:
                delay.append(x)
                if len(delay) <= a:
                    return ident
                x = delay.popleft()
            while vals and vals[-1] <= x:
                vals.pop()
                idx.pop()
            vals.append(x)
            idx.append(j)
            s = j - width
            j += 1
            while idx[0] < s:
                idx.popleft()
                vals.popleft()
            return vals[0]

    return StreamOp(push, no_outputs, lambda: [len(vals), len(delay)], max(width + 1, a), 0)


def suffix_extremum(src: list, dst: list, is_min: bool) -> None:
    """``dst[i] = min(src[i:])`` (``max``) for every ``i``: one backward pass, in place."""
    if is_min:
        m = INF
        for i in range(len(src) - 1, -1, -1):
            v = src[i]
            if v < m:
                m = v
            dst[i] = m
    else:
        m = -INF
        for i in range(len(src) - 1, -1, -1):
            v = src[i]
            if v > m:
                m = v
            dst[i] = m


class InlineWindow:
    r"""A bounded ``min``/``max`` window (standard semantics) whose per-sample code is generated inline
    into the monitor's step function: van Herk / Gil-Werman blocks over preallocated lists.

    Every input ``x_c`` (``c = 0, 1, ...``) completes the sliding extremum of the last ``L = b - a + 1``
    inputs, ``m(c) = min x[c-L+1 .. c]`` (inputs before ``0`` are the identity); a future window
    ``[k+a, k+b]`` outputs ``m(c)`` as its value at ``k = c - b``, a past window ``[k-b, k-a]`` as its
    value at ``k = c`` after a delay line of ``a`` samples (a ring prefilled with the identity: the
    empty windows of the first ``a`` samples). Cut the inputs into blocks of ``L``: with ``S`` the
    suffix minima of the previous (complete) block and ``r`` the running minimum of the current one,
    at position ``p`` (``0 <= p < L``, ``p = c mod L``)

    .. math:: m(c) = \min\big(S[p+1],\ r\big), \qquad S[L] = +\infty,

    and when a block completes (``p = L - 1``), one backward pass of ``L`` steps gives its ``S``. So
    each input costs a list store, two comparisons and an index, plus one pass step amortised; no
    deque, no allocation; memory ``3 L + a`` floats, whatever the data (a monotone wedge's worst case,
    ``O(L)`` pops on one update, becomes a fixed pass every ``L`` updates).

    ``push_many``/``finish`` run the same algorithm in Python on the same lists, for
    :meth:`OnlineMonitor.finish`, after ``sync`` has given them the generated code's scalar state."""

    def __init__(self, a: int, b: int, is_min: bool, future: bool):
        self.a, self.b, self.is_min, self.future = a, b, is_min, future
        self.L = L = b - a + 1
        self.ident = ident = INF if is_min else -INF
        self.cur = [ident] * L        # raw inputs of the current block
        self.prev = [ident] * L       # raw inputs of the previous block
        self.suf = [ident] * (L + 1)  # suffix extrema of the previous block; suf[L] = identity
        self.delay_ring = [ident] * a if (a and not future) else []
        self.pos = 0
        self.run = ident
        self.dpos = 0
        self.count = 0                # inputs pushed (set by the monitor before finish)
        self.lin = 0
        self.block_tail = None        # (inputs so far, last inputs) as a numpy block left them
        self.delay = b if future else 0
        self.bound = max(L + 1, a)

    def sizes(self) -> list[int]:
        return [len(self.cur), len(self.prev), len(self.suf), len(self.delay_ring)]

    def state_names(self, p: str) -> tuple[str, ...]:
        """The generated code's scalars and rebound lists (nonlocals of the step functions)."""
        return (f"{p}p", f"{p}r", f"{p}c", f"{p}q", f"{p}dp")

    def init_lines(self, p: str, obj: str) -> list[str]:
        """Factory-level bindings of this window's state, from the op object named ``obj``."""
        return [f"{p}p = 0", f"{p}r = {literal(self.ident)}", f"{p}c = {obj}.cur", f"{p}q = {obj}.prev",
                f"{p}s = {obj}.suf", f"{p}D = {obj}.delay_ring", f"{p}dp = 0"]

    def sync_lines(self, p: str, obj: str) -> list[str]:
        return [f"{obj}.pos, {obj}.run, {obj}.cur, {obj}.prev, {obj}.dpos = {p}p, {p}r, {p}c, {p}q, {p}dp"]

    def load_lines(self, p: str, obj: str) -> list[str]:
        return [f"{p}p, {p}r, {p}c, {p}q, {p}dp = {obj}.pos, {obj}.run, {obj}.cur, {obj}.prev, {obj}.dpos"]

    def lines(self, p: str, x: str, out: str) -> list[str]:
        """Source for input ``x``, output into ``out``; ``p`` prefixes the state names."""
        better = "<" if self.is_min else ">"
        lines = []
        if self.delay_ring:
            lines += [f"_xin = {p}D[{p}dp]", f"{p}D[{p}dp] = {x}", f"{p}dp += 1",
                      f"if {p}dp == {self.a}: {p}dp = 0"]
            x = "_xin"
        lines += [f"{p}c[{p}p] = {x}",
                  f"if {x} {better} {p}r: {p}r = {x}",
                  f"{p}p += 1",
                  f"if {p}p == {self.L}:",
                  f"    {p}p = 0",
                  f"    {p}r = {literal(self.ident)}",
                  f"    {p}c, {p}q = {p}q, {p}c",
                  f"    _suffix({p}q, {p}s, {self.is_min})",
                  f"    {out} = {p}s[0]",
                  "else:",
                  f"    {out} = {p}s[{p}p]",
                  f"    if {p}r {better} {out}: {out} = {p}r"]
        return lines

    def push_many(self, xs) -> list:
        """Push the inputs ``xs`` (the generated code's algorithm, on the op's own state, for
        :meth:`OnlineMonitor.finish`); returns the outputs that became final (a future window's
        first ``b`` inputs complete none)."""
        ring, a, L, is_min, ident = self.delay_ring, self.a, self.L, self.is_min, self.ident
        cur, prev, suf, pos, run, dpos = self.cur, self.prev, self.suf, self.pos, self.run, self.dpos
        skip = max(0, self.b - self.count) if self.future else 0   # outputs still warming up
        out = []
        for x in xs:
            if ring:
                x, ring[dpos] = ring[dpos], x
                dpos += 1
                if dpos == a:
                    dpos = 0
            cur[pos] = x
            if (x < run) if is_min else (x > run):
                run = x
            pos += 1
            if pos == L:
                pos, run = 0, ident
                cur, prev = prev, cur
                suffix_extremum(prev, suf, is_min)
                v = suf[0]
            else:
                v = suf[pos]
                if (run < v) if is_min else (run > v):
                    v = run
            if skip:
                skip -= 1
            else:
                out.append(v)
        self.cur, self.prev, self.pos, self.run, self.dpos = cur, prev, pos, run, dpos
        self.count += len(xs)
        return out

    def finish(self) -> list:
        """A future window's last ``min(b, count)`` outputs, clipped at the end: output ``k`` is the
        extremum of inputs ``[k+a, count-1]`` (the identity if empty)."""
        if not self.future:
            return []
        m = self.count
        raw = self.prev + self.cur[:self.pos]          # inputs m-len(raw) .. m-1 (ident before 0)
        first = m - len(raw)
        tail = [self.ident] * (len(raw) + 1)
        suffix_extremum(raw, tail, self.is_min)
        # outputs k = max(0, m - b) .. m - 1 read tail[k + a - first] (the identity past the inputs)
        start, count = max(0, m - self.b) + self.a - first, min(m, self.b)
        out = tail[start:start + count]
        return out + [self.ident] * (count - len(out))


def lse_window(a: int, b: Optional[int], is_min: bool, k: float, future: bool) -> StreamOp:
    """Flat log-sum-exp over ``[k+a, k+b]`` (future) or ``[k-b, k-a]`` (past), as :class:`LogSumExp`:
    ``max_k = lse(k x) / k``, ``min_k = lse(-k x) / -k``; a two-stack queue keeps the window's sum."""
    scale = -k if is_min else k
    inv = -1.0 / k if is_min else 1.0 / k
    empty = -INF * inv
    front: list = []   # aggregates: front[-1] = lse of every element in the front stack
    back: list = []    # raw scaled values, newest last
    back_agg = -INF

    def qpush(x):
        nonlocal back_agg
        back.append(x)
        back_agg = logaddexp(back_agg, x)

    def qpop():
        nonlocal back_agg
        if not front:
            agg = -INF
            while back:
                agg = logaddexp(back.pop(), agg)
                front.append(agg)
            back_agg = -INF
        front.pop()

    def query():
        if front:
            return logaddexp(front[-1], back_agg) * inv if back else front[-1] * inv
        return back_agg * inv if back else empty

    def size():
        return len(front) + len(back)

    if b is None:  # past, unbounded: running log-sum-exp (numpy's logaddexp.accumulate, same order)
        acc = -INF

        def push(x):
            nonlocal acc
            acc = logaddexp(acc, x * scale)
            return acc * inv

        return delayed(StreamOp(push, no_outputs, lambda: [0], 1, 0), a, empty)

    L = b - a + 1
    if future:
        j = 0

        def push(x):
            nonlocal j
            qpush(x * scale)
            if len(front) + len(back) > L:
                qpop()
            kk = j - b
            j += 1
            if kk < 0:
                return None
            return query()

        def finish():
            out = []
            for kk in range(max(0, j - b), j):
                keep = max(0, j - kk - a)
                while size() > keep:
                    qpop()
                out.append(query())
            return out

        return StreamOp(push, finish, lambda: [size()], L, b)

    def push(x):
        qpush(x * scale)
        if len(front) + len(back) > L:
            qpop()
        return query()

    return delayed(StreamOp(push, no_outputs, lambda: [size()], L, 0), a, empty)
