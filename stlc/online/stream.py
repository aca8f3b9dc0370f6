"""The protocol of the online monitor's temporal operators, shared by :mod:`stlc.online` (amortised
O(1) updates) and :mod:`stlc.online.realtime` (bounded updates)."""

from __future__ import annotations

from collections import deque


class StreamOp:
    """A temporal operator of the online monitor: ``push(x)`` (or ``push(f, g)``) takes the next input
    and returns the output that became final with it (``None`` while warming up); ``finish()`` the
    remaining outputs, windows clipped at the end; ``sizes()`` the buffer lengths; ``bound`` the
    largest any buffer gets; ``delay`` the samples between an input and the output it completes."""

    __slots__ = ("push", "finish", "sizes", "bound", "delay")

    def __init__(self, push, finish, sizes, bound, delay):
        self.push = push        # callable
        self.finish = finish    # callable -> list
        self.sizes = sizes      # callable -> list[int]
        self.bound = bound      # int: max length of any one buffer
        self.delay = delay      # samples between an input and the output it completes


def no_outputs() -> list:
    return []


def delayed(op, a: int, empty):
    """``op`` fed through a delay line of ``a`` samples, for a past window ``[k-b, k-a]``: its first ``a``
    outputs are ``empty`` (the window is still empty), then output ``k`` is ``op`` at input ``k - a``.
    Returns ``op`` itself for ``a = 0``, and an op of the same class otherwise. (The exact min/max
    windows, the hottest path, inline their delay line instead of paying this extra call.)"""
    if not a:
        return op
    inner = op.push
    line: deque = deque()

    def push(x):
        line.append(x)
        if len(line) <= a:
            return empty
        return inner(line.popleft())

    sizes = op.sizes
    return type(op)(push, op.finish, lambda: [*sizes(), len(line)], max(op.bound, a), op.delay)
