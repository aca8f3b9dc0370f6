"""Robustness expressions, compiled ``casadi.Function`` s and their files.

:class:`stlc_casadi.CasadiBackend` lowers a spec over the signals it is given: casadi columns
(``SX``/``MX``, ``N x 1`` or ``1 x N``), lists of casadi scalars and numbers, numpy arrays or ``DM``. If
anything given (a signal or a param) is symbolic, :func:`lower_expression` returns the ``N x 1``
robustness expression in that symbol type; if everything is numeric it builds the same graph over ``SX``
symbols, evaluates it as a ``casadi.Function`` and returns a numpy array, so ``stlc check --backend
casadi`` checks exactly the graph an NLP would use.
"""

from __future__ import annotations

import re
from typing import Any, Mapping, Optional

import casadi as ca
import numpy as np

from stlc.diagnostics import BackendError, Diagnostic
from stlc.document import SignalProblem
from stlc.outputs import output_error
from stlc.semantics import Semantics, as_semantics

from .ops import CasadiLowering, CasadiOps

SYMBOLIC = (ca.SX, ca.MX)


def as_column(value):
    """A casadi ``N x 1`` column from a casadi matrix, a list of scalars, or numbers (raises
    :class:`stlc.document.SignalProblem`, reported as E411/E414 by the shared signal checks)."""
    if isinstance(value, (ca.SX, ca.MX, ca.DM)):
        x = value
    elif isinstance(value, (list, tuple)):
        if not value:
            raise SignalProblem("E414", "is empty")
        x = ca.vertcat(*value)
    else:
        try:
            arr = np.asarray(value, dtype=float)
        except (TypeError, ValueError):
            raise SignalProblem("E411", f"is neither numeric nor a casadi expression ({type(value).__name__})") \
                from None
        if arr.ndim != 1:
            raise SignalProblem("E411", f"must be one-dimensional, got shape {arr.shape}")
        x = ca.DM(arr)
    if x.shape[1] != 1:
        if x.shape[0] != 1:
            raise SignalProblem("E411", f"must be a column (N x 1) or a row, got {x.shape[0]} x {x.shape[1]}")
        x = x.T
    return x


def read_column(value) -> tuple[Any, int]:
    column = as_column(value)
    return column, column.shape[0]


def numbers(value):
    """``value`` as numbers for the shared numpy checks (a ``DM`` column or row as a flat array), or
    ``None`` for a symbol or a list holding casadi values (read by :func:`as_column` instead)."""
    if isinstance(value, SYMBOLIC):
        return None
    if isinstance(value, ca.DM):
        return np.asarray(value, dtype=float).reshape(-1) if 1 in value.shape else np.asarray(value, dtype=float)
    if isinstance(value, (list, tuple)) and any(isinstance(v, (ca.SX, ca.MX, ca.DM)) for v in value):
        return None
    return value


def columns_of(doc, name: str, signals: Mapping[str, Any], dt: float):
    """``({signal: N x 1 column}, N)`` for spec ``name``, through the shared signal checks
    (:meth:`stlc.Document.signal_table`), for the epigraph encoding."""
    def length_of(value):
        try:
            return as_column(value).shape[0]
        except SignalProblem:
            return None

    return doc.signal_table(name, signals, read_column, dt, check_horizon=False, length_of=length_of)


def symbol_type(values) -> Optional[type]:
    kinds = {type(v) for v in values if isinstance(v, SYMBOLIC)}
    if len(kinds) > 1:
        raise BackendError([Diagnostic("E506", "the signals and params mix casadi SX and MX",
                                       help="give all of them as SX, or all as MX")])
    return kinds.pop() if kinds else None


def lower(formula, columns: Mapping[str, Any], n: int, semantics: Semantics, env: Mapping[str, Any],
          functions: Mapping[str, Any]):
    """The ``n x 1`` robustness of the discretised ``formula`` over the casadi ``columns`` (each ``n x 1``)."""
    return CasadiLowering(CasadiOps(n), semantics, columns, env, functions).lower_formula(formula)


