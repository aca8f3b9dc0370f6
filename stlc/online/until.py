"""``until`` (the block scheme) and ``since`` (a forward recurrence) of the online monitor."""

from __future__ import annotations

import math
from collections import deque
from typing import TYPE_CHECKING, Optional

from .stream import StreamOp, no_outputs
from .terms import min2
from .windows import future_extremum

if TYPE_CHECKING:
    from .semantics_code import SemanticsCode

INF = math.inf


def until_window(w: int) -> StreamOp:
    """``f until[0, w] g`` (standard semantics) by the block scheme of the module docstring."""
    L = w + 1
    cur_f: list = []
    cur_g: list = []
    prev_s: Optional[list] = None
    prev_f: Optional[list] = None
    pos = 0
    P = -INF      # prefix until of the current block up to the last input
    Fp = INF      # min f over the current block so far

    def close(fs, gs):
        """Backward pass over a block: S(k) = max(g, min(f, S(k+1))), F(k) = min f[k..end]."""
        n = len(fs)
        S = [0.0] * n
        F = [0.0] * n
        sv, fm = -INF, INF
        for i in range(n - 1, -1, -1):
            fi = fs[i]
            gi = gs[i]
            t = fi if fi < sv else sv
            sv = gi if gi > t else t
            if fi < fm:
                fm = fi
            S[i] = sv
            F[i] = fm
        return S, F

    def push(f, g):
        nonlocal P, Fp, prev_s, prev_f, pos, cur_f, cur_g
        t = g if g < Fp else Fp
        if t > P:
            P = t
        if f < Fp:
            Fp = f
        cur_f.append(f)
        cur_g.append(g)
        if len(cur_f) == L:
            prev_s, prev_f = close(cur_f, cur_g)
            cur_f = []
            cur_g = []
            P, Fp = -INF, INF
            pos = 1
            return prev_s[0]
        if prev_s is None:
            return None
        p = pos
        pos = p + 1
        t = prev_f[p]
        if P < t:
            t = P
        s = prev_s[p]
        return s if s > t else t

    def finish():
        out = []
        if prev_s is not None:
            for p in range(pos, L):
                t = prev_f[p]
                if P < t:
                    t = P
                s = prev_s[p]
                out.append(s if s > t else t)
        if cur_f:
            S, _ = close(cur_f, cur_g)
            out.extend(S)
        return out

    def sizes():
        return [len(cur_f), len(cur_g), len(prev_s or ()), len(prev_f or ())]

    return StreamOp(push, finish, sizes, L, w)


def until_op(a: int, b: int, realtime: bool = False) -> StreamOp:
    """``f until[a, b] g`` = ``min(always[0, a-1] f, (f U[0, b-a] g)(k + a))`` (standard semantics)."""
    w = b - a
    if realtime:
        from . import realtime as rt

        window = rt.until_window
        held = rt.future_window(0, a - 1, min2, INF) if a else None
    else:
        window = until_window
        held = future_extremum(0, a - 1, True) if a else None
    if a == 0:
        return window(w)
    core = window(w)
    held_push, core_push = held.push, core.push
    buf: deque = deque()
    j = 0

    def push(f, g):
        nonlocal j
        x = held_push(f)
        if x is not None:
            buf.append(x)
        v = core_push(f, g)
        j += 1
        if j <= b:
            return None
        x = buf.popleft()
        return x if x < v else v

    def finish():
        n = j
        first = max(0, n - b)
        held_rest = list(buf) + held.finish()
        core_rest = core.finish()
        core_first = max(0, n - w)
        out = []
        for k in range(first, n):
            x = held_rest[k - first]
            kk = k + a
            v = core_rest[kk - core_first] if kk < n else -INF
            out.append(x if x < v else v)
        return out

    def sizes():
        return [len(buf), *held.sizes(), *core.sizes()]

    return StreamOp(push, finish, sizes, max(w + 2, a), b)


def since_op(a: int, b: Optional[int], sem: "SemanticsCode") -> StreamOp:
    """``f since[a, b] g`` (final at once): ``conj(historically[0,a-1] f, core(k-a))`` with, for the
    standard semantics, ``core = min(once[0, b-a] g, unbounded since)`` and the forward recurrence
    ``U(k) = max(g_k, min(f_k, U(k-1)))``, ``U(-1) = -inf``; for a smooth one the window's maps
    composed (:meth:`stlc.semantics.Semantics.until`)."""
    conj2, disj2 = sem.conj2, sem.disj2
    U = -INF
    window = None if b is None or not sem.exact else sem.past_window(0, b - a, False)
    recent: deque = deque(maxlen=1 if b is None else b - a + 1)   # the smooth window's (f, g)
    held = sem.past_window(0, a - 1, True) if a else None
    delay: deque = deque()
    wpush = window.push if window is not None else None
    hpush = held.push if held is not None else None

    if sem.exact:
        def unbounded(f, g):
            nonlocal U
            t = f if f < U else U
            U = g if g > t else t
            return U
    else:
        def unbounded(f, g):
            nonlocal U
            U = disj2(g, conj2(f, U))
            return U

    if b is None:
        core = unbounded
    elif not sem.exact:
        # Semantics.until: the window's maps composed, h_k(h_{k-1}(... h_{k-w}(-inf))), oldest
        # innermost; O(w) per sample (a smooth 'since' reads nothing older than its bound)
        def core(f, g):
            recent.append((f, g))
            u = -INF
            for fj, gj in recent:
                u = disj2(gj, conj2(fj, u))
            return u
    else:
        def core(f, g):
            u = unbounded(f, g)
            m = wpush(g)
            return m if m < u else u

    if hpush is None:
        push = core
    else:
        exact = sem.exact

        def push(f, g):
            h = hpush(f)
            delay.append(core(f, g))
            if len(delay) <= a:
                v = -INF
            else:
                v = delay.popleft()
            if exact:
                return h if h < v else v
            return conj2(h, v)

    def sizes():
        out = [len(delay), len(recent)]
        for op in (window, held):
            if op is not None:
                out.extend(op.sizes())
        return out

    bound = max((b - a + 1) if b is not None else 1, a, 1)
    return StreamOp(push, no_outputs, sizes, bound, 0)


# ---- log-sum-exp windows (two-stack sliding aggregation: O(1) amortised, no subtraction)
