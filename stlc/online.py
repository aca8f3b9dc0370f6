r"""Online monitoring: robustness sample by sample, with exactly the offline values.

    >>> import stlc
    >>> doc = stlc.loads("signal x\nspec s = always[0, 1] (x > 0)")
    >>> mon = doc.online("s", dt=0.5)
    >>> mon.update(0.0, {"x": 3.0}), mon.update(0.5, {"x": 2.0}), mon.update(1.0, {"x": 5.0})
    ([], [], [(0.0, 2.0)])
    >>> mon.finish()
    [(0.5, 2.0), (1.0, 5.0)]

What is final when
------------------
The monitor is compiled from the discretised core IR (:meth:`stlc.Document.discretised`). Every
sub-formula ``phi`` gets a *latency* ``d(phi)`` in samples, equal to its future horizon
(:func:`stlc.passes.horizon`): its value at sample ``k`` is final once sample ``k + d`` has arrived,
because it reads nothing later. Atoms and past operators add nothing (``d = 0`` for a past-only
formula: final at once); ``always/eventually[a, b]`` and ``until[a, b]`` add ``b``; a connective takes the
max over its arguments (the faster ones wait in a delay line). So after the warm-up of ``d(top)``
samples, each :meth:`OnlineMonitor.update` returns exactly one value, ``(t_k, rho(k))`` for
``k = j - d(top)``, stamped with the time it belongs to (``t_k = t_0 + k dt``, ``t_0`` the first time stamp).
:meth:`OnlineMonitor.finish` ends the trace at ``n`` samples and returns the remaining ``d(top)`` values
with every window clipped at the trace end, exactly as :mod:`stlc.monitor` clips. Streaming a whole trace
and finishing therefore gives the offline signal at *every* sample (:func:`stream_signal`).

An operator without an upper bound that looks into the future (``always``, ``eventually``, ``until``
without ``[a, b]``) has no finite latency: its value at ``t`` depends on the whole rest of the trace, so
nothing would ever be final before the trace ends. The monitor rejects it when it is built, with error
E601 at the operator and what to write instead (a bounded interval, the past dual, or an offline check).

Algorithms (a window ``[a, b]`` holds ``b - a + 1`` samples; every update is ``O(1)`` amortised, memory
``O(b)`` per temporal node, plain Python floats and :class:`collections.deque`, no numpy per sample)
-----------------------------------------------------------------------------------------------------

* ``always/eventually[a, b]`` (future) and ``historically/once[a, b]`` (past): Lemire's monotone wedge,
  a deque of (index, value) whose values increase (min) from the front; a new value pops the back while it
  is no larger, the front expires when its index leaves the window. Each value enters and leaves once.
  A past window ``[k-b, k-a]`` delays its input by ``a`` samples first; an unbounded past window is a
  running min/max.
* ``f since[a, b] g``: the lowering's identity (exact in the max-min lattice)

  .. math:: (f\,S_{[0,w]}\,g)(k) = \min\big(\max_{[k-w,k]} g,\ (f\,S\,g)(k)\big), \qquad
            (f\,S\,g)(k) = \max\big(g_k, \min(f_k, (f\,S\,g)(k-1))\big),

  a wedge and an ``O(1)`` forward recurrence; ``[a, b]`` is ``min`` of ``historically[0, a-1] f`` and the
  ``[0, b-a]`` value delayed by ``a``.
* ``f until[a, b] g``: the same identity holds, but the unbounded until is a *backward* recurrence (it
  reads the whole future), so online it is replaced by a van Herk / Gil-Werman block scheme. Cut time into
  blocks of ``L = b - a + 1`` samples. For ``k`` in block ``B = [s, e]`` the window ``[k, k+b-a]``
  covers the tail ``[k, e]`` of ``B`` and a head ``[e+1, k+b-a]`` of the next block, and

  .. math:: (f\,U_{[0,b-a]}\,g)(k) = \max\big(S(k),\ \min(F(k), P(k+b-a))\big)

  with, inside ``B``, the backward until ``S(k) = max(g_k, min(f_k, S(k+1)))`` (``S(e+1) = -inf``) and the
  suffix minimum ``F(k) = min f[k..e]``, computed in one backward pass of ``L`` steps when ``B`` is complete,
  and, in the next block from its start ``s'``, the forward prefix
  ``P(m) = max(P(m-1), min(g_m, min f[s'..m-1]))`` (``P = -inf`` on an empty head). So each sample costs
  ``O(1)`` plus one ``O(L)`` pass every ``L`` samples, four buffers of at most ``L`` floats. ``[a, b]`` with
  ``a > 0`` is ``min(always[0, a-1] f, (f U[0, b-a] g)(k + a))``. At the trace end the open block is closed
  by a clipped backward pass, which is what the offline ``min(max g, U)`` gives there.

  Worst case, not amortised: the block pass makes one update in ``L`` cost ``O(L)`` (about 0.13 us per
  sample of the window: ~40 us for ``L = 300``, ~270 us for a 1 s window at 2 kHz); a wedge pops ``O(L)``
  values after a monotone run of ``L`` samples. ``OnlineMonitor(..., realtime=True)`` bounds every
  update instead (:mod:`stlc.online_realtime`: blocks of ``L/2`` whose backward pass is spread over the
  next block, at most five ``min``/``max``/clamp-map operations per update and window).
* Predicates, terms (constant sub-terms folded), connectives, delay lines and the bounded min/max wedges
  are generated as straight-line Python source for the whole formula (one closure per monitor, a local
  per sub-formula, ``if b < a: a = b`` for min); ``until``/``since`` and the log-sum-exp windows are
  closures it calls. The per-sample cost is a few bytecodes per node, no numpy call and no allocation
  but the returned list. The offline float operations are reproduced one for one (``x ^ k`` by the same
  repeated squaring, :func:`stlc.lowering.integer_power`; ``x / 0`` and ``sqrt`` of a negative undefined;
  NaN-propagating ``min``/``max`` in terms), so the standard-semantics values are bit-identical to
  :mod:`stlc.monitor`; an undefined term is E402 at the sample where it appears, with the same message.

Semantics: :class:`stlc.Standard` everywhere. :class:`stlc.LogSumExp` for the connectives, the windows
(a two-stack sliding log-sum-exp, exact up to rounding) and ``since`` (the window's maps composed, as
offline); its smooth ``until`` is not streamed yet (E603).

Errors: E601 unbounded future operator; E602 time stamps that do not advance by ``dt`` (a gap, a repeat or
time going backwards); E603 an operator the online monitor cannot evaluate under the chosen semantics;
E605 an update after :meth:`OnlineMonitor.finish`. Trace errors reuse the offline codes: E410 a missing
signal, E411 a non-numeric value, E412 a non-finite value, E402 a term undefined (NaN).

Early stopping (the simulator): :class:`ViolationWatch` turns a spec of the form ``always[a, b] psi`` (``b``
may be unbounded), or a conjunction with such conjuncts, into a *sound* early verdict: the robustness at
``t = 0`` of ``always psi`` is the minimum of the final values of ``psi``, so it is known to be negative as
soon as one of them is, long before the window (or the run) ends.
"""

