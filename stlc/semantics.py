r"""Quantitative semantics as objects.

A semantics says how ``and``/``or`` (and so ``always``/``eventually``, ``until``/``since``) aggregate
robustness values. It is written once against the small array API of :class:`stlc.lowering.ArrayOps`,
so every backend gets it.

Conventions shared by every semantics (discrete time, sample period ``dt``, trace ``x_0 .. x_{n-1}``):

* ``rho(a >= b, k) = a_k - b_k``, ``rho(a <= b, k) = b_k - a_k``; ``>`` and ``<`` are the same;
* ``rho(not f) = -rho(f)``; ``true = +inf``, ``false = -inf``;
* ``rho(f iff g) = -|rho(f) - rho(g)|`` (rtamt's convention; the difference is taken as ``0`` where both
  are the same infinity, so ``true iff true`` is ``0`` under the standard semantics, never NaN);
* ``always[a,b] f`` at ``k`` aggregates ``f`` over ``k' in [k+a, k+b]`` with ``conj``, ``eventually`` with
  ``disj``; ``historically``/``once`` over ``[k-b, k-a]``. Intervals are closed, ``b = inf`` allowed;
* ``f until[a,b] g`` at ``k`` = ``disj`` over ``k' in [k+a, k+b]`` of ``conj(g(k'), conj of f over [k, k'-1])``
  (``f`` need not hold at ``k'`` itself); ``f since[a,b] g`` = ``disj`` over ``k' in [k-b, k-a]`` of
  ``conj(g(k'), conj of f over [k'+1, k])``;
* windows are clipped to the trace ``[0, n-1]``; ``conj`` of nothing is ``+inf``, ``disj`` of nothing ``-inf``.

:class:`Standard` is the Donze-Maler semantics (``min``/``max``) and equals rtamt's discrete-time
offline semantics exactly. :class:`LogSumExp` replaces them with

.. math::  \max_k(x) = \tfrac1k \log \textstyle\sum_i e^{k x_i}, \qquad \min_k(x) = -\max_k(-x),

a consistent pair (``min_k(x) = -max_k(-x)`` exactly, so ``not`` commutes as in the standard case) with
``min(x) - log(m)/k <= min_k(x) <= min(x)`` and ``max(x) <= max_k(x) <= max(x) + log(m)/k`` for ``m``
values. Windows aggregate flat (one log-sum-exp over the whole window, not nested pairs). The smooth
``until`` uses the same window decomposition as the exact one with smooth ``conj``/``disj``; its
unbounded core, the recurrence ``U_k = disj(g_k, conj(f_k, U_{k+1}))``, is evaluated exactly (to
rounding) by a vectorised scan of Moebius maps (:mod:`stlc.smooth_until`), not a loop.
"""

from __future__ import annotations

import abc
import math
import numbers
from dataclasses import dataclass
from typing import Any, Sequence


class Semantics(abc.ABC):
    """Base class: subclasses give ``conj2``/``disj2`` and the window aggregations."""

    name = "semantics"
    exact = False

    def conj(self, ops, xs: Sequence):
        out = xs[0]
        for x in xs[1:]:
            out = self.conj2(ops, out, x)
        return out

    def disj(self, ops, xs: Sequence):
        out = xs[0]
        for x in xs[1:]:
            out = self.disj2(ops, out, x)
        return out

    @abc.abstractmethod
    def conj2(self, ops, a, b):
        """Combine two robustness arrays."""

    @abc.abstractmethod
    def disj2(self, ops, a, b):
        """Combine two robustness arrays."""

    @abc.abstractmethod
    def window(self, ops, x, lo: int, hi, kind: str, future: bool):
        """Aggregate ``x`` over the window ``[k+lo, k+hi]`` (future) or ``[k-hi, k-lo]`` (past)."""

    @abc.abstractmethod
    def iff(self, ops, a, b):
        """Combine two robustness arrays."""


@dataclass(frozen=True)
class Standard(Semantics):
    """The standard (Donze-Maler) robustness: ``and = min``, ``or = max``."""

    name = "standard"
    exact = True

    def conj2(self, ops, a, b):
        return ops.minimum(a, b)

    def disj2(self, ops, a, b):
        return ops.maximum(a, b)

    def window(self, ops, x, lo, hi, kind, future):
        return ops.window_extremum(x, lo, hi, kind, future)

    def iff(self, ops, a, b):
        return ops.neg_abs_difference(a, b)

    def __str__(self) -> str:
        return "standard"


