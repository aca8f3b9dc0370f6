"""Loading spec files and the public :class:`Document` API.

``import "common.stl"`` is resolved relative to the importing file; an imported file's declarations
are visible to the importer (transitively). A cycle of imports or a missing file is an error (E220,
E221). A name declared twice, in one file or across imports, is E204.
"""

from __future__ import annotations

import math
import os
from collections import abc
from dataclasses import dataclass
from functools import cached_property
from pathlib import Path
from typing import Any, Callable, Mapping, Optional, Sequence

from . import ir, passes
from .diagnostics import Collector, Diagnostic, SpecError, TraceError, did_you_mean
from .semantics import Semantics, Standard
from .syntax import parse


def load(path: str | os.PathLike, params: Optional[Mapping[str, float]] = None) -> "Document":
    """Load a ``.stl`` file (and its imports). Raises :class:`SpecError` with every diagnostic."""
    path = Path(path)
    try:
        text = path.read_text()
    except OSError as exc:
        raise SpecError([Diagnostic("E221", f"cannot read spec file: {exc.strerror or exc}", ir.Span(str(path)))]) from None
    return loads(text, str(path), params)


def loads(text: str, file: str = "<string>", params: Optional[Mapping[str, float]] = None) -> "Document":
    """Load a spec from a string; imports resolve relative to ``file``'s folder."""
    try:
        return _loads(text, file, params)
    except RecursionError:
        raise SpecError([Diagnostic("E103", "the spec is nested too deeply to compile", ir.Span(file),
                                    "name inner parts with 'def' to flatten it")]) from None


def _loads(text: str, file: str, params: Optional[Mapping[str, float]]) -> "Document":
    sources: dict[str, str] = {file: text}
    diags = Collector()
    scope = passes.Scope()
    root = _load_module(text, file, scope, diags, sources, stack=[])
    values = passes.param_values(scope, dict(params or {}), diags, file) if root is not None else {}
    doc = Document(root, scope, values, sources, diags, dict(params or {}))
    diags.raise_if_any(SpecError, sources)
    return doc


def _load_module(text, file, scope, diags, sources, stack) -> Optional[ir.Module]:
    try:
        module = parse(text, file)
    except SpecError as exc:
        diags.items.extend(exc.diagnostics)
        return None
    for item in module.items:
        if isinstance(item, ir.Import):
            _load_import(item, file, scope, diags, sources, [*stack, os.path.abspath(file)])
        else:
            scope.declare(item, diags)
    return module


def _load_import(item: ir.Import, file: str, scope, diags, sources, stack) -> None:
    base = os.path.dirname(file) if file and not file.startswith("<") else os.getcwd()
    target = os.path.normpath(os.path.join(base, item.path))
    key = os.path.abspath(target)
    if key in stack:
        chain = " -> ".join(os.path.basename(s) for s in [*stack[stack.index(key):], key])
        diags.error("E220", f"import cycle: {chain}", item.span, "move the shared declarations into a third file")
        return
    if key in scope.__dict__.setdefault("_imported", set()):
        return  # a diamond: already loaded through another import
    scope.__dict__["_imported"].add(key)
    try:
        text = Path(target).read_text()
    except OSError:
        diags.error("E221", f"cannot import '{item.path}': no such file {target}", item.span)
        return
    sources[target] = text
    _load_module(text, target, scope, diags, sources, stack)


@dataclass(frozen=True)
class SpecInfo:
    name: str
    formula: ir.Formula         # core, bounds in seconds
    signals: tuple[str, ...]    # in declaration order
    params: tuple[str, ...]
    externs: tuple[str, ...]
    horizon: float              # seconds (inf if unbounded)
    history: float              # seconds


@dataclass(frozen=True, eq=False)
class CheckedSignals(abc.Mapping):
    """What :meth:`Document.check_signals` returns: the validated signals the spec reads, as float
    numpy arrays by name (this is a read-only mapping of them), and ``n``, the trace's length in
    samples, which holds even for a spec that reads no signal (``arrays`` is then empty)."""

    arrays: Mapping[str, Any]
    n: int

    def __getitem__(self, name: str):
        return self.arrays[name]

    def __iter__(self):
        return iter(self.arrays)

    def __len__(self) -> int:
        return len(self.arrays)


