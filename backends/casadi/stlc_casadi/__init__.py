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

from stlc.backend import LoweringBackend

__all__ = ["CasadiBackend", "compile_spec", "epigraph", "CasadiOps"]


class CasadiBackend(LoweringBackend):
    """The ``casadi`` entry of the ``stlc.backends`` group (see :mod:`stlc.backend`): the ``N x 1``
    robustness expression of a spec over symbolic signals or params, or a numpy array of ``N`` values
    when everything given is numeric (``stlc check --backend casadi``)."""

    name = "casadi"
    description = "symbolic robustness over casadi SX/MX signals; compiled casadi.Function; epigraph for NLPs"
    requires = ("casadi",)
    semantics = ("standard", "logsumexp")
    encodings = ("expression", "epigraph")
    unsupported: Mapping[str, str] = {}
    # An NLP over N knots builds the robustness on windows clipped to them (the MPC's prediction
    # window may be shorter than the spec's horizon): check_horizon applies to numeric signals only.
    symbolic_horizon_check = False

    def numbers(self, value):
        from .backend import numbers

        return numbers(value)

    def read_signal(self, value) -> tuple[Any, int]:
        from .backend import read_column

        return read_column(value)

    def lower(self, compiled, signals, semantics, params, functions, **options):
        from .backend import lower_expression

        if options:
            raise TypeError(f"unexpected options for the casadi backend: {', '.join(options)}")
        return lower_expression(compiled, signals, semantics, params, functions)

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
    if attr == "compile_spec":
        from .backend import compile_spec

        return compile_spec
    if attr == "epigraph":
        from .epigraph import epigraph

        return epigraph
    if attr == "CasadiOps":
        from .ops import CasadiOps

        return CasadiOps
    raise AttributeError(f"module 'stlc_casadi' has no attribute {attr!r}")
