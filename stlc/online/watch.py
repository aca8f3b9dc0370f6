"""Sound early verdicts for a run: :class:`ViolationWatch` and :func:`early_stop`."""

from __future__ import annotations

import math
from typing import Mapping, Optional

from .. import ir
from ..diagnostics import Collector, SpecError
from ..semantics import Semantics, Standard
from .monitor import OnlineMonitor

INF = math.inf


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
        from ..printer import print_formula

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
        from .. import passes

        diags = Collector()
        out = passes.discretise(self._formula, dt, diags)
        diags.raise_if_any(SpecError, self.sources)
        return out

    def compiled(self, name, dt):
        """The sub-formula compiled as :func:`stlc.compiled.compile_spec` compiles a spec (the shared
        graph and its per-node horizon and history, by the same passes)."""
        from .. import passes
        from ..compiled import compile_formula

        formula = self.discretised(name, dt)
        used = passes.signals_of(formula)
        return compile_formula(formula, name, dt, signals=[s for s in self.scope.signals if s in used],
                               span=self._formula.span, sources=self.sources)

    def functions(self, backend):
        return self._doc.functions(backend)

    def param_env(self, params=None):
        return self._doc.param_env(params)


def _sub_document(doc, formula):
    return _SubDocument(doc, formula)
