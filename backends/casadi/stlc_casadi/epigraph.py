r"""The epigraph encoding: ``rho(phi, t) >= r`` as smooth constraints ``g >= 0`` for an NLP.

An NLP that constrains ``rho >= r`` through the robustness *expression* has to differentiate nested
``min``/``max``. For the part of a formula that is a conjunction this is not needed: ``min_i x_i >= r`` is
the same set as ``x_i >= r`` for every ``i``. So the encoding walks the formula from the top, carrying
the set of samples at which the sub-formula must reach ``r``:

==========================================  =========================================================
node (negations pushed to the atoms first)  becomes
==========================================  =========================================================
``term >= 0`` (a predicate)                 ``term_k - r >= 0`` for each required sample ``k``
``a and b and ...``                         the constraints of every conjunct, at the same samples
``always[a,b] f``, ``historically[a,b] f``  the constraints of ``f`` at every sample of every
                                            (clipped) window, each sample once; an empty window
                                            (rho = +inf) needs nothing
``true`` / ``false``                        nothing / the infeasible constant ``-1 >= 0``
``or``, ``eventually``, ``once``,           a smooth **lower bound** ``L`` of the node's robustness,
``until``, ``since``                        ``L_k - r >= 0`` (no auxiliary variable)
``iff``, ``not`` over until/since/iff       unsupported (E510): a bound of ``-|a - b|`` or of a
                                            negated ``until`` needs bounds of both signs
==========================================  =========================================================

The lower bound ``L`` uses log-sum-exp with sharpness ``k`` and is *sound*: ``L <= rho`` exactly, so
``g >= 0`` implies that the exact (``Standard``) robustness is at least ``r``. Conjunctions inside it are
``min_k`` (``min - log(m)/k <= min_k <= min``), disjunctions ``max_k - log(m)/k`` (``max - log(m)/k <=
. <= max``) flat over their ``m`` arguments or window samples. ``until``'s core recurrence
``W(t) = max_k(g_t, min_k(f_t, W(t+1)))`` satisfies ``W(t) <= U(t) + log(m_t)/k`` with ``m_t`` the samples
from ``t`` to the end (induction on ``e^{kW}``: each step adds at most one term ``e^{kg}``), so
``W - log(m_t)/k`` is the bound (``since`` mirrored). Every rule is monotone, so bounds of bounds stay
bounds. The price is conservatism: at most ``log(m)/k`` per disjunctive level, so take ``k`` large
enough for the margins of your problem (``k = 50`` gives ``0.09`` for ``m = 100``). With no
disjunctive node the encoding is exact.

Auxiliary variables: none are needed by this encoding; ``aux`` is returned (empty) so that a caller
can add it to the decision vector unconditionally should a later encoding introduce some.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any, NamedTuple

import casadi as ca
import numpy as np

from stlc import ir
from stlc.backend import unsupported_error
from stlc.semantics import LogSumExp, Semantics

from .backend import columns_of, symbol_type
from .ops import CasadiLowering, CasadiOps, take


class Epigraph(NamedTuple):
    """``g >= 0`` (an ``m x 1`` column) implies ``rho >= r``; ``aux`` are auxiliary variables (``0 x 1``
    here) to add to the NLP's decision vector."""

    g: Any
    aux: Any


@dataclass(frozen=True)
class SmoothLowerBound(Semantics):
    """A smooth semantics whose value never exceeds the exact (standard) robustness."""

    k: float = 10.0
    name = "lse-lower"

    def _lse(self):
        return LogSumExp(self.k)

    def conj2(self, ops, a, b):
        return self._lse().conj2(ops, a, b)

    def disj2(self, ops, a, b):
        return ops.sub(self._lse().disj2(ops, a, b), math.log(2) / self.k)

    def conj(self, ops, xs):
        out = ops.mul(xs[0], -self.k)
        for x in xs[1:]:
            out = ops.logaddexp(out, ops.mul(x, -self.k))
        return ops.mul(out, -1.0 / self.k)

    def disj(self, ops, xs):
        out = ops.mul(xs[0], self.k)
        for x in xs[1:]:
            out = ops.logaddexp(out, ops.mul(x, self.k))
        return ops.sub(ops.mul(out, 1.0 / self.k), math.log(len(xs)) / self.k)

    def window(self, ops, x, lo, hi, kind, future):
        value = self._lse().window(ops, x, lo, hi, kind, future)
        if kind == "min":
            return value
        # max_k over m_t samples exceeds the max by at most log(m_t)/k: take that off at each t
        n = ops.n
        t = np.arange(n)
        if future:
            first, last = t + lo, np.full(n, n - 1) if hi is None else np.minimum(t + hi, n - 1)
        else:
            first, last = (np.zeros(n, dtype=int) if hi is None else np.maximum(t - hi, 0)), t - lo
        count = np.maximum(last - first + 1, 1)
        return ops.sub(value, ca.DM(np.log(count) / self.k))

    def until_core(self, ops, f, g, future):
        """The unbounded core of until/since: the plain smooth recurrence minus ``log(m_t)/k``."""
        w = ops.recurrence(f, g, self._lse(), future)
        t = np.arange(ops.n)
        count = ops.n - t if future else t + 1
        return ops.sub(w, ca.DM(np.log(count) / self.k))

    def iff(self, ops, a, b):  # pragma: no cover - rejected before lowering
        raise TypeError("iff has no one-sided smooth bound")

    def __str__(self) -> str:
        return f"lse-lower(k={self.k:g})"