from __future__ import annotations

import math
from collections import deque
from typing import Any, Callable, Mapping, Optional, Sequence

from . import ir
from .diagnostics import Collector, Diagnostic, SpecError, TraceError
from .lowering import integer_power
from .semantics import Semantics, Standard, logaddexp
from .stream import StreamOp, delayed, no_outputs
from .trace import TIME_TOLERANCE  # sample j may sit this fraction of dt off t0 + j dt, as offline

INF = math.inf
NAN = math.nan

__all__ = ["OnlineMonitor", "stream_signal", "ViolationWatch", "early_stop", "TIME_TOLERANCE"]


# =========================================================================== temporal operators
#
# Each factory returns a StreamOp (stlc.stream: the protocol it shares with stlc.online_realtime).


def _future_extremum(a: int, b: int, is_min: bool) -> StreamOp:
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


def _past_extremum(a: int, b: Optional[int], is_min: bool) -> StreamOp:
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


class _InlineWedge:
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
                f"    {out} = {_literal(self.ident)}"]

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


def _until_window(w: int) -> StreamOp:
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


def _until(a: int, b: int, realtime: bool = False) -> StreamOp:
    """``f until[a, b] g`` = ``min(always[0, a-1] f, (f U[0, b-a] g)(k + a))`` (standard semantics)."""
    w = b - a
    if realtime:
        from . import online_realtime as rt

        window = rt.until_window
        held = rt.future_window(0, a - 1, _min2, INF) if a else None
    else:
        window = _until_window
        held = _future_extremum(0, a - 1, True) if a else None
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


def _since(a: int, b: Optional[int], sem: "_SemanticsCode") -> StreamOp:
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

def _lse_window(a: int, b: Optional[int], is_min: bool, k: float, future: bool) -> StreamOp:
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


# =========================================================================== semantics as code


class _SemanticsCode:
    """How one semantics is written as Python source (connectives) and as window operators."""

    exact = True

    def __init__(self, semantics: Semantics, realtime: bool = False):
        self.semantics = semantics
        self.realtime = realtime
        self.helpers: dict[str, Any] = {}
        try:
            self.conj2, self.disj2, self.iff2 = semantics.scalar_rules()
        except TypeError:
            raise SpecError([Diagnostic("E603", f"the online monitor supports the standard and logsumexp "
                                                f"semantics, not {semantics}",
                                        help="check the trace offline, or use Standard()/LogSumExp(k)")]) from None
        self.exact = semantics.exact
        if not self.exact:
            self.helpers = {"_conj2": self.conj2, "_disj2": self.disj2, "_iff2": self.iff2}
            self.k = float(semantics.k)   # the sliding log-sum-exp windows work on k x

    # ---- source for the connectives (target, args) -> lines
    def fold(self, target: str, args: Sequence[str], kind: str) -> list[str]:
        if self.exact:
            cmp = "<" if kind == "min" else ">"
            lines = [f"{target} = {args[0]}"]
            lines += [f"if {a} {cmp} {target}: {target} = {a}" for a in args[1:]]
            return lines
        fn = "_conj2" if kind == "min" else "_disj2"
        expr = args[0]
        for a in args[1:]:
            expr = f"{fn}({expr}, {a})"
        return [f"{target} = {expr}"]

    def iff_code(self, target: str, x: str, y: str) -> list[str]:
        if self.exact:
            return [f"{target} = 0.0 if {x} == {y} else -abs({x} - {y})"]
        return [f"{target} = _iff2({x}, {y})"]

    # ---- python combine functions for finish() (same arithmetic as the generated source)
    def combine(self, kind: str) -> Callable[[Sequence[float]], float]:
        op = self.conj2 if kind == "min" else self.disj2

        def fold(xs):
            out = xs[0]
            for x in xs[1:]:
                out = op(out, x)
            return out
        return fold

    def iff(self, x, y):
        if self.exact:
            return 0.0 if x == y else -abs(x - y)
        return self.iff2(x, y)

    # ---- temporal operators
    def future_window(self, a, b, is_min):
        if self.realtime:
            return self._realtime_window(a, b, is_min, True)
        if self.exact:
            return _future_extremum(a, b, is_min)
        return _lse_window(a, b, is_min, self.k, True)

    def past_window(self, a, b, is_min):
        if self.realtime and b is not None:
            return self._realtime_window(a, b, is_min, False)
        if self.exact:
            return _past_extremum(a, b, is_min)
        return _lse_window(a, b, is_min, self.k, False)

    def _realtime_window(self, a, b, is_min, future):
        from . import online_realtime as rt

        make = rt.future_window if future else rt.past_window
        if self.exact:
            return make(a, b, _min2 if is_min else _max2, INF if is_min else -INF)
        kk = self.k
        scale = -kk if is_min else kk
        inv = -1.0 / kk if is_min else 1.0 / kk
        return make(a, b, logaddexp, -INF, lambda x: x * scale, lambda v: v * inv)


