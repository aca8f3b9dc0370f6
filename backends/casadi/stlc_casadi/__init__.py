"""stlc-casadi: the robustness of stlc specs as casadi expressions (SX or MX), with exact derivatives.

    >>> import casadi as ca, stlc
    >>> doc = stlc.loads("signal x\\nspec pos = always[0, 1] (x > 0)")
    >>> x = ca.SX.sym("x", 3)
    >>> rho = doc.robustness("pos", {"x": x}, dt=0.5, backend="casadi")   # 3 x 1 SX

Importing this package does not import casadi (``stlc backends`` lists it cheaply); the modules that
need casadi load on first use.
"""

from __future__ import annotations

from typing import Any, Mapping

__all__ = ["CasadiBackend", "robustness", "compile_spec", "epigraph", "CasadiOps"]


class CasadiBackend:
    """The ``casadi`` entry of the ``stlc.backends`` group (see :mod:`stlc.backend`)."""

    name = "casadi"
    description = "symbolic robustness over casadi SX/MX signals; compiled casadi.Function; epigraph for NLPs"
    requires = ("casadi",)
    semantics = ("standard", "logsumexp")
    encodings = ("expression", "epigraph")
    unsupported: Mapping[str, str] = {}

    def robustness(self, doc, name: str, signals: Mapping[str, Any], dt: float, *, semantics=None,
                   params=None, **options):
        """The ``N x 1`` robustness expression of spec ``name`` (symbolic signals or params), or a numpy
        array of ``N`` values when everything given is numeric (``stlc check --backend casadi``)."""
        from .backend import robustness

        return robustness(doc, name, signals, dt, semantics=semantics, params=params, **options)

    def compile(self, doc, name: str, dt: float, *, samples=None, semantics=None, output=None) -> str:
        """``stlc compile --backend casadi -o FILE``: build :func:`compile_spec`, save it, summarise it."""
        from .backend import compile_to_file

        return compile_to_file(doc, name, dt, samples=samples, semantics=semantics, output=output)

    def compile_spec(self, doc, name: str, dt: float, samples=None, semantics=None):
        from .backend import compile_spec

        return compile_spec(doc, name, dt, samples, semantics)

    def epigraph(self, doc, name: str, signals, dt: float, r=0.0, **options):
        from .epigraph import epigraph

        return epigraph(doc, name, signals, dt, r, **options)


def __getattr__(attr: str):
    if attr in ("robustness", "compile_spec"):
        from . import backend

        return getattr(backend, attr)
    if attr == "epigraph":
        from .epigraph import epigraph

        return epigraph
    if attr == "CasadiOps":
        from .ops import CasadiOps

        return CasadiOps
    raise AttributeError(f"module 'stlc_casadi' has no attribute {attr!r}")
