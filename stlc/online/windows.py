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


class InlineWedge:
    """A bounded ``min``/``max`` window (standard semantics) whose per-sample code is generated inline
    into the monitor's step function (no call per sample); the same wedge as :func:`_future_extremum`
    / :func:`_past_extremum`, indexed by the global sample number ``j`` (input index + ``lin``).

    ``push``/``finish`` are the same algorithm in Python, for :meth:`OnlineMonitor.finish`, which first
    sets ``count`` to the number of inputs the generated code has pushed."""

    def __init__(self, a: int, b: int, is_min: bool, future: bool):
        self.a, self.b, self.is_min, self.future = a, b, is_min, future
        self.lin = 0
        self.count = 0
        self.V: deque = deque()
        self.I: deque = deque()
        self.D: deque = deque()   # past windows with a > 0: the last a inputs
        self.ident = INF if is_min else -INF
        self.delay = b if future else 0
        self.bound = (b - a + 1) if future else max(b - a + 1, a)

    def sizes(self) -> list[int]:
        return [len(self.V), len(self.D)]

    def lines(self, p: str, x: str, out: str) -> list[str]:
        """Source for input ``x`` at sample ``j``, output into ``out``; ``p`` prefixes the deque names."""
        cmp = ">=" if self.is_min else "<="
        V, I, D = f"{p}V", f"{p}I", f"{p}D"

        def wedge(v):
            return [f"while {V} and {V}[-1] {cmp} {v}:", f"    {V}.pop()", f"    {I}.pop()",
                    f"{V}.append({v})", f"{I}.append(j)",
                    f"_s = j - {self.b - self.a}",
                    f"while {I}[0] < _s:", f"    {I}.popleft()", f"    {V}.popleft()",
                    f"{out} = {V}[0]"]

        if self.future or not self.a:
            return wedge(x)
        return [f"{D}.append({x})",
                f"if len({D}) > {self.a}:",
                f"    _xin = {D}.popleft()",
                *["    " + ln for ln in wedge("_xin")],
                "else:",
                f"    {out} = {literal(self.ident)}"]

    def push(self, x):
        j = self.lin + self.count
        self.count += 1
        V, I = self.V, self.I
        if not self.future and self.a:
            self.D.append(x)
            if len(self.D) <= self.a:
                return self.ident
            x = self.D.popleft()
        if self.is_min:
            while V and V[-1] >= x:
                V.pop()
                I.pop()
        else:
            while V and V[-1] <= x:
                V.pop()
                I.pop()
        V.append(x)
        I.append(j)
        s = j - (self.b - self.a)
        while I[0] < s:
            I.popleft()
            V.popleft()
        if self.future and j - self.lin - self.b < 0:
            return None
        return V[0]

    def finish(self) -> list:
        if not self.future:
            return []
        out = []
        V, I = self.V, self.I
        m = self.count
        for k in range(max(0, m - self.b), m):
            start = self.lin + k + self.a
            while I and I[0] < start:
                I.popleft()
                V.popleft()
            out.append(V[0] if V else self.ident)
        return out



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