def lower_expression(compiled, signals, semantics: Semantics, env: Mapping[str, Any], functions):
    """What :meth:`stlc_casadi.CasadiBackend.lower` returns; see the module docstring."""
    n = signals.n
    columns = {s: ca.DM(a) for s, a in signals.items()} if signals.numeric else dict(signals.arrays)
    sym = symbol_type([*columns.values(), *env.values()])
    if sym is not None:
        # in the symbols' type even where the value is constant (e.g. ``... or true``)
        return sym(lower(compiled.formula, columns, n, semantics, env, functions))
    # numeric: the same graph over SX symbols, evaluated as a Function
    symbols = {s: ca.SX.sym(s, n) for s in columns}
    rho = lower(compiled.formula, symbols, n, semantics, {k: _number(v) for k, v in env.items()}, functions)
    f = ca.Function("rho", list(symbols.values()), [rho])
    return np.asarray(f.call(list(columns.values()))[0], dtype=float).reshape(-1)


def _number(v):
    return float(v) if isinstance(v, (ca.DM, np.ndarray, np.generic)) and np.size(v) == 1 else v


# A symbolic graph of this many samples per signal already takes gigabytes and minutes to build;
# past it casadi fails with std::bad_alloc, so refuse with a message instead.
MAX_SAMPLES = 1_000_000


def default_samples(compiled, samples: Optional[int]) -> int:
    if samples is not None:
        if not 1 <= samples <= MAX_SAMPLES:
            raise BackendError([Diagnostic("E504", f"--samples must be between 1 and {MAX_SAMPLES}, got {samples}")])
        return int(samples)
    hor = compiled.horizon
    if hor == float("inf"):
        raise BackendError([Diagnostic(
            "E504", f"spec '{compiled.name}' has an unbounded horizon, so the number of samples cannot be inferred",
            compiled.span, "pass --samples N (samples=N): windows are clipped to the N samples")],
            compiled.sources)
    if hor + 1 > MAX_SAMPLES:
        raise BackendError([Diagnostic(
            "E504", f"spec '{compiled.name}' looks {hor:.6g} samples ahead at dt = {compiled.dt:g} s: too many to "
                    f"build a symbolic graph (at most {MAX_SAMPLES} samples)", compiled.span,
            "pass --samples N (samples=N) for a shorter trace: windows are clipped to the N samples")],
            compiled.sources)
    return int(hor) + 1


def compile_spec(doc, name: str, dt: float, samples: Optional[int] = None, semantics=None) -> ca.Function:
    """``F(signals, params) -> (rho0, rho)``: ``signals`` is the ``N x S`` matrix whose columns are
    ``doc.info(name).signals`` in that order, ``params`` the vector of ``doc.info(name).params`` (values of
    params in *terms*; interval bounds keep the document's values), ``rho0`` the robustness at ``t = 0``
    and ``rho`` the ``N x 1`` signal. ``N`` defaults to the spec's horizon + 1. Derivatives are exact
    (casadi's AD of the graph; min/max are differentiated as casadi does, averaging at ties)."""
    from . import CasadiBackend

    semantics = as_semantics(semantics)
    compiled = doc.compiled(name, dt)
    CasadiBackend().accepts(compiled, semantics)   # before anything is built
    n = default_samples(compiled, samples)
    X = ca.SX.sym("signals", n, len(compiled.signals))
    p = ca.SX.sym("params", len(compiled.params))
    columns = {s: X[:, j] for j, s in enumerate(compiled.signals)}
    env = doc.param_env({q: p[i] for i, q in enumerate(compiled.params)})
    rho = lower(compiled.formula, columns, n, semantics, env, doc.extern_functions(name, "casadi"))
    fname = re.sub(r"\W", "_", name) or "spec"
    return ca.Function(fname, [X, p], [rho[0], rho], ["signals", "params"], ["rho0", "rho"])


def compile_to_file(doc, name: str, dt: float, *, samples=None, semantics=None, output=None) -> str:
    """Build :func:`compile_spec`, ``save`` it to ``output`` (``{name}`` in it becomes the spec's name;
    default ``NAME.casadi``) and return a one-line summary."""
    semantics = as_semantics(semantics)
    f = compile_spec(doc, name, dt, samples, semantics)
    info = doc.info(name)
    path = (output or "{name}.casadi").replace("{name}", name)
    try:
        f.save(path)
    except RuntimeError as exc:  # casadi reports an unwritable file as a RuntimeError
        raise output_error(f"cannot write {path}: {str(exc).strip().splitlines()[-1]}") from None
    n = f.size1_in(0)
    return (f"{name}: wrote {path}: {f.name()}(signals[{n}x{len(info.signals)}: {', '.join(info.signals)}], "
            f"params[{len(info.params)}]) -> (rho0, rho[{n}]); {semantics}, dt = {dt:g} s, "
            f"{f.n_instructions()} instructions")