# =========================================================================== term helpers


def _min2(x, y):
    return x if x < y else y


def _max2(x, y):
    return x if x > y else y


def _pow(x, k):
    """``x ^ k`` exactly as the offline monitor computes it (:func:`stlc.lowering.integer_power`);
    ``0 ^ -k`` is a division by zero, undefined."""
    if k >= 0:
        return integer_power(x, k)
    p = integer_power(x, -k)
    return 1.0 / p if p else NAN


def _sqrt(x):
    return math.sqrt(x) if x >= 0 else NAN


def _fmin(x, y):
    """numpy's ``minimum``: NaN-propagating."""
    return x if x <= y else (y if y < x else NAN)


def _fmax(x, y):
    return x if x >= y else (y if y > x else NAN)


def _is_literal(code: str) -> bool:
    return not code.isidentifier() or code in ("INF", "NAN")


def _literal(value: float) -> str:
    value = float(value)
    if math.isinf(value):
        return "INF" if value > 0 else "(-INF)"
    if math.isnan(value):
        return "NAN"
    return repr(value)


# =========================================================================== the compiler


class _Node:
    """One sub-formula of the monitored formula."""

    __slots__ = ("formula", "kind", "var", "latency", "in_latency", "children", "op", "index")

    def __init__(self, formula, kind, var, latency, in_latency, children, op=None):
        self.formula = formula
        self.kind = kind              # 'pred', 'const', 'not', 'and', 'or', 'iff', 'temporal'
        self.var = var
        self.latency = latency        # value for sample k is final at update k + latency
        self.in_latency = in_latency  # latency of the aligned inputs
        self.children = children
        self.op = op
        self.index = 0


