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
The monitor is built from the compiled spec (:meth:`stlc.Document.compiled`, a
:class:`~stlc.compiled.CompiledSpec`): one stream node per node of its shared graph, in its post-order.
Every sub-formula ``phi`` gets a *latency* ``d(phi)`` in samples, which *is* the compiled spec's
horizon of that node (``compiled.horizon_of[phi]``, defined once, by :func:`stlc.passes.reach_rule`; the
same number gives E403 and the MPC horizon): its value at sample ``k`` is final once sample ``k + d`` has arrived,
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
``O(b)`` per temporal node, plain Python floats and preallocated lists, no numpy per sample)
-----------------------------------------------------------------------------------------------------

* ``always/eventually[a, b]`` (future) and ``historically/once[a, b]`` (past), standard semantics:
  van Herk / Gil-Werman blocks generated inline (:class:`~stlc.online.windows.InlineWindow`): the min of
  the last ``L = b - a + 1`` inputs is ``min(S[p + 1], r)`` with ``S`` the suffix minima of the previous
  block of ``L`` inputs, ``r`` the running minimum of the current one and ``p`` the position in it; one
  backward pass of ``L`` steps when a block completes. Per sample: a list store, two comparisons, an
  index; no deque, no allocation; measured faster than Lemire's monotone wedge (two deques, four method
  calls a sample), which remains for the realtime monitor's helpers and the ``a`` samples of ``until``.
  A past window ``[k-b, k-a]`` delays its input by ``a`` samples first (a ring); an unbounded past
  window is a running min/max. Delay lines are preallocated rings indexed by ``j mod d``.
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

  Worst case, not amortised: the block pass (of ``until`` and of the windows) makes one update in ``L``
  cost ``O(L)`` (about 0.13 us per
  sample of the window: ~40 us for ``L = 300``, ~270 us for a 1 s window at 2 kHz); a wedge pops ``O(L)``
  values after a monotone run of ``L`` samples. ``OnlineMonitor(..., realtime=True)`` bounds every
  update instead (:mod:`stlc.online.realtime`: blocks of ``L/2`` whose backward pass is spread over the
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

Compiled to C: ``OnlineMonitor(..., native=True)`` (:mod:`stlc.online.native`) runs ``update``,
``step`` and ``update_many`` as a CPython extension generated from the same nodes, with the same float
operations (the same bits), and ``finish`` for a spec of windows, ``until[0, b]`` and connectives;
every error and every other method hand the state to the Python program (built then) and take it back. It needs a C compiler and Python's headers (else a warning and the Python program); the
first monitor of a spec compiles it (about a second, cached on disk).

Blocks of samples: :meth:`OnlineMonitor.update_many` feeds ``n`` samples at once and returns exactly
what ``n`` updates return (:mod:`stlc.online.blocks`: numpy over the whole block for predicates,
connectives, delays and windows; the generated loop for specs with ``until``/``since``).

Interval robustness (RoSI) and eager verdicts: ``OnlineMonitor(..., intervals=True)`` records the values
that are final at once; :meth:`OnlineMonitor.pending` gives ``(t_k, lo, hi)`` for each sample not final
yet, an interval that holds its final value for every continuation of the trace (values and length), and
:meth:`OnlineMonitor.verdicts` the samples whose sign is decided (``lo > 0`` satisfied, ``hi < 0``
violated) before their value is final (:mod:`stlc.online.intervals`).

Early stopping (the simulator): :class:`ViolationWatch` turns a spec of the form ``always[a, b] psi`` (``b``
may be unbounded), or a conjunction with such conjuncts, into a *sound* early verdict: the robustness at
``t = 0`` of ``always psi`` is the minimum of the final values of ``psi``, so it is known to be negative as
soon as one of them is, long before the window (or the run) ends.
"""

from ..trace import TIME_TOLERANCE
from .monitor import OnlineMonitor, stream_signal
from .watch import ViolationWatch, early_stop

__all__ = ["OnlineMonitor", "stream_signal", "ViolationWatch", "early_stop", "TIME_TOLERANCE"]