class Document:
    """A loaded spec file: its specs, signals and params, and the robustness of each spec.

    >>> doc = loads('signal x\\nspec pos = always[0, 1] (x > 0)')
    >>> doc.robustness('pos', {'x': [3.0, 2.0, 5.0]}, dt=0.5)
    array([2., 2., 5.])
    """

    def __init__(self, module, scope: passes.Scope, params: dict[str, float], sources, diags: Collector,
                 overrides: Optional[dict[str, float]] = None):
        self.module = module
        self.overrides = dict(overrides or {})
        self.scope = scope
        self.params = params
        self.sources = sources
        self.file = module.file if module is not None else "<string>"
        self._functions: dict[str, dict[str, Callable]] = {}
        self._core: dict[str, Optional[ir.Formula]] = {}
        self._info: dict[str, SpecInfo] = {}
        self._discrete: dict[tuple[str, float], ir.Formula] = {}
        if module is not None and not diags:
            elab = passes.Elaborator(scope, params, diags)
            for name in scope.specs:
                self._core[name] = elab.spec(name)

    # ---- what the file declares
    @property
    def specs(self) -> list[str]:
        """Names of the specs the file itself declares (imports' specs are reachable by name too)."""
        own = [i.name for i in self.module.items if isinstance(i, ir.SpecDecl)]
        return own

    @property
    def all_specs(self) -> list[str]:
        return list(self.scope.specs)

    @property
    def signals(self) -> list[str]:
        return list(self.scope.signals)

    def with_params(self, **overrides: float) -> "Document":
        """The same file with some params changed (re-elaborated: interval bounds may depend on them)."""
        return loads(self.sources[self.file], self.file, {**self.overrides, **overrides})

    def _check_name(self, name: str) -> None:
        if name not in self._core:
            raise SpecError([Diagnostic("E230", f"no spec named '{name}' in {self.file}", ir.Span(self.file),
                                        help=did_you_mean(name, self._core) or f"specs: {', '.join(self._core)}")])

    # ---- compiled forms
    def formula(self, name: str) -> ir.Formula:
        """The core formula of a spec (bounds in seconds)."""
        self._check_name(name)
        return self._core[name]  # type: ignore[return-value]

    def info(self, name: str) -> SpecInfo:
        cached = self._info.get(name)
        if cached is not None:
            return cached
        self._info[name] = info = self._make_info(name)
        return info

    def _make_info(self, name: str) -> SpecInfo:
        f = self.formula(name)
        used = passes.signals_of(f)
        return SpecInfo(name, f, tuple(s for s in self.scope.signals if s in used),
                        tuple(p for p in self.scope.params if p in passes.params_of(f)),
                        tuple(sorted(passes.externs_of(f))), passes.horizon(f), passes.history(f))

    def discretised(self, name: str, dt: float) -> ir.Formula:
        """The core formula with bounds in samples of ``dt`` (raises E304 if a bound does not divide)."""
        key = (name, dt)
        if key in self._discrete:
            return self._discrete[key]
        diags = Collector()
        if not (dt > 0 and math.isfinite(dt)):
            diags.error("E305", f"the sampling period must be positive and finite, got {dt!r}", ir.Span(self.file))
            diags.raise_if_any(SpecError)
        out = passes.discretise(self.formula(name), dt, diags)
        diags.raise_if_any(SpecError, self.sources)
        self._discrete[key] = out
        return out

    def horizon(self, name: str, dt: Optional[float] = None) -> float:
        """Future horizon in seconds, or in samples if ``dt`` is given (``inf`` if unbounded)."""
        if dt is None:
            return passes.horizon(self.formula(name))
        return passes.horizon(self.discretised(name, dt))

    # ---- extern functions
    def register(self, name: str, implementation: Callable, backend: str = "numpy") -> None:
        """Implement ``extern def name(...)`` for one backend (a callable on that backend's arrays)."""
        if name not in self.scope.externs:
            raise SpecError([Diagnostic("E231", f"'{name}' is not declared as an extern in {self.file}",
                                        help=did_you_mean(name, self.scope.externs) or
                                        f"declare it: extern def {name}(...)")])
        self._functions.setdefault(backend, {})[name] = implementation

    def functions(self, backend: str) -> dict[str, Callable]:
        return dict(self._functions.get(backend, {}))

    # ---- evaluation
    def robustness(self, name: str, signals: Mapping[str, Any], dt: float,
                   semantics: Semantics = Standard(), backend: Optional[str] = None,
                   params: Optional[Mapping[str, Any]] = None, check_horizon: bool = True, **options):
        """Robustness of spec ``name`` at every sample of ``signals`` (sampled every ``dt`` seconds).

        ``backend`` is ``None``/``"numpy"`` (the reference monitor, returns a numpy array) or the name of
        an installed backend (``"casadi"``, ``"torch"``, ...), whose array type the signals then have.
        ``params`` overrides param values *in terms* (for a backend, they may be symbols); interval
        bounds use the document's values. With ``check_horizon`` a trace shorter than the spec's finite
        horizon is an error (E403) rather than a value computed on clipped windows.
        """
        if backend not in (None, "numpy"):
            from .backend import get_backend

            return get_backend(backend).robustness(self, name, signals, dt, semantics=semantics,
                                                   params=params, check_horizon=check_horizon, **options)
        from .monitor import robustness_signal

        formula = self.discretised(name, dt)
        checked = self.check_signals(name, signals, dt, check_horizon)
        rho, _ = robustness_signal(formula, checked.arrays, dt, semantics, self.param_env(params),
                                   self.extern_functions(name), self.sources, n=checked.n)
        return rho

    def evaluate(self, name: str, signals: Mapping[str, Any], dt: float, semantics: Semantics = Standard(),
                 params: Optional[Mapping[str, Any]] = None):
        """Like :meth:`robustness` with the numpy monitor, but also returns the lowering (whose memo
        holds every sub-formula's signal) for reports such as :func:`stlc.monitor.culprit`."""
        from .monitor import robustness_signal

        formula = self.discretised(name, dt)
        checked = self.check_signals(name, signals, dt, True)
        rho, lowering = robustness_signal(formula, checked.arrays, dt, semantics, self.param_env(params),
                                          self.extern_functions(name), self.sources, n=checked.n)
        return formula, rho, lowering

    def param_env(self, params: Optional[Mapping[str, Any]] = None) -> dict[str, Any]:
        env = dict(self.params)
        for key, value in (params or {}).items():
            if key not in env:
                raise SpecError([Diagnostic("E203", f"unknown param '{key}'", help=did_you_mean(key, env))])
            env[key] = value
        return env

    def extern_functions(self, name: str, backend: str = "numpy") -> dict[str, Callable]:
        """The ``backend`` implementations of the externs spec ``name`` calls (E232 if one is missing).
        Every backend asks here, so the rule and its message live in one place."""
        have = self.functions(backend)
        missing = [f for f in self.info(name).externs if f not in have]
        if missing:
            decl = self.scope.externs[missing[0]]
            raise SpecError([Diagnostic("E232", f"extern '{missing[0]}' has no {backend} implementation", decl.span,
                                        f"register one: doc.register('{missing[0]}', fn, backend='{backend}')")],
                            self.sources)
        return {f: have[f] for f in self.info(name).externs}

    def check_signals(self, name: str, signals: Mapping[str, Any], dt: float,
                      check_horizon: bool = True) -> CheckedSignals:
        """Validate numpy signals for spec ``name``: present, 1-D, same length, finite; long enough.

        Returns a :class:`CheckedSignals`: a mapping of the spec's signals as float arrays, and the
        trace's length ``n`` (from every signal given, so also for a spec that reads none)."""
        import numpy as np

        info = self.info(name)
        diags = Collector()
        arrays: dict[str, np.ndarray] = {}
        lengths = set()
        for s in info.signals:
            if s not in signals:
                diags.error("E410", f"the trace has no signal '{s}' (spec '{name}' needs it)",
                            self.scope.signals[s].span,
                            did_you_mean(s, signals) or f"signals in the trace: {', '.join(signals) or 'none'}")
                continue
            try:
                a = np.asarray(signals[s], dtype=float)
            except (TypeError, ValueError):
                diags.error("E411", f"signal '{s}' is not numeric")
                continue
            if a.ndim != 1:
                diags.error("E411", f"signal '{s}' must be one-dimensional, got shape {a.shape}")
                continue
            bad = np.flatnonzero(~np.isfinite(a))
            if bad.size:
                diags.error("E412", f"signal '{s}' is not finite (NaN or inf) at sample {int(bad[0])} "
                                    f"(t = {bad[0] * dt:g} s)")
            arrays[s] = a
            lengths.add(a.shape[0])
        if len(lengths) > 1:
            diags.error("E413", f"signals have different lengths: {sorted(lengths)}")
        # The trace's length comes from every signal given, not only those the spec reads.
        lengths |= {int(np.shape(v)[0]) for v in signals.values() if np.ndim(v) == 1}
        if len(lengths) > 1 and not diags:
            diags.error("E413", f"signals have different lengths: {sorted(lengths)}")
        diags.raise_if_any(TraceError, self.sources)
        n = lengths.pop() if lengths else 1
        if n == 0:
            raise TraceError([Diagnostic("E414", "the trace is empty")])
        if check_horizon:
            hor = passes.horizon(self.discretised(name, dt))
            if math.isfinite(hor) and n < hor + 1:
                raise TraceError([Diagnostic(
                    "E403", f"the trace is too short for spec '{name}': {n} samples ({(n - 1) * dt:g} s) but its "
                            f"horizon is {hor:g} samples ({hor * dt:g} s), so {int(hor) + 1} samples are needed",
                    self.scope.specs[name].span, "record a longer trace, or shorten the spec's intervals")],
                    self.sources)
        return CheckedSignals(arrays, n)

    # ---- online monitoring (stlc.online)
    def online(self, name: str, dt: float, semantics: Semantics = Standard(), **options):
        """An incremental monitor of spec ``name`` (see :mod:`stlc.online`)."""
        from .online import OnlineMonitor

        return OnlineMonitor(self, name, dt, semantics=semantics, **options)
