"""A spec compiled for one sampling period: what every evaluator and backend starts from.

:meth:`stlc.Document.compiled` builds a :class:`CompiledSpec` once per ``(spec, dt)`` and caches it.
It holds the discretised core formula (interval bounds in samples) as a shared graph -- a ``def``
used twice is one node, so a spec of nested shared definitions stays linear in size -- and, computed
once by linear passes over that graph:

* ``nodes``: every distinct sub-formula and term, children before parents;
* ``horizon[node]`` / ``history[node]``: how many samples after / before ``k`` the value of ``node``
  at ``k`` reads (:func:`stlc.passes.horizon`). The horizon is the same for every semantics: each
  operator reads only its window, under the smooth semantics too
  (:meth:`stlc.semantics.Semantics.until`). It is the latency of the online monitor, the ``E403``
  "trace too short" check and the MPC's prediction horizon;
* the tables of what the spec reads: ``signals``, ``params`` and ``externs`` in declaration order;
* ``span`` and ``sources``, for located diagnostics.

A backend lowers a compiled spec; the document validates the signals first (one set of messages for
every backend).

Offline evaluation without per-call set-up (:mod:`stlc.evaluator`)::

    ev = doc.compiled("safe", 0.01).evaluator()          # or evaluator("logsumexp:10", {"v_max": 2})
    rho = ev(signals)                                     # (N,) or, for (B, N) signals, (B, N)

:meth:`CompiledSpec.evaluator` plans the node order, the rules, the param values and the signal
checks once; a call does the array work and cheap checks, and returns exactly what
``doc.robustness(name, signals, dt, semantics, params=params)`` returns (which runs the same cached
evaluator), with the same diagnostics for bad input.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional

from . import ir, passes


@dataclass(frozen=True, eq=False)
class CompiledSpec:
    name: str
    dt: float
    formula: ir.Formula                  # discretised core; equal sub-formulas are one node
    nodes: tuple                         # distinct nodes, post-order
    horizon_of: Mapping[ir.Node, float]  # samples ahead, per node (inf if unbounded)
    history_of: Mapping[ir.Node, float]  # samples back, per node
    signals: tuple[str, ...]
    params: tuple[str, ...]
    externs: tuple[str, ...]
    span: ir.Span
    sources: Mapping[str, str]
    document: Any = field(default=None, repr=False)      # the Document it was compiled from
    _evaluators: dict = field(default_factory=dict, repr=False)
    _online: dict = field(default_factory=dict, repr=False)   # stlc.online.compiler.compiler_for

    def evaluator(self, semantics: Any = None, params: Optional[Mapping[str, Any]] = None):
        """The offline numpy evaluator of this spec (:class:`stlc.evaluator.Evaluator`), built once
        per semantics, param values and extern implementations and cached.

        ``semantics`` and ``params`` are those of :meth:`stlc.Document.robustness` (a
        :class:`~stlc.semantics.Semantics`, ``None`` or its spelling; ``None`` or a mapping of param
        overrides, E203/E214 here); externs use the numpy implementations registered now (E232 if
        one is missing). ``ev(signals, check_horizon=True)`` returns the robustness signal."""
        plain = params is None and not self.externs
        if plain:   # the common call, kept cheap: keyed by the argument as given
            try:
                found = self._evaluators.get(semantics)
            except TypeError:
                found = None
            if found is not None:
                return found
        from .evaluator import Evaluator
        from .semantics import as_semantics

        given, semantics = semantics, as_semantics(semantics)
        doc = self.document
        if doc is None:
            raise TypeError("this CompiledSpec was built without its Document: get one from doc.compiled(name, dt)")
        env = doc.param_env(params, numeric=True)
        functions = doc.extern_functions(self.name) if self.externs else {}
        key = semantics if plain else (semantics, None if params is None else tuple(env.items()),
                                       tuple(functions.items()))
        try:
            found = self._evaluators.get(key)
        except TypeError:   # an unhashable semantics or param value: not cached
            return Evaluator(self, semantics, env, functions)
        if found is None:
            if len(self._evaluators) >= 32:   # a bounded cache: drop the oldest
                self._evaluators.pop(next(iter(self._evaluators)))
            found = self._evaluators[key] = Evaluator(self, semantics, env, functions)
        if plain:
            try:
                self._evaluators[given] = found
            except TypeError:
                pass
        return found

    @property
    def horizon(self) -> float:
        """Samples after ``k`` that the spec's value at ``k`` reads (``inf`` if unbounded)."""
        return self.horizon_of[self.formula]

    @property
    def history(self) -> float:
        return self.history_of[self.formula]

    def samples_needed(self) -> float:
        """The shortest trace whose value at ``t = 0`` depends on no clipped window."""
        return self.horizon + 1 if math.isfinite(self.horizon) else math.inf


def compile_spec(doc, name: str, dt: float) -> CompiledSpec:
    """Build the :class:`CompiledSpec` of spec ``name`` of ``doc`` at period ``dt`` (E304/E305 as
    :meth:`stlc.Document.discretised`). Prefer :meth:`stlc.Document.compiled`, which caches it."""
    info = doc.info(name)
    return compile_formula(doc.discretised(name, dt), name, dt, signals=info.signals, params=info.params,
                           externs=info.externs, span=doc.scope.specs[name].span, sources=doc.sources,
                           document=doc)


def compile_formula(formula: ir.Formula, name: str, dt: float, *, signals, params=(), externs=None,
                    span: ir.Span = ir.NOSPAN, sources: Optional[Mapping[str, str]] = None, document=None) -> CompiledSpec:
    """The :class:`CompiledSpec` of an already discretised core ``formula`` (a spec's, or a
    sub-formula's, as the online violation watch compiles each clause): the per-node horizon and
    history by the same linear passes. ``externs`` defaults to the calls found in ``formula``."""
    horizon_of = passes.fold_all(formula, passes.reach_rule(look_future=True))
    history_of = passes.fold_all(formula, passes.reach_rule(look_future=False))
    if externs is None:
        externs = tuple(sorted(passes.externs_of(formula)))
    return CompiledSpec(name, float(dt), formula, tuple(horizon_of), horizon_of, history_of, tuple(signals),
                        tuple(params), tuple(externs), span, {} if sources is None else sources, document)