class _Compiler:
    def __init__(self, formula: ir.Formula, semantics: Semantics, params: Mapping[str, float],
                 functions: Mapping[str, Callable], diags: Collector, realtime: bool = False):
        self.sem = _SemanticsCode(semantics, realtime)
        self.realtime = realtime
        self.params = dict(params)
        self.functions = dict(functions)
        self.diags = diags
        self.nodes: dict[ir.Node, _Node] = {}
        self.order: list[_Node] = []
        self.terms: dict[ir.Node, str] = {}
        self.term_lines: list[str] = []
        self.term_nodes: list[tuple[ir.Node, str]] = []   # (term, var) in evaluation order
        self.signals: list[str] = []
        self.signal_vars: dict[str, str] = {}
        self.predicates: list[str] = []
        self.ns: dict[str, Any] = {"INF": INF, "NAN": NAN, "_pow": _pow, "_sqrt": _sqrt,
                                   "_fmin": _fmin, "_fmax": _fmax, "abs": abs, **self.sem.helpers}
        self.counter = 0
        self.check(formula)
        self.delay_names: dict[tuple[int, int], str] = {}   # (child index, delay) -> name of its deque
        if not diags:
            self.top = self.node(formula)
            for n in self.order:
                if n.kind in ("pred", "const"):
                    continue
                for c in n.children:
                    d = n.in_latency - c.latency
                    if d and (c.index, d) not in self.delay_names:
                        self.delay_names[(c.index, d)] = f"_dl{len(self.delay_names)}"

    # ---- what the online monitor cannot do, all reported at once
    def check(self, formula: ir.Formula) -> None:
        seen = set()

        def walk(node):
            if id(node) in seen:
                return
            seen.add(id(node))
            if isinstance(node, ir.Temporal) and node.future and node.interval.hi is None:
                self.diags.error("E601", *_unbounded_message(node))
            if isinstance(node, ir.Until) and not self.sem.exact and node.interval is not None:
                if node.interval.hi is not None:
                    self.diags.error(
                        "E603", f"'until' cannot be monitored online under {self.sem.semantics} yet: the "
                                "online monitor streams only the standard until", node.span,
                        "use the standard semantics online, a 'since' (past) instead, or check offline")
            for c in node.children():
                if isinstance(c, ir.Formula):
                    walk(c)

        walk(formula)

    def fresh(self, prefix: str) -> str:
        self.counter += 1
        return f"{prefix}{self.counter}"

    # ---- terms: straight-line source, one local per distinct sub-term
    def term(self, node: ir.Node) -> str:
        if node in self.terms:
            return self.terms[node]
        if isinstance(node, ir.Const):
            code = _literal(node.value)
            self.terms[node] = code
            return code
        if isinstance(node, ir.ParamRef):
            code = _literal(self.params[node.name])
            self.terms[node] = code
            return code
        if isinstance(node, ir.SignalRef):
            if node.name not in self.signal_vars:
                var = f"s{len(self.signals)}"
                self.signals.append(node.name)
                self.signal_vars[node.name] = var
            self.terms[node] = self.signal_vars[node.name]
            return self.terms[node]
        var = self.fresh("t")
        if isinstance(node, ir.Neg):
            expr = f"-{self.term(node.arg)}"
        elif isinstance(node, ir.BinOp):
            x, y = self.term(node.lhs), self.term(node.rhs)
            if node.op == "/":
                if _is_literal(y) and float(eval(y, dict(self.ns))) != 0:
                    expr = f"{x} / {y}"
                else:
                    expr = f"{x} / {y} if {y} else NAN"  # undefined, as offline: E402
            else:
                expr = f"{x} {node.op} {y}"
        elif isinstance(node, ir.Pow):
            x = self.term(node.base)
            k = node.exponent
            expr = "1.0" if k == 0 else (x if k == 1 else (f"{x} * {x}" if k == 2 else f"_pow({x}, {k})"))
        elif isinstance(node, ir.Call):
            args = [self.term(a) for a in node.args]
            if node.func == "abs":
                expr = f"abs({args[0]})"
            elif node.func == "sqrt":
                expr = f"_sqrt({args[0]})"
            elif node.func in ("min", "max"):
                fn = "_fmin" if node.func == "min" else "_fmax"
                expr = args[0]
                for a in args[1:]:
                    expr = f"{fn}({expr}, {a})"
            else:
                fn = self.functions.get(node.func)
                if fn is None:
                    self.diags.error("E232", f"extern '{node.func}' has no implementation for the online monitor",
                                     node.span, f"register one on floats: doc.register('{node.func}', fn, "
                                                f"backend='online') (a numpy one is used if it takes floats)")
                    fn = _missing
                name = f"_ext_{node.func}"
                self.ns[name] = _float_result(fn)
                expr = f"{name}({', '.join(args)})"
        else:  # pragma: no cover - every core term class is handled
            raise TypeError(f"no online rule for {type(node).__name__}")
        kids = [self.terms[c] for c in node.children() if c in self.terms]
        if not isinstance(node, ir.Call) or node.func in ("abs", "sqrt", "min", "max"):
            if all(_is_literal(c) for c in kids):
                # A sub-term of numbers and params: fold it now (the same float operations as per sample).
                code = _literal(eval(expr, dict(self.ns)))
                self.terms[node] = code
                return code
        self.term_lines.append(f"{var} = {expr}")
        self.term_nodes.append((node, var))
        self.terms[node] = var
        return var

    # ---- formulas: one _Node each (shared sub-formulas once)
    def node(self, f: ir.Formula) -> _Node:
        if f in self.nodes:
            return self.nodes[f]
        sem = self.sem
        if isinstance(f, ir.Predicate):
            var = self.term(f.term)
            if not var.isidentifier():  # a constant predicate: give it a local
                v = self.fresh("t")
                self.term_lines.append(f"{v} = {var}")
                var = v
            self.predicates.append(var)
            n = _Node(f, "pred", var, 0, 0, [])
        elif isinstance(f, ir.BoolConst):
            var = self.fresh("t")
            self.term_lines.append(f"{var} = {'INF' if f.value else '(-INF)'}")
            n = _Node(f, "const", var, 0, 0, [])
        elif isinstance(f, (ir.Not, ir.And, ir.Or, ir.Iff)):
            kids = [self.node(c) for c in f.children() if isinstance(c, ir.Formula)]
            lat = max(c.latency for c in kids)
            kind = {ir.Not: "not", ir.And: "and", ir.Or: "or", ir.Iff: "iff"}[type(f)]
            n = _Node(f, kind, self.fresh("v"), lat, lat, kids)
        elif isinstance(f, ir.Temporal):
            iv = f.interval
            lo, hi = int(iv.lo), (None if iv.hi is None else int(iv.hi))
            if isinstance(f, (ir.Until, ir.Since)):
                kids = [self.node(f.lhs), self.node(f.rhs)]
            else:
                kids = [self.node(f.arg)]
            lin = max(c.latency for c in kids)
            if sem.exact and not self.realtime and hi is not None \
                    and isinstance(f, (ir.Always, ir.Eventually, ir.Historically, ir.Once)):
                op = _InlineWedge(lo, hi, isinstance(f, (ir.Always, ir.Historically)), f.future)
                op.lin = lin
            elif isinstance(f, (ir.Always, ir.Eventually)):
                op = sem.future_window(lo, hi, isinstance(f, ir.Always))
            elif isinstance(f, (ir.Historically, ir.Once)):
                op = sem.past_window(lo, hi, isinstance(f, ir.Historically))
            elif isinstance(f, ir.Until):
                op = _until(lo, hi, self.realtime)
            else:
                op = _since(lo, hi, sem)
            n = _Node(f, "temporal", self.fresh("v"), lin + op.delay, lin, kids, op)
        else:  # pragma: no cover
            raise TypeError(f"no online rule for {type(f).__name__}")
        n.index = len(self.order)
        self.nodes[f] = n
        self.order.append(n)
        return n

    # ---- the per-sample function
    def body(self, warm: bool) -> list[str]:
        """Lines computing every sub-formula of this sample from the signal locals ``s0, s1, ...``;
        ``warm`` adds the guards of the first samples (``j`` is the sample's index)."""
        lines = list(self.term_lines)
        if self.predicates:
            total = " + ".join(self.predicates)
            lines.append(f"_c = {total}")
            values = "".join(self.signal_vars[x] + ", " for x in self.signals)
            lines.append(f"if _c != _c: _nan_found(j, ({values}))")
        emitted: set = set()

        def aligned(child: _Node, target_latency: int, out: list) -> str:
            d = target_latency - child.latency
            if d == 0:
                return child.var
            key = (child.index, d)
            name = self.delay_names[key]
            var = f"{child.var}_d{d}"
            if key not in emitted:
                emitted.add(key)
                if warm:
                    out.append(f"if j >= {child.latency}: {name}.append({child.var})")
                    out.append(f"if j >= {target_latency}: {var} = {name}.popleft()")
                else:
                    out.append(f"{name}.append({child.var})")
                    out.append(f"{var} = {name}.popleft()")
            return var

        for n in self.order:
            if n.kind in ("pred", "const"):
                continue
            body: list[str] = []
            pre: list[str] = []
            args = [aligned(c, n.in_latency, pre) for c in n.children]
            if n.kind == "not":
                body.append(f"{n.var} = -{args[0]}")
            elif n.kind == "and":
                body += self.sem.fold(n.var, args, "min")
            elif n.kind == "or":
                body += self.sem.fold(n.var, args, "max")
            elif n.kind == "iff":
                body += self.sem.iff_code(n.var, args[0], args[1])
            else:
                if isinstance(n.op, _InlineWedge):
                    arg = args[0]
                    if not arg.isidentifier():
                        body.append(f"_x{n.index} = {arg}")
                        arg = f"_x{n.index}"
                    body += n.op.lines(f"_w{n.index}", arg, n.var)
                else:
                    body.append(f"{n.var} = _push{n.index}({', '.join(args)})")
            lines += pre
            if warm and n.in_latency > 0:
                lines.append(f"if j >= {n.in_latency}:")
                lines += ["    " + b for b in body]
            else:
                lines += body
        return lines

    def program(self) -> str:
        """Source of ``_factory()``, which returns the monitor's closures sharing one state:
        ``update(t, vals)``, ``step(vals)``, ``run(columns)`` (a whole trace), ``state()``, ``close()``."""
        sv = [self.signal_vars[s] for s in self.signals]
        loads = [f"{v} = vals[{s!r}]" for s, v in zip(self.signals, sv)]
        if sv:
            loads += [f"_c = {' + '.join(sv)}", "if _c - _c != 0.0: _bad_input(vals, j)"]
        top, lat = self.top.var, self.top.latency
        steady, warm = self.body(False), self.body(True)

        def block(lines, depth):
            return ["    " * depth + ln for ln in [*lines, "pass"]]

        out = ["def _factory():",
               "    j = 0", "    t0 = 0.0", "    t_prev = None", "    closed = False",
               "    def update(t, vals):",
               "        nonlocal j, t0, t_prev",
               "        if closed: _closed()",
               "        prev = t_prev",
               "        if t is not None:",
               "            if prev is not None:",
               "                _e = t - t0 - j * DT",
               "                if _e > OFF_GRID or _e < -OFF_GRID: _time_error(t, prev, j)",
               "            else:",
               "                t0 = t - j * DT",
               "            t_prev = t",
               "        try:",
               *block(loads, 3),
               *(block(steady, 3) if lat == 0 else [
                   f"            if j >= {lat}:",
                   *block(steady, 4),
                   "            else:",
                   *block(warm, 4),
                   "                j += 1",
                   "                return []"]),
               "        except KeyError as exc:",
               "            t_prev = prev",
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               "            t_prev = prev",
               "            _bad_input(vals, j)",
               "            raise",
               "        except BaseException:",
               "            t_prev = prev",
               "            raise",
               f"        k = j - {lat}",
               "        j += 1",
               f"        return [(t0 + k * DT, {top})]",
               "    def step(vals):",
               "        nonlocal j",
               "        if closed: _closed()",
               "        try:",
               *block(loads, 3),
               *(block(steady, 3) if lat == 0 else [
                   f"            if j >= {lat}:",
                   *block(steady, 4),
                   "            else:",
                   *block(warm, 4),
                   "                j += 1",
                   "                return None"]),
               "        except KeyError as exc:",
               "            _missing_signal(exc, vals, j)",
               "        except TypeError:",
               "            _bad_input(vals, j)",
               "            raise",
               "        j += 1",
               f"        return {top}",
               "    def run(columns, out):",
               "        nonlocal j",
               "        append = out.append",
               f"        for {', '.join(sv) + ',' if sv else '_'} in {'zip(*columns)' if sv else 'columns[0]'}:",
               f"            if j >= {lat}:",
               *block(steady, 4),
               f"                append({top})",
               "            else:",
               *block(warm, 4),
               "            j += 1",
               "    def state():",
               "        return j, t0, t_prev, closed",
               "    def close():",
               "        nonlocal closed",
               "        closed = True",
               "    return update, step, run, state, close",
               ""]
        return "\n".join(out)


