"""Pluggable backends: the protocol, the registry, and the one path from a spec to a backend's value.

A backend is found through the ``stlc.backends`` entry-point group and imported only when used (as
cvxpy's optional solvers are), so ``stlc check`` needs nothing but lark and numpy. The in-tree backends
under ``backends/`` are separate distributions that use only this public protocol, exactly as a third
party's would::

    [project.entry-points."stlc.backends"]
    casadi = "stlc_casadi:CasadiBackend"

Every evaluation through a backend takes the same four steps (:func:`robustness`):

1. **compile**: :meth:`stlc.Document.compiled` (the discretised shared graph, built once per ``(spec, dt)``);
2. **accept**: :meth:`Backend.accepts` refuses, before anything is lowered, a semantics the backend does
   not declare (E505) and any node whose class is in its ``unsupported`` mapping (E510 at the smallest
   such sub-formula, with its span);
3. **validate**: one signal validation with one set of messages (:func:`validate_signals`, over
   :meth:`stlc.Document.signal_table`): signals given as numbers go through the numpy monitor's checks
   (:meth:`stlc.Document.check_signals`), signals of the backend's own type (symbols, tensors, cvxpy
   expressions) through its :meth:`~Backend.read_signal`;
4. **lower**: :meth:`Backend.lower` gets the compiled spec and the validated signals. A backend reuses
   the one lowering (:class:`stlc.lowering.Lowering`) with its own :class:`stlc.lowering.ArrayOps`,
   overriding a rule only where it must.

:class:`LoweringBackend` holds the defaults (accept by declaration, numbers as they are), so a backend
writes ``lower`` and, if it has its own array type, ``numbers`` and ``read_signal``. Every core node is
either lowered by each backend or listed in its ``unsupported`` mapping with a reason
(``tests/backends/test_backend_protocol.py`` lowers one formula per core class through each).
"""

from __future__ import annotations

import abc
import importlib
import importlib.util
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Protocol, runtime_checkable

from .diagnostics import BackendError, Diagnostic, StlcError, TraceError
from .document import CheckedSignals, SignalProblem
from .ir import NOSPAN
from .semantics import as_semantics

GROUP = "stlc.backends"

# Where the in-tree backends live, for the "what to install" hint.
IN_TREE = {"casadi": "backends/casadi", "torch": "backends/torch", "cvxpy": "backends/cvxpy"}


@dataclass(frozen=True, eq=False)
class BackendSignals(CheckedSignals):
    """What :meth:`Backend.lower` receives: the spec's signals after the one validation, by name, and
    ``n``, the trace's length. ``numeric``: every signal was given as numbers, so ``arrays`` are float
    numpy arrays checked like the numpy monitor's (finite, 1-D; ``(B, N)`` batches only for a backend
    with ``batch``); otherwise ``arrays`` are what the backend's :meth:`~Backend.read_signal` made of
    them. ``given``: every signal as the caller gave it, read or not (for a spec that reads none, the
    values whose device or dtype its result may follow)."""

    numeric: bool = True
    given: Mapping[str, Any] = field(default_factory=dict)


@runtime_checkable
class Backend(Protocol):
    """What every backend provides (:class:`LoweringBackend` gives defaults for all but ``lower``)."""

    name: str
    description: str
    requires: tuple[str, ...]           # Python modules the backend imports when used
    semantics: tuple[str, ...]          # e.g. ("standard", "logsumexp"): Semantics.name of each
    encodings: tuple[str, ...]          # e.g. ("expression", "epigraph") or ("lp", "milp")
    unsupported: Mapping[str, str]      # core node class name -> why it is never lowered
    batch: bool                         # numeric signals may be (B, N) batches of traces
    symbols: bool                       # param values may be the backend's symbols or tensors
    symbolic_horizon_check: bool        # check_horizon applies to signals of its own type too

    def accepts(self, compiled, semantics) -> None:
        """Raise :class:`BackendError` (E505, E510) if the backend cannot lower ``compiled`` under
        ``semantics``; checked once, before any lowering."""

    def prepare(self, doc, signals, options: dict) -> Mapping[str, Any]:
        """The signals as a mapping of name to value (a backend may accept another container, and take
        the options that say how to read it out of ``options``)."""

    def numbers(self, value) -> Any:
        """``value`` as something :meth:`stlc.Document.check_signals` reads (numbers), or ``None`` if
        it is one of this backend's own types (a symbol, a tensor, an expression)."""

    def read_signal(self, value) -> tuple[Any, int]:
        """``(array, samples)`` of one signal of the backend's own type; raises
        :class:`stlc.document.SignalProblem` (E411) for a value it cannot take."""

    def signal_length(self, value) -> Optional[int]:
        """The length of a signal the spec does not read (it still sets the length of a spec that
        reads none), or ``None`` if it has none."""

    def lower(self, compiled, signals: BackendSignals, semantics, params: Mapping[str, Any],
              functions: Mapping[str, Any], **options) -> Any:
        """The robustness of ``compiled`` (a :class:`stlc.compiled.CompiledSpec`) over the validated
        ``signals``, as the backend's value: ``params`` is the full param environment (the document's
        values with the overrides), ``functions`` the backend's implementations of the externs."""


