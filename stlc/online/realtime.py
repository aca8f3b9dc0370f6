r"""Worst-case ``O(1)`` sliding windows for the online monitor (``OnlineMonitor(..., realtime=True)``).

The default algorithms of :mod:`stlc.online` are ``O(1)`` *amortised*: a Lemire wedge pops up to a whole
window after a monotone run, and the until block scheme runs one backward pass of a whole block every
block. Inside a hard real-time loop the worst update matters, so this module de-amortises both with one
scheme, for any associative operation ``op`` applied in time order (``min``, ``max``, log-sum-exp, and the
clamp maps of ``until``):

* cut the input into blocks of ``L = ceil(W / 2)`` for a window of ``W`` samples (so ``2L - 1 <= W``);
* keep the running prefix aggregate of the block being filled, and each complete block's total;
* when a block completes, compute its *suffix* aggregates backwards **one element per later input**:
  the pass of a block ends ``L - 1`` inputs after the block does;
* the window ``[i - W + 1, i]`` is the suffix of its first block from ``i - W + 1`` (a total if that is
  the block's start), the totals of the (at most one) blocks in between, and the prefix of the current
  block: at most two ``op`` calls per query. Its first block's suffix at position ``p`` was computed
  at input ``e + L - 1 - p`` (``e`` the block's end), which is ``<= i`` exactly because ``W >= 2L - 1``.

Each input therefore costs at most five ``op`` calls (two backward steps, one prefix step, two
combinations), whatever the data; memory is the suffix arrays of the last three complete blocks, the raw
elements of the (at most two) blocks whose pass is open and the current block: at most ``6L ~ 3W``
elements, no buffer longer than ``L``. The average cost is 2-3x that of the amortised algorithms.

``until``: ``(f U[0, w] g)(k) = (h_k o h_{k+1} o ... o h_{k+w})(-inf)`` with the clamp maps
``h_i(u) = max(g_i, min(f_i, u))``, which compose in closed form,
``(A1, B1) o (A2, B2) = (max(A1, min(B1, A2)), min(B1, B2))`` (exact in the max-min lattice, so the values
are the same floats as offline); the value is the ``A`` of the composed window.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Callable, Optional

from .stream import StreamOp, delayed, no_outputs

INF = math.inf


def sliding(W: int, op: Callable[[Any, Any], Any], ident: Any):
    """``push(x)`` returns ``op`` over the last ``W`` inputs (fewer at the start), in time order;
    ``tail(starts)`` after the last input returns ``op`` over ``[s, last]`` for each ``s`` (increasing).
    Returns ``(push, tail, sizes, L)``."""
    L = max(1, (W + 1) // 2)
    cur: list = []
    pre = ident
    count = 0
    blocks: deque = deque()   # [index q, raw elements or None, suffix aggregates, next position, total]

    def push(x):
        nonlocal cur, pre, count
        i = count
        count = i + 1
        cur.append(x)
        pre = op(pre, x) if len(cur) > 1 else x
        if len(cur) == L:
            blocks.append([i // L, cur, [ident] * L, L - 1, pre])
            if len(blocks) > 3:
                blocks.popleft()
            right = pre
            cur = []
            pre = ident
        else:
            right = pre
        for blk in blocks:                      # at most two passes are open: one step each
            p = blk[3]
            if p >= 0:
                raw, suf = blk[1], blk[2]
                suf[p] = raw[p] if p == L - 1 else op(raw[p], suf[p + 1])
                blk[3] = p - 1
                if p == 0:
                    blk[1] = None
        i0 = i - W + 1
        if i0 < 0:
            i0 = 0
        q0 = i0 // L
        qi = i // L
        if q0 == qi:                            # i0 is the start of the current block
            return right
        last = blocks[-1][0]
        nb = len(blocks)
        first = blocks[nb - 1 - (last - q0)]
        p0 = i0 - q0 * L
        acc = first[4] if p0 == 0 else first[2][p0]
        for q in range(q0 + 1, qi):
            acc = op(acc, blocks[nb - 1 - (last - q)][4])
        return op(acc, right)

    def tail(starts):
        n = count
        for blk in blocks:                      # close the open passes
            raw, suf = blk[1], blk[2]
            for p in range(blk[3], -1, -1):
                suf[p] = raw[p] if p == L - 1 else op(raw[p], suf[p + 1])
            blk[3] = -1
            blk[1] = None
        csuf = [ident] * len(cur)
        for p in range(len(cur) - 1, -1, -1):
            csuf[p] = cur[p] if p == len(cur) - 1 else op(cur[p], csuf[p + 1])
        qc = (n - 1) // L                       # the block of the last input
        out = []
        for s in starts:
            if s > n - 1:
                out.append(ident)
                continue
            qs = s // L
            if cur and qs == qc:
                out.append(csuf[s - qc * L])
                continue
            last = blocks[-1][0]
            nb = len(blocks)
            acc = blocks[nb - 1 - (last - qs)][2][s - qs * L]
            for q in range(qs + 1, last + 1):
                acc = op(acc, blocks[nb - 1 - (last - q)][4])
            if cur:
                acc = op(acc, pre)
            out.append(acc)
        return out

    def sizes():
        out = [len(cur)]
        for blk in blocks:
            out.append(len(blk[2]))
            out.append(len(blk[1]) if blk[1] is not None else 0)
        return out

    return push, tail, sizes, L


def future_window(a: int, b: int, op, ident, pre: Optional[Callable] = None, post: Optional[Callable] = None):
    """``op`` over ``[k+a, k+b]``, output ``k`` final with input ``k+b``; ``pre``/``post`` map the inputs
    and the aggregate (log-sum-exp scales)."""
    spush, tail, sizes, L = sliding(b - a + 1, op, ident)
    j = 0

    def push(x):
        nonlocal j
        agg = spush(pre(x) if pre is not None else x)
        k = j - b
        j += 1
        if k < 0:
            return None
        return post(agg) if post is not None else agg

    def finish():
        aggs = tail([k + a for k in range(max(0, j - b), j)])
        return [post(v) for v in aggs] if post is not None else aggs

    return StreamOp(push, finish, sizes, L, b)


def past_window(a: int, b: int, op, ident, pre: Optional[Callable] = None, post: Optional[Callable] = None):
    """``op`` over ``[k-b, k-a]`` clipped at 0, final at once (the input delayed ``a`` samples first)."""
    spush, _, sizes, L = sliding(b - a + 1, op, ident)
    if pre is None and post is None:
        push = spush
    else:
        pre = pre or _same
        post = post or _same

        def push(x):
            return post(spush(pre(x)))

    return delayed(StreamOp(push, no_outputs, sizes, L, 0), a, post(ident) if post is not None else ident)


def _same(x):
    return x


def _compose(h1, h2):
    a1, b1 = h1
    a2, b2 = h2
    t = b1 if b1 < a2 else a2
    return (a1 if a1 > t else t, b1 if b1 < b2 else b2)


_IDENTITY_MAP = (-INF, INF)


def until_window(w: int):
    """``f until[0, w] g`` (standard semantics) as a window of composed clamp maps."""
    spush, tail, sizes, L = sliding(w + 1, _compose, _IDENTITY_MAP)
    j = 0

    def push(f, g):
        nonlocal j
        agg = spush((g, f))
        k = j - w
        j += 1
        if k < 0:
            return None
        return agg[0]

    def finish():
        return [h[0] for h in tail(list(range(max(0, j - w), j)))]

    return StreamOp(push, finish, sizes, L, w)