def _missing(*args):  # pragma: no cover - only reached after a reported E232
    raise RuntimeError("extern without implementation")


def _float_result(fn):
    def call(*args):
        return float(fn(*args))
    return call


def _unbounded_message(node: ir.Temporal) -> tuple[str, ir.Span, str]:
    kw = node.keyword
    dual = {"always": "historically", "eventually": "once", "until": "since"}[kw]
    example = {"always": "always[0, 5] (...)", "eventually": "eventually[0, 5] (...)",
               "until": "f until[0, 5] g"}[kw]
    message = (f"'{kw}' without an upper bound cannot be monitored online: its value at time t depends on the "
               f"whole future of the trace, so it would never become final before the trace ends")
    help = (f"give it a bounded interval (e.g. {example}: final 5 s later), or look back with the past dual "
            f"'{dual}' (final at once), or check the recorded trace offline with 'stlc check' without --online")
    return message, node.span, help


# =========================================================================== the monitor


_UPDATE_DOC = """update(t, values) -> list[(time, robustness)]

Feed the next sample (time ``t`` in seconds, ``values`` a mapping signal -> number). Returns the values
that became final with it: ``[]`` during the first ``latency`` samples, then exactly one, for the sample
``latency`` samples back, stamped with its time ``t_0 + k dt``. Time stamps must advance by ``dt`` (E602);
``t = None`` skips the check. A failed update (E410/E411/E412/E402/E602) consumes nothing."""