class LoweringBackend(abc.ABC):
    """Defaults of the :class:`Backend` protocol, for a backend to subclass.

    ``batch``: numeric signals may be ``(B, N)`` batches of traces. ``symbols``: param values may be
    the backend's own symbols or tensors (otherwise they must be numbers). ``symbolic_horizon_check``:
    whether ``check_horizon`` also applies to signals of the backend's own type (a symbolic NLP over
    ``N`` samples may want windows clipped to them)."""

    name = "backend"
    description = ""
    requires: tuple[str, ...] = ()
    semantics: tuple[str, ...] = ("standard",)
    encodings: tuple[str, ...] = ()
    unsupported: Mapping[str, str] = {}
    batch = False
    symbols = True
    symbolic_horizon_check = True

    def accepts(self, compiled, semantics) -> None:
        check_semantics(self, semantics)
        node = first_unsupported(compiled, self.unsupported)
        if node is not None:
            raise unsupported_error(node, self.name, self.unsupported[type(node).__name__],
                                    help="`stlc backends` lists what each backend lowers; the numpy monitor "
                                         "lowers every node", sources=compiled.sources)

    def prepare(self, doc, signals, options: dict) -> Mapping[str, Any]:
        return doc.signal_mapping(signals)

    def numbers(self, value):
        return value

    def read_signal(self, value) -> tuple[Any, int]:
        raise SignalProblem("E411", f"is a {type(value).__name__}, which the {self.name} backend does not take")

    def signal_length(self, value) -> Optional[int]:
        try:
            return int(self.read_signal(value)[1])
        except (SignalProblem, TypeError, ValueError, IndexError):
            return None

    @abc.abstractmethod
    def lower(self, compiled, signals, semantics, params, functions, **options):
        """:meth:`Backend.lower`: what every backend writes itself (a subclass without it cannot be
        instantiated)."""


class NumpyBackend(LoweringBackend):
    """The reference monitor in core (:mod:`stlc.monitor`)."""

    name = "numpy"
    description = "reference monitor: robustness at every sample, O(n) windows"
    requires = ("numpy",)
    semantics = ("standard", "logsumexp")
    encodings = ("signal",)
    batch = True
    symbols = False

    def lower(self, compiled, signals, semantics, params, functions, **options):
        from .monitor import robustness_signal

        if options:
            raise TypeError(f"unexpected options for the numpy backend: {', '.join(options)}")
        rho, _ = robustness_signal(compiled.formula, signals.arrays, compiled.dt, semantics, params, functions,
                                   compiled.sources, n=signals.n, batch=signals.batch)
        return rho


# ---------------------------------------------------------------------------- the one path


def first_unsupported(compiled, unsupported: Mapping[str, str]):
    """The first node of ``compiled.nodes`` (post-order: children before parents) whose class is in
    ``unsupported``, so the smallest offending sub-formula (none of its own sub-formulas offends);
    ``None`` if there is none. One linear walk of the shared graph."""
    if not unsupported:
        return None
    for node in compiled.nodes:
        if type(node).__name__ in unsupported:
            return node
    return None


def validate_signals(backend: Backend, doc, compiled, signals: Mapping[str, Any],
                     check_horizon: bool = True) -> BackendSignals:
    """The one signal validation before :meth:`Backend.lower`, with one set of messages (E403,
    E410-E414): numbers (every value :meth:`Backend.numbers` can read) through
    :meth:`stlc.Document.check_signals`, anything else through :meth:`stlc.Document.signal_table`
    with the backend's :meth:`~Backend.read_signal`."""
    numbers = {k: backend.numbers(v) for k, v in signals.items()}
    if all(v is not None for v in numbers.values()):
        checked = doc.check_signals(compiled.name, numbers, compiled.dt, check_horizon,
                                    batch=backend.batch)
        return BackendSignals(dict(checked.arrays), checked.n, checked.batch, numeric=True, given=signals)
    arrays, n = doc.signal_table(compiled.name, signals, backend.read_signal, compiled.dt,
                                 check_horizon and backend.symbolic_horizon_check, length_of=backend.signal_length)
    return BackendSignals(arrays, n, numeric=False, given=signals)


