"""Robustness expressions, compiled ``casadi.Function`` s and their files.

``robustness`` lowers a spec over the signals it is given: casadi columns (``SX``/``MX``, ``N x 1`` or
``1 x N``), lists of casadi scalars and numbers, numpy arrays or ``DM``. If anything given (a signal or a
param) is symbolic, it returns the ``N x 1`` robustness expression in that symbol type; if everything is
numeric it builds the same graph over ``SX`` symbols, evaluates it as a ``casadi.Function`` and returns
a numpy array, so ``stlc check --backend casadi`` checks exactly the graph an NLP would use.
"""

from __future__ import annotations

import math
import re
from typing import Any, Mapping, Optional

import casadi as ca
import numpy as np

from stlc import passes
from stlc.diagnostics import BackendError, Diagnostic, TraceError
from stlc.document import SignalProblem
from stlc.outputs import output_error
from stlc.semantics import Semantics, Standard

from .ops import CasadiLowering, CasadiOps

SYMBOLIC = (ca.SX, ca.MX)


def _semantics(semantics: Optional[Semantics]) -> Semantics:
    from stlc.backend import check_semantics

    from . import CasadiBackend

    semantics = semantics or Standard()
    check_semantics(CasadiBackend, semantics)   # the declared capability, one message for every backend
    return semantics


def extern_functions(doc, name: str) -> dict:
    """The casadi implementations of the externs spec ``name`` calls (E232 if one is missing);
    each takes and returns casadi columns."""
    return doc.extern_functions(name, "casadi")


def as_column(value):
    """A casadi ``N x 1`` column from a casadi matrix, a list of scalars, or numbers (raises
    :class:`stlc.document.SignalProblem`, which :func:`columns_of` reports as E411/E414)."""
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


def columns_of(doc, name: str, signals: Mapping[str, Any], dt: float, samples: Optional[int] = None):
    """``({signal: N x 1 column}, N)`` for spec ``name``, through the shared signal checks
    (:meth:`stlc.Document.signal_table`); ``samples`` gives ``N`` for a spec that reads no signal."""
    def read(value):
        column = as_column(value)
        return column, column.shape[0]

    def length_of(value):
        try:
            return as_column(value).shape[0]
        except SignalProblem:
            return None

    return doc.signal_table(name, signals, read, dt, check_horizon=False,
                            length_of=None if samples is not None else length_of, n=samples)


def symbol_type(values) -> Optional[type]:
    kinds = {type(v) for v in values if isinstance(v, SYMBOLIC)}
    if len(kinds) > 1:
        raise BackendError([Diagnostic("E506", "the signals and params mix casadi SX and MX",
                                       help="give all of them as SX, or all as MX")])
    return kinds.pop() if kinds else None


def lower(doc, name: str, columns: Mapping[str, Any], n: int, dt: float, semantics: Semantics,
          env: Mapping[str, Any]):
    """The ``n x 1`` robustness of spec ``name`` over the casadi ``columns`` (each ``n x 1``)."""
    formula = doc.discretised(name, dt)
    functions = extern_functions(doc, name)
    ops = CasadiOps(n)
    return CasadiLowering(ops, semantics, columns, env, functions).lower_formula(formula)


