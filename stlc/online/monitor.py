"""The :class:`OnlineMonitor` and :func:`stream_signal`."""

from __future__ import annotations

import math
import warnings
import weakref
from collections import deque
from contextlib import contextmanager
from typing import Any, Callable, Mapping, Optional

import numpy as np

from .. import ir
from ..diagnostics import Collector, Diagnostic, SpecError, TraceError
from ..semantics import Semantics, Standard
from ..trace import (
    TIME_TOLERANCE,  # sample j may sit this fraction of dt off t0 + j dt, as offline
)
from .blocks import BlockKernel, numpy_block, vectorisable
from .codegen import Program, code_object
from .compiler import compiler_for
from .intervals import leaves_of, record_length
from .pending import PendingIntervals
from .windows import InlineWindow, suffix_extremum

INF = math.inf
NAN = math.nan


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
    cost of *every* update, not just the average (:mod:`stlc.online.realtime`: de-amortised windows and
    until, 2-3x the average cost per temporal operator; the same values). ``native=True`` runs ``update``,
    ``step`` and ``update_many`` as C compiled for this spec (:mod:`stlc.online.native`: the same values, 2.5-4x faster a
    sample, ``since`` excepted; :attr:`native` says whether it could, a ``RuntimeWarning`` why not).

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
                 functions: Optional[Mapping[str, Callable]] = None, realtime: bool = False,
                 intervals: bool = False, native: bool = False):
        self.doc = doc
        self.realtime = realtime
        self.name = name
        self.dt = float(dt)
        self.semantics = semantics
        compiled = doc.compiled(name, dt)
        self.compiled = compiled
        self.formula = compiled.formula
        fns = {**doc.functions("numpy"), **doc.functions("online"), **(functions or {})}
        diags = Collector()
        comp = compiler_for(compiled, semantics, doc.param_env(params), fns, diags, realtime)
        if intervals and not comp.sem.exact and not diags:
            diags.error("E603", f"interval robustness of pending samples is computed under the standard "
                                f"semantics only, not {semantics}", compiled.span,
                        "use Standard() with intervals=True, or stream without intervals")
        diags.raise_if_any(SpecError, doc.sources)
        self._comp = comp
        self.signals: tuple[str, ...] = tuple(comp.signals)
        self.latency: int = comp.top.latency
        self.intervals = bool(intervals)
        self._leaves = leaves_of(comp.top) if intervals else []
        self._record: deque = deque(maxlen=record_length(comp.top) if intervals else 1)
        self._rosi = PendingIntervals(self.formula, self._leaves, self._record.maxlen) if intervals else None
        self._decided: set = set()
        record = tuple(leaf.var for leaf in self._leaves)
        self._source = comp.sources.get((self.dt, record))   # shared by a spec's renewed compilers
        if self._source is None:
            self._source = comp.sources[self.dt, record] = Program(comp, self.dt, self.dt * TIME_TOLERANCE,
                                                                   record).source()
        self._finished = False
        #: whether update/step run the compiled C program (:mod:`stlc.online.native`)
        self.native = False
        self._native = None
        if not (native and self._go_native(comp, intervals)):
            self._program()

    def _program(self):
        """Build the generated Python program on this monitor's operators: ``(ns, closures)``. A native
        monitor builds it when it first hands a sample over (or never: :func:`stlc.online.native.attach`);
        its update, step and state stay the kernel's."""
        comp = self._comp = self._comp.renew()   # this monitor's own operators (the kept compile's are never fed)
        ns = dict(comp.ns)
        # the generated code's error paths reach the monitor through a weak reference: a bound method
        # in its globals would make monitor -> closures -> globals -> monitor a cycle, and every
        # monitor garbage for the cyclic collector (a full collection took ~60 ms here)
        me = weakref.ref(self)
        ns.update({name: _weak_method(me, name) for name in
                   ("_closed", "_time_error", "_missing_signal", "_bad_input", "_nan_found", "_materialise")})
        ns.update(_suffix=suffix_extremum, DT=self.dt, OFF_GRID=self.dt * TIME_TOLERANCE)
        for n in comp.order:
            if isinstance(n.op, InlineWindow):
                ns[f"_W{n.index}"] = n.op
            elif n.op is not None:
                ns[f"_push{n.index}"] = n.op.push
        self._delays = {name: [0.0] * d for (_, d), name in comp.delay_names.items()}
        ns.update(self._delays)
        ns["_rec"] = self._record.append
        exec(code_object(self._source, f"<stlc.online {self.name}>"), ns)
        closures = ns.pop("_factory")()   # popped: ns -> _factory -> its globals ns would be a cycle
        update, step, self._run, self._many, state, self._set_time, self._close, self._sync, load = closures
        if self._native is None:
            self.update, self.step, self._state = update, step, state
            self.update.__doc__ = _UPDATE_DOC
            self.step.__doc__ = _STEP_DOC
        self._kernel = BlockKernel(comp, ns, self._delays, load) if vectorisable(comp) else None
        if self._kernel is not None:
            self._kernel.leaves = tuple(self._leaves)
        return ns, closures

    def _bind_program(self) -> None:
        """The native kernel's ``binder``: build the Python program and attach it to the kernel."""
        from .native import bind

        bind(self._native, self, *self._program())

    def _go_native(self, comp, intervals: bool) -> bool:
        from .native import attach, unsupported

        why = unsupported(comp, intervals)
        kernel = None
        if why is None:
            kernel, why = attach(self, self._program, _weak_method(weakref.ref(self), "_bind_program"))
        if kernel is None:
            warnings.warn(f"stlc: the native online monitor of '{self.name}' is not available ({why}); "
                          "it runs the Python program", RuntimeWarning, stacklevel=4)
            return False
        self._native, self.native = kernel, True
        self.update, self.step, self._state = kernel.update, kernel.step, kernel.state
        return True

    #: what the Python program defines (:meth:`_program`), built on first use by a native monitor
    _PROGRAM = frozenset({"_run", "_many", "_set_time", "_close", "_sync", "_kernel", "_delays"})

    def __getattr__(self, name):
        if name in OnlineMonitor._PROGRAM and self.__dict__.get("_native") is not None:
            self._native.to_py()    # builds and binds the program (the kernel's binder), state copied in
            self._native.from_py()
            return self.__dict__[name]
        raise AttributeError(f"'OnlineMonitor' object has no attribute '{name}'")

    @contextmanager
    def _python_state(self):
        """The Python program holds the state inside (a no-op unless :attr:`native`): the C kernel's
        state is copied into it before, and taken back after, whatever the body raised."""
        kernel = self._native
        if kernel is None:
            yield
            return
        kernel.to_py()
        try:
            yield
        finally:
            kernel.from_py()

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
        if self._native is not None:
            out = self._native.finish()   # None: the Python program's finish is needed (a Python operator)
            if out is not None:   # closed in C (the Python program, if built later, is told so)
                self._finished = True
                return out
        with self._python_state():
            return self._finish()

    def _finish(self) -> list[tuple[float, float]]:
        self._finished = True
        self._close()
        self._materialise()
        self._sync()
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
                    ring = self._delays[self._comp.delay_names[(c.index, d)]]
                    held = max(0, n - c.latency) - max(0, n - lin)   # pushed, not yet read
                    vals = [ring[i % d] for i in range(n - held, n)] + vals
                inputs.append(vals)
            if node.kind == "temporal":
                if isinstance(node.op, InlineWindow):
                    node.op.count = max(0, n - lin)
                    out = node.op.push_many(inputs[0])
                else:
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
        return self._stamped(values, n, self.time_of(0))

    # ---- blocks of samples
    def update_many(self, times, columns: Mapping[str, Any]) -> list[tuple[float, float]]:
        """Feed a block of ``n`` samples at once: ``times`` (``n`` time stamps, ``None`` or a list of
        ``None``s to skip the check as :meth:`update` does), ``columns`` a mapping signal -> ``n``
        values. Returns what ``n`` calls of :meth:`update` would have returned, concatenated: the same
        values, times and errors (E413 if the lengths differ, before anything is fed).

        A block of at least :attr:`BlockKernel.min_block` samples of a spec of windows, delays and
        connectives, all numbers finite and on the time grid (checked with numpy), is computed node by
        node with numpy (:mod:`stlc.online.blocks`). Any other block runs :meth:`update`'s generated
        body in one loop, without a call per sample; an error stops it at the same sample with the same
        message as :meth:`update`, the samples before consumed (their values are on the exception as
        ``exc.partial``)."""
        j0, t0, t_prev, closed = self._state()
        if closed:
            self._closed()
        lengths = {f"signal '{s}'": _length(columns[s]) for s in self.signals if s in columns}
        if times is not None:
            lengths["times"] = _length(times)
        if len(set(lengths.values())) > 1:
            raise TraceError([Diagnostic("E413", "the block's columns have different lengths: " + ", ".join(
                f"{k} {v}" for k, v in lengths.items()), help="give update_many one value per sample "
                                                              "and signal")])
        n = next(iter(lengths.values()), None)
        if n is None:
            raise TypeError("update_many of a spec that reads no signal needs the time stamps (or a list of "
                            "Nones) to know the block's length")
        if any(s not in columns for s in self.signals):
            return self._one_by_one(times, columns, max(n, 1))    # E410 from the first sample
        if self._native is None and self._kernel is not None and n >= self._kernel.min_block:
            with self._python_state():
                values = numpy_block(self, j0, t0, t_prev, times, columns, n)
            if values is not None:
                return values
        out: list = []
        cols = [_as_list(columns[s]) for s in self.signals]
        stamps = _as_list(times) if times is not None else [None] * n
        try:
            if self._native is None:
                self._many(stamps, cols, out)
                return out
            # the C loop; a sample it hands over (an error, a numpy first stamp) is fed to update
            i = self._native.many(stamps, cols, out, 0)
            while i < n:
                out += self.update(stamps[i], {s: c[i] for s, c in zip(self.signals, cols)})
                i = self._native.many(stamps, cols, out, i + 1)
        except TraceError as exc:
            exc.partial = out
            raise
        return out

    def _materialise(self) -> None:
        """Write the windows' lists that a numpy block left lazy (before any per-sample code runs)."""
        if self._kernel is not None and self._kernel.stale:
            self._kernel.materialise()

    def _stamped(self, values: list, j0: int, t0: float) -> list[tuple[float, float]]:
        """``(t_0 + k dt, value)`` for the values that became final in a block started at sample ``j0``."""
        k0 = max(0, j0 - self.latency)
        times = t0 + np.arange(k0, k0 + len(values)) * self.dt
        return list(zip(times.tolist(), values))

    def _one_by_one(self, times, columns, n: int) -> list[tuple[float, float]]:
        out: list = []
        update = self.update
        try:
            for i in range(n):
                out += update(None if times is None else times[i],
                              {s: columns[s][i] for s in self.signals if s in columns})
        except TraceError as exc:
            exc.partial = out
            raise
        return out

    # ---- interval robustness (RoSI) and eager verdicts
    def pending(self) -> list[tuple[float, float, float]]:
        """``(t_k, lo, hi)`` for every sample whose value is not final yet (the last ``latency``
        samples): the final value of sample ``k`` lies in ``[lo, hi]`` whatever the trace does next
        (any values, any length; :mod:`stlc.online.intervals`). Needs ``intervals=True``; standard
        semantics. ``[]`` after :meth:`finish`."""
        return self._pending(self._state()[1])

    def verdicts(self) -> list[tuple[float, bool, float, float]]:
        """Eager verdicts that became known since the last call: ``(t_k, satisfied, lo, hi)`` for each
        pending sample ``k`` whose interval no longer holds ``0`` (``lo > 0``: satisfied, ``hi < 0``:
        violated), each sample once. Sound: the final value has the same sign. A sample whose sign is
        decided only by its final value (at the latency, from :meth:`update`) is not repeated here."""
        out = []
        decided = self._decided
        for k, lo, hi in self._pending():
            if k not in decided and (lo > 0 or hi < 0):
                decided.add(k)
                out.append((self.time_of(k), lo > 0, lo, hi))
        oldest = self.samples - self.latency
        self._decided = {k for k in decided if k >= oldest}
        return out

    def _pending(self, t0: float | None = None) -> list[tuple[float, float, float]]:
        """``(k, lo, hi)`` per pending sample ``k``; with ``t0``, ``(time_of(k), lo, hi)``."""
        if not self.intervals:
            raise ValueError("build the monitor with intervals=True to get the intervals of pending samples")
        if self._finished:
            return []
        return self._rosi(self._record, self.samples, self.latency, t0, self.dt)

    # ---- memory
    def buffer_sizes(self) -> list[tuple[str, list[int], int]]:
        """``(sub-formula, current buffer lengths, documented bound)`` for every temporal node and delay
        line: the memory is ``O(window)`` per node whatever the length of the stream."""
        from ..printer import print_formula

        out = []
        with self._python_state():   # a native monitor's operators hold its state only once copied
            for n in self._comp.order:
                if n.op is not None:
                    out.append((print_formula(n.formula), n.op.sizes(), n.op.bound))
        for ci, d in self._comp.delay_names:
            held = min(d, max(0, self.samples - self._comp.order[ci].latency))
            out.append((f"delay line of {print_formula(self._comp.order[ci].formula)} by {d}", [held], d))
        return out

    # ---- errors (off the fast path)
    def _closed(self):
        raise TraceError([Diagnostic("E605", f"the online monitor of '{self.name}' is finished: "
                                             "no more samples can be fed", help="create a new monitor")])

    def _time_error(self, t, prev, j):
        if not math.isfinite(t):
            raise TraceError([Diagnostic("E602", f"time stamp of sample {j} is not finite: t = {t!r}",
                                         help="feed finite time stamps that advance by dt, or t = None")])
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
        from ..diagnostics import did_you_mean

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
                raise TraceError([Diagnostic("E411", f"signal '{s}' is not numeric at sample {j}: {v!r}")])\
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
                    from ..monitor import undefined_term

                    raise TraceError([undefined_term(node, operands, k, self.time_of(k))], self.doc.sources)
        # only inf + -inf in the check's sum: nothing is undefined

    def _value(self, env, code):
        return env[code] if code in env else float(eval(code, dict(self._comp.ns)))

    def __repr__(self) -> str:
        return (f"OnlineMonitor({self.name!r}, dt={self.dt:g}, latency={self.latency} samples, "
                f"signals={list(self.signals)}, semantics={self.semantics})")


def _weak_method(ref, name: str):
    """``ref().name(*args)``: a monitor's method for its generated code, without a strong reference
    (a dropped monitor is freed at once, no cycle). Its ``update`` kept alone outlives it: then a
    sample that needs the monitor (an error to report, a hand-over) says so."""
    def call(*args):
        mon = ref()
        if mon is None:
            raise RuntimeError(f"an OnlineMonitor was dropped while its update/step is still in use (its "
                               f"{name.lstrip('_')} needs it): keep the monitor, e.g. mon = doc.online(...); "
                               f"update = mon.update")
        return getattr(mon, name)(*args)
    call.__name__ = name
    return call


def _as_list(values) -> list:
    return values.tolist() if isinstance(values, np.ndarray) else list(values)


def _length(values) -> int:
    try:
        return len(values)
    except TypeError:
        raise TypeError(f"update_many takes sequences of values, got {type(values).__name__}") from None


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
    with mon._python_state():
        mon._run(columns, out)
    out.extend(v for _, v in mon.finish())
    return np.asarray(out, dtype=float)