def robustness(backend, doc, name: str, signals, dt: float, *, semantics=None, params=None,
               check_horizon: bool = True, **options):
    """Robustness of spec ``name`` of ``doc`` through ``backend`` (a :class:`Backend` or its registered
    name): compile, :meth:`~Backend.accepts`, :func:`validate_signals`, :meth:`~Backend.lower`.

    ``semantics`` as :func:`stlc.semantics.as_semantics` takes it (``None``: standard); ``params``
    overrides param values in terms (symbols or tensors for a backend with ``symbols``); with
    ``check_horizon`` a trace shorter than the spec's finite horizon is E403. ``options`` are the
    backend's own (e.g. cvxpy's ``encoding``, torch's ``dtype``). A numeric result (a numpy array)
    that holds a NaN is E404, never returned."""
    import numpy as np

    if isinstance(backend, str):
        backend = get_backend(backend)
    semantics = as_semantics(semantics)
    compiled = doc.compiled(name, dt)
    backend.accepts(compiled, semantics)
    options = dict(options)
    given = backend.prepare(doc, signals, options)
    checked = validate_signals(backend, doc, compiled, given, check_horizon)
    env = doc.param_env(params, numeric=not backend.symbols)
    functions = doc.extern_functions(name, backend.name)
    try:
        out = backend.lower(compiled, checked, semantics, env, functions, **options)
    except StlcError as exc:
        if exc.sources:
            raise
        raise type(exc)(exc.diagnostics, compiled.sources) from None   # render with the source lines
    if isinstance(out, np.ndarray) and out.dtype.kind == "f" and np.isnan(out).any():   # a value, not an expression
        _undefined(backend, doc, compiled, checked, semantics, params, out)
    return out


def _undefined(backend, doc, compiled, checked, semantics, params, out) -> None:
    """Raise the error for a NaN robustness: the numpy monitor's own (E402 naming the undefined term
    and its time) when it can evaluate the same inputs, else E404 at the spec."""
    import numpy as np

    if checked.numeric and not isinstance(backend, NumpyBackend):
        try:
            NumpyBackend().lower(compiled, checked, semantics, doc.param_env(params, numeric=True),
                                 doc.extern_functions(compiled.name))
        except TraceError:
            raise
        except (StlcError, TypeError):   # e.g. no numpy implementation of an extern: E404 below
            pass
    k = int(np.argwhere(np.isnan(out))[0][-1])
    raise TraceError([Diagnostic(
        "E404", f"the robustness of spec '{compiled.name}' is undefined (NaN) at sample {k} "
                f"(t = {k * compiled.dt:g} s) through the {backend.name} backend", compiled.span,
        "a term is undefined there (sqrt of a negative, 0/0); the numpy monitor (stlc check without "
        "--backend) names it")], compiled.sources)


def check_semantics(backend: Backend, semantics) -> None:
    """E505 unless ``backend`` declares ``semantics`` (its ``semantics`` tuple of names)."""
    if semantics.name not in backend.semantics:
        raise BackendError([Diagnostic(
            "E505", f"the {backend.name} backend does not support the {semantics} semantics "
                    f"(it supports: {', '.join(backend.semantics)})",
            help="`stlc backends` lists what each backend supports")])


def unsupported_error(node, backend: str, reason: str, help: Optional[str] = None,
                      sources: Optional[Mapping[str, str]] = None) -> BackendError:
    """E510: the smallest offending sub-formula, with its span, and what would work instead."""
    from .printer import print_formula

    return BackendError([Diagnostic("E510", f"the {backend} backend cannot express '{print_formula(node, limit=200)}': "
                                            f"{reason}", getattr(node, "span", None) or NOSPAN, help)],
                        dict(sources) if sources else None)


# ---------------------------------------------------------------------------- the registry


def is_installed(backend: Backend) -> bool:
    return all(importlib.util.find_spec(m) is not None for m in backend.requires)


@dataclass
class Registry:
    loaded: dict[str, Any] = field(default_factory=dict)

    def entry_points(self) -> dict[str, Any]:
        from importlib.metadata import entry_points

        return {ep.name: ep for ep in entry_points(group=GROUP)}

    def names(self) -> list[str]:
        return sorted({"numpy", *self.entry_points()})

    def declared(self, name: str) -> Backend:
        """The backend called ``name`` as its distribution declares it (capabilities readable even when
        what it ``requires`` is not installed); E501/E502 if there is no such backend or it cannot be
        imported."""
        if name == "numpy":
            return NumpyBackend()
        eps = self.entry_points()
        if name not in eps:
            raise BackendError([_missing(name, self.names())])
        try:
            obj = eps[name].load()
        except ImportError as exc:
            raise BackendError([Diagnostic(
                "E502", f"backend '{name}' is installed but cannot be imported: {exc}",
                help=f"install what it needs: pip install {exc.name or name}")]) from None
        return obj() if isinstance(obj, type) else obj

    def get(self, name: str) -> Backend:
        if name in self.loaded:
            return self.loaded[name]
        backend = self.declared(name)
        if not is_installed(backend):
            missing = [m for m in backend.requires if importlib.util.find_spec(m) is None]
            raise BackendError([Diagnostic("E502", f"backend '{name}' needs {', '.join(missing)}, which is not installed",
                                           help=f"pip install {' '.join(missing)}")])
        self.loaded[name] = backend
        return backend


REGISTRY = Registry()


def _missing(name: str, available: list[str]) -> Diagnostic:
    hint = f"pip install -e {IN_TREE[name]}" if name in IN_TREE else f"install a distribution that registers " \
                                                                     f"'{name}' in the '{GROUP}' entry-point group"
    return Diagnostic("E501", f"no backend named '{name}' is installed (installed: {', '.join(available)})",
                      help=hint)


def get_backend(name: str) -> Backend:
    """The installed backend called ``name`` (raises :class:`BackendError` E501/E502 with what to install)."""
    return REGISTRY.get(name)
