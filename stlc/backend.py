"""Pluggable backends: the protocol, the registry, and ``stlc backends``.

A backend is found through the ``stlc.backends`` entry-point group and imported only when used (as
cvxpy's optional solvers are), so ``stlc check`` needs nothing but lark and numpy. The in-tree backends
under ``backends/`` are separate distributions that use only this public protocol, exactly as a third
party's would::

    [project.entry-points."stlc.backends"]
    casadi = "stlc_casadi:CasadiBackend"

A backend reuses the one lowering (:class:`stlc.lowering.Lowering`) with its own
:class:`stlc.lowering.ArrayOps`, overriding a rule only where it must. Every core node is either lowered
by a backend or listed in its ``unsupported`` mapping with a reason (a test enforces this).
"""

from __future__ import annotations

import importlib
import importlib.util
from dataclasses import dataclass, field
from typing import Any, Mapping, Optional, Protocol, runtime_checkable

from .diagnostics import BackendError, Diagnostic
from .ir import NOSPAN

GROUP = "stlc.backends"

# Where the in-tree backends live, for the "what to install" hint.
IN_TREE = {"casadi": "backends/casadi", "torch": "backends/torch", "cvxpy": "backends/cvxpy"}


@runtime_checkable
class Backend(Protocol):
    """What every backend provides.

    ``robustness(doc, name, signals, dt, semantics, params, **options)`` returns the robustness signal
    (one value per sample) as the backend's array type; ``signals`` are that backend's arrays or, for a
    cross-check, numpy arrays the backend converts itself.
    """

    name: str
    description: str
    requires: tuple[str, ...]           # Python modules the backend imports when used
    semantics: tuple[str, ...]          # e.g. ("standard", "logsumexp")
    encodings: tuple[str, ...]          # e.g. ("expression", "epigraph") or ("lp", "milp")
    unsupported: Mapping[str, str]      # core node class name -> why it cannot be lowered

    def robustness(self, doc, name: str, signals: Mapping[str, Any], dt: float, *, semantics=None,
                   params=None, **options) -> Any: ...


def is_installed(backend: Backend) -> bool:
    return all(importlib.util.find_spec(m) is not None for m in backend.requires)


class NumpyBackend:
    """The reference monitor in core (:mod:`stlc.monitor`)."""

    name = "numpy"
    description = "reference monitor: robustness at every sample, O(n) windows"
    requires = ("numpy",)
    semantics = ("standard", "logsumexp")
    encodings = ("signal",)
    unsupported: Mapping[str, str] = {}

    def robustness(self, doc, name, signals, dt, *, semantics=None, params=None, **options):
        from .semantics import Standard

        return doc.robustness(name, signals, dt, semantics=semantics or Standard(), params=params, **options)


@dataclass
class Registry:
    loaded: dict[str, Any] = field(default_factory=dict)

    def entry_points(self) -> dict[str, Any]:
        from importlib.metadata import entry_points

        return {ep.name: ep for ep in entry_points(group=GROUP)}

    def names(self) -> list[str]:
        return sorted({"numpy", *self.entry_points()})

    def get(self, name: str) -> Backend:
        if name in self.loaded:
            return self.loaded[name]
        if name == "numpy":
            backend = NumpyBackend()
        else:
            eps = self.entry_points()
            if name not in eps:
                raise BackendError([_missing(name, self.names())])
            try:
                obj = eps[name].load()
            except ImportError as exc:
                raise BackendError([Diagnostic(
                    "E502", f"backend '{name}' is installed but cannot be imported: {exc}",
                    help=f"install what it needs: pip install {exc.name or name}")]) from None
            backend = obj() if isinstance(obj, type) else obj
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


def check_semantics(backend: Backend, semantics) -> None:
    """E505 unless ``backend`` declares ``semantics`` (its ``semantics`` tuple of names): the declared
    capability is enforced here, once, before any lowering."""
    if semantics.name not in backend.semantics:
        raise BackendError([Diagnostic(
            "E505", f"the {backend.name} backend does not support the {semantics} semantics "
                    f"(it supports: {', '.join(backend.semantics)})",
            help="`stlc backends` lists what each backend supports")])


def unsupported_error(node, backend: str, reason: str, help: Optional[str] = None) -> BackendError:
    """E510: the smallest offending sub-formula, with its span, and what would work instead."""
    from .printer import print_formula

    return BackendError([Diagnostic("E510", f"the {backend} backend cannot express '{print_formula(node, limit=200)}': {reason}",
                                    getattr(node, "span", None) or NOSPAN, help)])