@dataclass(frozen=True)
class LogSumExp(Semantics):
    """Smooth robustness: log-sum-exp with sharpness ``k > 0`` (larger is closer to min/max)."""

    k: float = 10.0
    name = "logsumexp"

    def __post_init__(self) -> None:
        k = self.k
        # A real number, or a number-like scalar (a numpy float, a 0-d torch tensor for a learnt k).
        if isinstance(k, (bool, str, bytes)) or not (isinstance(k, numbers.Real) or hasattr(type(k), "__float__")):
            raise TypeError(f"LogSumExp's sharpness k must be a number, got {type(k).__name__} {k!r}")
        try:
            value = float(k)
        except (TypeError, ValueError):
            raise TypeError(f"LogSumExp's sharpness k must be a single number, got {type(k).__name__} {k!r}") from None
        if not (value > 0 and math.isfinite(value)):
            raise ValueError(f"LogSumExp needs a positive finite sharpness k, got {k!r}")

    def disj2(self, ops, a, b):
        k = self.k
        return ops.mul(ops.logaddexp(ops.mul(a, k), ops.mul(b, k)), 1.0 / k)

    def conj2(self, ops, a, b):
        return ops.neg(self.disj2(ops, ops.neg(a), ops.neg(b)))

    def window(self, ops, x, lo, hi, kind, future):
        k = self.k
        if kind == "max":
            return ops.mul(ops.window_logsumexp(ops.mul(x, k), lo, hi, future), 1.0 / k)
        return ops.mul(ops.window_logsumexp(ops.mul(x, -k), lo, hi, future), -1.0 / k)

    def iff(self, ops, a, b):
        # -max_k(a - b, b - a): a smooth lower bound of -|a - b|.
        d = ops.difference(a, b)
        return ops.neg(self.disj2(ops, d, ops.neg(d)))

    def __str__(self) -> str:
        return f"logsumexp(k={self.k:g})"


def parse_semantics(text: str) -> Semantics:
    """``standard`` (``std``) or ``logsumexp`` / ``logsumexp:K`` (``lse``, ``lse:K``): the CLI's
    ``--semantics`` spelling, also accepted by the API's ``semantics=`` argument. Raises ``ValueError``."""
    name, colon, arg = text.strip().partition(":")
    name, arg = name.strip().lower(), arg.strip()
    if name in ("standard", "std") and not colon:
        return Standard()
    if name in ("logsumexp", "lse"):
        if not colon:
            return LogSumExp()
        try:
            k = float(arg)
        except ValueError:
            raise ValueError(f"the sharpness in semantics {text!r} must be a number, e.g. 'logsumexp:10'") from None
        return LogSumExp(k)
    raise ValueError(f"unknown semantics {text!r}: use 'standard' or 'logsumexp[:K]'")


def as_semantics(value: Any, argument: str = "semantics") -> Semantics:
    """What the API's ``semantics=`` argument accepts: a :class:`Semantics` instance, ``None`` (the
    standard semantics), or the CLI's spelling (``"standard"``, ``"logsumexp"``, ``"logsumexp:K"``).
    A class instead of an instance, or anything else, is a ``TypeError`` naming ``argument``."""
    if isinstance(value, Semantics):
        return value
    if value is None:
        return Standard()
    if isinstance(value, str):
        try:
            return parse_semantics(value)
        except ValueError as exc:
            raise ValueError(f"{argument}: {exc}") from None
    if isinstance(value, type) and issubclass(value, Semantics):
        example = "stlc.LogSumExp(10)" if issubclass(value, LogSumExp) else f"stlc.{value.__name__}()"
        raise TypeError(f"{argument}={value.__name__} is the class; pass an instance, e.g. {argument}={example}")
    raise TypeError(f"{argument} must be a stlc.Semantics (stlc.Standard() or stlc.LogSumExp(k)) or one of "
                    f"'standard', 'logsumexp', 'logsumexp:K'; got {type(value).__name__} {value!r}")