def robustness(doc, name: str, signals: Mapping[str, Any], dt: float, *, semantics=None, params=None,
               check_horizon: bool = False, samples: Optional[int] = None, **options):
    """Robustness of spec ``name`` at every sample; see the module docstring for the return type.

    ``check_horizon`` (numeric signals only) makes a trace shorter than the spec's horizon an error, as
    the numpy monitor does by default; ``samples`` gives ``N`` for a spec that reads no signal.
    """
    if options:
        raise TypeError(f"unexpected options for the casadi backend: {', '.join(options)}")
    semantics = _semantics(semantics)
    env = doc.param_env(params)
    columns, n = columns_of(doc, name, signals, dt, samples)
    sym = symbol_type([*columns.values(), *env.values()])
    if sym is not None:
        # in the symbols' type even where the value is constant (e.g. ``... or true``)
        return sym(lower(doc, name, columns, n, dt, semantics, env))
    # numeric: the same graph over SX symbols, evaluated as a Function
    arrays = {s: np.asarray(c, dtype=float).reshape(-1) for s, c in columns.items()}
    if arrays:
        doc.check_signals(name, arrays, dt, check_horizon)
    symbols = {s: ca.SX.sym(s, n) for s in columns}
    rho = lower(doc, name, symbols, n, dt, semantics, {k: _number(v) for k, v in env.items()})
    f = ca.Function("rho", list(symbols.values()), [rho])
    out = np.asarray(f.call(list(columns.values()))[0], dtype=float).reshape(-1)
    bad = np.flatnonzero(np.isnan(out))
    if bad.size:
        k = int(bad[0])
        raise TraceError([Diagnostic("E402", f"the robustness of spec '{name}' is undefined (NaN) at t = {k * dt:g} s "
                                             f"(sample {k}): a term is undefined there",
                                     doc.scope.specs[name].span,
                                     "the numpy monitor (stlc check without --backend) names the term; guard it, "
                                     "e.g. sqrt(max(x, 0))")], doc.sources)
    return out


def _number(v):
    return float(v) if isinstance(v, (ca.DM, np.ndarray, np.generic)) and np.size(v) == 1 else v


# A symbolic graph of this many samples per signal already takes gigabytes and minutes to build;
# past it casadi fails with std::bad_alloc, so refuse with a message instead.
MAX_SAMPLES = 1_000_000


def default_samples(doc, name: str, dt: float, samples: Optional[int]) -> int:
    if samples is not None:
        if not 1 <= samples <= MAX_SAMPLES:
            raise BackendError([Diagnostic("E504", f"--samples must be between 1 and {MAX_SAMPLES}, got {samples}")])
        return int(samples)
    hor = passes.horizon(doc.discretised(name, dt))
    if math.isinf(hor):
        raise BackendError([Diagnostic(
            "E504", f"spec '{name}' has an unbounded horizon, so the number of samples cannot be inferred",
            doc.scope.specs[name].span, "pass --samples N (samples=N): windows are clipped to the N samples")],
            doc.sources)
    if hor + 1 > MAX_SAMPLES:
        raise BackendError([Diagnostic(
            "E504", f"spec '{name}' looks {hor:.6g} samples ahead at dt = {dt:g} s: too many to build a symbolic "
                    f"graph (at most {MAX_SAMPLES} samples)", doc.scope.specs[name].span,
            "pass --samples N (samples=N) for a shorter trace: windows are clipped to the N samples")],
            doc.sources)
    return int(hor) + 1


def compile_spec(doc, name: str, dt: float, samples: Optional[int] = None, semantics=None) -> ca.Function:
    """``F(signals, params) -> (rho0, rho)``: ``signals`` is the ``N x S`` matrix whose columns are
    ``doc.info(name).signals`` in that order, ``params`` the vector of ``doc.info(name).params`` (values of
    params in *terms*; interval bounds keep the document's values), ``rho0`` the robustness at ``t = 0``
    and ``rho`` the ``N x 1`` signal. ``N`` defaults to the spec's horizon + 1. Derivatives are exact
    (casadi's AD of the graph; min/max are differentiated as casadi does, averaging at ties)."""
    semantics = _semantics(semantics)
    info = doc.info(name)
    n = default_samples(doc, name, dt, samples)
    X = ca.SX.sym("signals", n, len(info.signals))
    p = ca.SX.sym("params", len(info.params))
    columns = {s: X[:, j] for j, s in enumerate(info.signals)}
    env = doc.param_env({q: p[i] for i, q in enumerate(info.params)})
    rho = lower(doc, name, columns, n, dt, semantics, env)
    fname = re.sub(r"\W", "_", name) or "spec"
    return ca.Function(fname, [X, p], [rho[0], rho], ["signals", "params"], ["rho0", "rho"])


def compile_to_file(doc, name: str, dt: float, *, samples=None, semantics=None, output=None) -> str:
    """Build :func:`compile_spec`, ``save`` it to ``output`` (``{name}`` in it becomes the spec's name;
    default ``NAME.casadi``) and return a one-line summary."""
    semantics = _semantics(semantics)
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