def negation_normal_form(node: ir.Formula, negate: bool = False) -> ir.Formula:
    """Push ``not`` to the atoms (``not (t >= 0)`` is ``-t >= 0``); E510 where it cannot go."""
    rep = dataclasses.replace
    if isinstance(node, ir.Not):
        return negation_normal_form(node.arg, not negate)
    if isinstance(node, ir.Predicate):
        return rep(node, term=ir.Neg(node.term, node.term.span)) if negate else node
    if isinstance(node, ir.BoolConst):
        return rep(node, value=node.value != negate)
    if isinstance(node, (ir.And, ir.Or)):
        cls = (ir.Or if isinstance(node, ir.And) else ir.And) if negate else type(node)
        return cls(tuple(negation_normal_form(a, negate) for a in node.args), node.span)
    dual = {ir.Always: ir.Eventually, ir.Eventually: ir.Always, ir.Historically: ir.Once,
            ir.Once: ir.Historically}
    if type(node) in dual:
        cls = dual[type(node)] if negate else type(node)
        return cls(negation_normal_form(node.arg, negate), node.interval, node.span)
    if isinstance(node, ir.Iff):
        raise unsupported_error(node, "casadi epigraph", "iff needs both a lower and an upper bound of its sides",
                                "use the expression encoding: doc.robustness(..., backend='casadi')")
    if isinstance(node, (ir.Until, ir.Since)):
        if negate:
            raise unsupported_error(node, "casadi epigraph", f"a negated {node.keyword} has no smooth lower bound "
                                    "in this encoding", "use the expression encoding, or state the negation "
                                    "positively")
        return rep(node, lhs=negation_normal_form(node.lhs), rhs=negation_normal_form(node.rhs))
    return node


def epigraph(doc, name: str, signals, dt: float, r=0.0, *, k: float = 10.0, params=None,
             at: int = 0) -> Epigraph:
    """Constraints ``g >= 0`` that imply ``rho(name, t = at) >= r`` (see the module docstring).

    ``signals`` are casadi columns (or lists of scalars) of ``N`` samples; ``r`` a number or a casadi
    scalar; ``k`` the sharpness of the smooth lower bound used by disjunctive nodes.
    """
    columns, n = columns_of(doc, name, signals, dt)
    env = doc.param_env(params)
    symbol_type([*columns.values(), *env.values()])
    formula = negation_normal_form(doc.discretised(name, dt))
    ops = CasadiOps(n)
    lowering = CasadiLowering(ops, SmoothLowerBound(k), columns, env, doc.extern_functions(name, "casadi"))
    rows: list = []
    _encode(formula, np.array([at]), r, lowering, rows)
    g = ca.vertcat(*rows) if rows else ca.DM(0, 1)
    return Epigraph(g, ca.SX(0, 1))


def _window_samples(node: ir.Temporal, samples: np.ndarray, n: int) -> np.ndarray:
    lo, hi = node.interval.lo, node.interval.hi
    out = set()
    for t in samples.tolist():
        if node.future:
            first, last = t + lo, n - 1 if hi is None else min(t + hi, n - 1)
        else:
            first, last = 0 if hi is None else max(t - hi, 0), t - lo
        out.update(range(max(first, 0), min(last, n - 1) + 1))
    return np.array(sorted(out), dtype=int)


def _encode(node: ir.Formula, samples: np.ndarray, r, lowering: CasadiLowering, rows: list) -> None:
    if not samples.size:
        return
    ops = lowering.ops
    if isinstance(node, ir.BoolConst):
        if not node.value:
            rows.append(ca.DM([-1.0]))
        return
    if isinstance(node, ir.And):
        for a in node.args:
            _encode(a, samples, r, lowering, rows)
        return
    if isinstance(node, (ir.Always, ir.Historically)):
        _encode(node.arg, _window_samples(node, samples, ops.n), r, lowering, rows)
        return
    if isinstance(node, ir.Predicate):
        value = ops.broadcast(lowering.lower(node.term))
    else:
        value = lowering.lower(node)  # the smooth lower bound of a disjunctive node
    expr, known = ops._parts(ops.broadcast(value))
    if known is not None:
        at = known[samples]
        if np.any(at == -math.inf):
            rows.append(ca.DM([-1.0]))   # rho = -inf (an empty eventually): cannot reach r
        samples = samples[~np.isinf(at)]
        if not samples.size:
            return
    rows.append(take(expr, samples) - r)