_STEP_DOC = """step(values) -> float | None

:meth:`update` without time stamps: the robustness that became final with this sample (of the sample
``latency`` back), or ``None`` during the warm-up."""


class OnlineMonitor:
    """An incremental monitor of one spec: feed samples with :meth:`update`, end with :meth:`finish`.

    ``latency`` (samples) is the spec's future horizon: the value at sample ``k`` is returned by the
    update of sample ``k + latency``. ``params`` overrides param values in terms (interval bounds keep the
    document's values, as offline); ``functions`` implements externs on floats (default: the document's
    ``online`` implementations, else its ``numpy`` ones, called on floats). ``realtime=True`` bounds the
    cost of *every* update, not just the average (:mod:`stlc.online_realtime`: de-amortised windows and
    until, 2-3x the average cost per temporal operator; the same values).

    The per-sample methods are generated closures (instance attributes), so ``update = mon.update`` in a
    hot loop costs one plain call per sample:

    * ``update(t, values) -> list[(time, robustness)]``: feed sample ``j`` (time ``t``, one value per
      signal, a mapping); returns the values that became final with it: ``[]`` during the first
      ``latency`` samples, then exactly one, for sample ``j - latency``, stamped ``t_0 + (j - latency) dt``.
      Time stamps must advance by ``dt`` (E602); ``t = None`` skips the check (``t_0 = 0``).
    * ``step(values) -> float | None``: the same without time stamps, returning the bare value.
    """

    def __init__(self, doc, name: str, dt: float, semantics: Semantics = Standard(),
                 params: Optional[Mapping[str, float]] = None,
                 functions: Optional[Mapping[str, Callable]] = None, realtime: bool = False):
        self.doc = doc
        self.realtime = realtime
        self.name = name
        self.dt = float(dt)
        self.semantics = semantics
        formula = doc.discretised(name, dt)
        self.formula = formula
        fns = {**doc.functions("numpy"), **doc.functions("online"), **(functions or {})}
        diags = Collector()
        comp = _Compiler(formula, semantics, doc.param_env(params), fns, diags, realtime)
        diags.raise_if_any(SpecError, doc.sources)
        self._comp = comp
        self.signals: tuple[str, ...] = tuple(comp.signals)
        self.latency: int = comp.top.latency
        ns = dict(comp.ns)
        ns.update(_closed=self._closed, _time_error=self._time_error, _missing_signal=self._missing_signal,
                  _bad_input=self._bad_input, _nan_found=self._nan_found, DT=self.dt,
                  OFF_GRID=self.dt * TIME_TOLERANCE)
        for n in comp.order:
            if n.op is not None:
                ns[f"_push{n.index}"] = n.op.push
                if isinstance(n.op, _InlineWedge):
                    ns.update({f"_w{n.index}V": n.op.V, f"_w{n.index}I": n.op.I, f"_w{n.index}D": n.op.D})
        self._delays = {name: deque() for name in comp.delay_names.values()}
        ns.update(self._delays)
        self._source = comp.program()
        exec(compile(self._source, f"<stlc.online {name}>", "exec"), ns)
        self.update, self.step, self._run, self._state, self._close = ns["_factory"]()
        self.update.__doc__ = _UPDATE_DOC
        self.step.__doc__ = _STEP_DOC
        self._finished = False

    # ---- facts
    @property
    def latency_s(self) -> float:
        """Seconds between a sample and the update at which its value is final."""
        return self.latency * self.dt

    @property
    def samples(self) -> int:
        """How many samples have been fed."""
        return self._state()[0]

    def time_of(self, k: int) -> float:
        """The time stamp of sample ``k``: ``t_0 + k dt``."""
        return self._state()[1] + k * self.dt

    def finish(self) -> list[tuple[float, float]]:
        """End the trace: the remaining ``min(latency, samples)`` values, windows clipped at the end,
        as ``(time, robustness)`` pairs. Further updates are an error (E605)."""
        if self._finished:
            return []
        self._finished = True
        self._close()
        n = self.samples
        rest: dict[int, list] = {}
        sem = self._comp.sem
        for node in self._comp.order:
            if node.kind in ("pred", "const"):
                rest[node.index] = []
                continue
            lin = node.in_latency
            inputs = []
            for c in node.children:
                d = lin - c.latency
                vals = rest[c.index]
                if d:
                    vals = list(self._delays[self._comp.delay_names[(c.index, d)]]) + vals
                inputs.append(vals)
            if node.kind == "temporal":
                if isinstance(node.op, _InlineWedge):
                    node.op.count = max(0, n - lin)
                push = node.op.push
                out = []
                for xs in zip(*inputs):
                    v = push(*xs)
                    if v is not None:
                        out.append(v)
                out.extend(node.op.finish())
            elif node.kind == "not":
                out = [-x for x in inputs[0]]
            elif node.kind == "iff":
                out = [sem.iff(x, y) for x, y in zip(*inputs)]
            else:
                fold = sem.combine("min" if node.kind == "and" else "max")
                out = [fold(xs) for xs in zip(*inputs)]
            rest[node.index] = out
        top = self._comp.top
        values = [] if top.kind in ("pred", "const") else rest[top.index]
        first = max(0, n - self.latency)
        return [(self.time_of(first + i), v) for i, v in enumerate(values)]

    # ---- memory
    def buffer_sizes(self) -> list[tuple[str, list[int], int]]:
        """``(sub-formula, current buffer lengths, documented bound)`` for every temporal node and delay
        line: the memory is ``O(window)`` per node whatever the length of the stream."""
        from .printer import print_formula

        out = []
        for n in self._comp.order:
            if n.op is not None:
                out.append((print_formula(n.formula), n.op.sizes(), n.op.bound))
        for (ci, d), name in self._comp.delay_names.items():
            out.append((f"delay line of {print_formula(self._comp.order[ci].formula)} by {d}",
                        [len(self._delays[name])], d))
        return out

    # ---- errors (off the fast path)
    def _closed(self):
        raise TraceError([Diagnostic("E605", f"the online monitor of '{self.name}' is finished: "
                                             "no more samples can be fed", help="create a new monitor")])

    def _time_error(self, t, prev, j):
        step = t - prev
        if step <= 0:
            what = "does not advance" if step == 0 else "goes backwards"
            msg = (f"time {what} at sample {j}: t = {t:g} s after t = {prev:g} s; time stamps must increase by "
                   f"dt = {self.dt:g} s")
        else:
            gap = step / self.dt
            msg = (f"time stamps must advance by dt = {self.dt:g} s, but sample {j} at t = {t:g} s comes "
                   f"{step:g} s after the previous one ({gap:.6g} periods)")
        raise TraceError([Diagnostic("E602", msg, help="feed every sample once, in order (resample the stream "
                                                       "to a uniform period), or build the monitor with the "
                                                       "stream's period dt")])

    def _missing_signal(self, exc, values, j):
        from .diagnostics import did_you_mean

        name = exc.args[0] if exc.args else "?"
        if name not in self.signals:  # a KeyError from inside an extern: not ours
            raise exc
        decl = self.doc.scope.signals.get(name)
        raise TraceError([Diagnostic("E410", f"sample {j} has no value for signal '{name}' "
                                             f"(spec '{self.name}' needs it)",
                                     decl.span if decl is not None else ir.NOSPAN,
                                     did_you_mean(name, values) or f"signals needed: {', '.join(self.signals)}")],
                         self.doc.sources) from None

    def _bad_input(self, values, j):
        for s in self.signals:
            v = values[s]
            try:
                ok = math.isfinite(v)
            except TypeError:
                raise TraceError([Diagnostic("E411", f"signal '{s}' is not numeric at sample {j}: {v!r}")]) \
                    from None
            if not ok:
                raise TraceError([Diagnostic("E412", f"signal '{s}' is not finite (NaN or inf) at sample "
                                                     f"{j} (t = {self.time_of(j):g} s)")])
        # only an overflow of the finiteness check's sum: nothing is wrong

    def _nan_found(self, k, values):
        """A predicate is NaN at sample ``k``: find the innermost undefined term, as the offline monitor."""
        comp = self._comp
        env = {comp.signal_vars[s]: float(v) for s, v in zip(comp.signals, values)}
        ns = dict(comp.ns)
        for node, var in comp.term_nodes:
            expr = next(line for line in comp.term_lines if line.startswith(var + " = "))
            env[var] = eval(expr.split(" = ", 1)[1], ns, env)
        for node, var in comp.term_nodes:
            value = env[var]
            if value != value:
                operands = [self._value(env, comp.terms[c]) for c in node.children() if c in comp.terms]
                if not any(v != v for v in operands):
                    from .monitor import undefined_term

                    raise TraceError([undefined_term(node, operands, k, self.time_of(k))], self.doc.sources)
        # only inf + -inf in the check's sum: nothing is undefined

    def _value(self, env, code):
        return env[code] if code in env else float(eval(code, dict(self._comp.ns)))

    def __repr__(self) -> str:
        return (f"OnlineMonitor({self.name!r}, dt={self.dt:g}, latency={self.latency} samples, "
                f"signals={list(self.signals)}, semantics={self.semantics})")


def stream_signal(doc, name: str, signals: Mapping[str, Any], dt: float, semantics: Semantics = Standard(),
                  check_horizon: bool = True, params: Optional[Mapping[str, float]] = None, **options):
    """Stream a whole recorded trace through :class:`OnlineMonitor` and return the robustness at every
    sample (a numpy array), equal to the offline :meth:`stlc.Document.robustness` everywhere (the tail
    comes from :meth:`OnlineMonitor.finish`). The trace is validated as offline (``check_horizon``: E403
    on a trace shorter than the spec's horizon)."""
    import numpy as np

    checked = doc.check_signals(name, signals, dt, check_horizon)
    mon = OnlineMonitor(doc, name, dt, semantics=semantics, params=params, **options)
    columns = [checked[s].tolist() for s in mon.signals] or [range(checked.n)]
    out: list = []
    mon._run(columns, out)
    out.extend(v for _, v in mon.finish())
    return np.asarray(out, dtype=float)


# =========================================================================== early stopping


class ViolationWatch:
    """A sound early verdict for the specs a run checks at ``t = 0``.

    The robustness at 0 of ``always[a, b] psi`` is ``min`` over ``k in [a, b]`` of ``psi(k)``; of a
    conjunction, the ``min`` of its conjuncts. So every final value of ``psi`` inside the window is an
    upper bound of the spec's robustness, and once one is negative the spec is violated whatever comes
    next: :meth:`update` returns ``True`` then (and :attr:`reason` says where). Conjuncts of another form
    are monitored whole (their value at 0 when final); a conjunct that cannot be monitored online (an
    unbounded ``eventually``, say) is skipped: it can only fail at the end of the run, offline.

    >>> import stlc
    >>> doc = stlc.loads("signal x\\nspec s = always (x > 0)")
    >>> watch = ViolationWatch(doc, "s", dt=0.1)
    >>> [watch.update(0.1 * i, {"x": v}) for i, v in enumerate([1.0, 0.5, -0.2, 3.0])]
    [False, False, True, True]
    >>> watch.bound, watch.reason
    (-0.2, 'always (x >= 0) is violated: x >= 0 has robustness -0.2 at t = 0.2 s')
    """

    def __init__(self, doc, name: str, dt: float, semantics: Semantics = Standard(), threshold: float = 0.0):
        from .printer import print_formula

        formula = doc.formula(name)
        conjuncts = formula.args if isinstance(formula, ir.And) else (formula,)
        self.dt = float(dt)
        self.threshold = threshold
        self.bound = INF           # an upper bound of rho(0) from the final values so far
        self.violated = False
        self.reason: Optional[str] = None
        self.skipped: list[str] = []
        self._parts = []           # [monitor, lo, hi, text, inner text or None]
        self._j = 0
        for c in conjuncts:
            text = print_formula(c)
            if isinstance(c, ir.Always):
                sub = _sub_document(doc, c.arg)
                lo = _samples(c.interval.lo, dt)
                hi = None if c.interval.hi is None else _samples(c.interval.hi, dt)
                try:
                    mon = OnlineMonitor(sub, "psi", dt, semantics=semantics)
                except SpecError:
                    self.skipped.append(text)
                    continue
                self._parts.append([mon, lo, hi, text, print_formula(c.arg)])
            else:
                sub = _sub_document(doc, c)
                try:
                    mon = OnlineMonitor(sub, "psi", dt, semantics=semantics)
                except SpecError:
                    self.skipped.append(text)
                    continue
                self._parts.append([mon, 0, 0, text, None])
        #: the signals :meth:`update` reads
        self.signals = tuple(sorted({s for p in self._parts for s in p[0].signals}))

    def update(self, t: Optional[float], values: Mapping[str, float]) -> bool:
        """Feed one sample; ``True`` once the spec is certainly violated (robustness below threshold)."""
        j = self._j
        self._j = j + 1
        for part in self._parts:
            mon, lo, hi, text, inner = part
            if mon is None:
                continue
            out = mon.update(t, values)
            if out:
                k = j - mon.latency
                if k >= lo:
                    self._observe(out[0][1], out[0][0], text, inner)
                if hi is not None and k >= hi:
                    part[0] = None   # every value in the window is final: this part is done
        return self.violated

    def finish(self) -> bool:
        """End of the run: the last values (windows clipped at the end) are final too."""
        n = self._j
        for part in self._parts:
            mon, lo, hi, text, inner = part
            if mon is None:
                continue
            for i, (time, value) in enumerate(mon.finish()):
                k = max(0, n - mon.latency) + i
                if k >= lo and (hi is None or k <= hi):
                    self._observe(value, time, text, inner)
            part[0] = None
        return self.violated

    def _observe(self, value, time, text, inner):
        if value < self.bound:
            self.bound = value
        if not self.violated and value < self.threshold:
            self.violated = True
            if inner is None:
                self.reason = f"{text} is violated at t = 0 (robustness {value:g})"
            else:
                self.reason = f"{text} is violated: {inner} has robustness {value:g} at t = {time:g} s"


def early_stop(doc, name: str, dt: float, semantics: Semantics = Standard()) -> ViolationWatch:
    """The simulator's hook: ``watch = early_stop(doc, name, dt)``; each sample ``if watch.update(t, values):
    stop`` (see :class:`ViolationWatch`)."""
    return ViolationWatch(doc, name, dt, semantics)


def _samples(seconds: float, dt: float) -> int:
    return int(round(seconds / dt))


class _SubDocument:
    """A document view whose only spec is one core sub-formula (for :class:`ViolationWatch`)."""

    def __init__(self, doc, formula):
        self._doc = doc
        self._formula = formula
        self.sources = doc.sources
        self.scope = doc.scope

    def discretised(self, name, dt):
        from . import passes

        diags = Collector()
        out = passes.discretise(self._formula, dt, diags)
        diags.raise_if_any(SpecError, self.sources)
        return out

    def functions(self, backend):
        return self._doc.functions(backend)

    def param_env(self, params=None):
        return self._doc.param_env(params)


def _sub_document(doc, formula):
    return _SubDocument(doc, formula)
