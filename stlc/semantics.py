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
values. Windows aggregate flat (one log-sum-exp over the whole window, not nested pairs).

``until``/``since`` are defined once, for every semantics, in :meth:`Semantics.until`: the composition of
the maps ``u -> disj(g_j, conj(f_j, u))`` over the window (so the value at ``k`` reads ``k .. k+b`` and
nothing later). Each semantics says how its maps compose on arrays: clamp maps for :class:`Standard`
(:meth:`ArrayOps.clamp_scan`), Moebius maps of ``e^{kU}`` for :class:`LogSumExp`
(:meth:`ArrayOps.moebius_scan`, a vectorised scan in :mod:`stlc.smooth_until`), a sequential
recurrence for any other.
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

    # ---- until and since: the one definition, for every semantics and every array backend
    def until(self, ops, f, g, lo: int, hi, future: bool):
        r"""``f until[lo, hi] g`` (``future``) or ``f since[lo, hi] g`` at every sample.

        With the clipped maps ``h_j(u) = disj(g_j, conj(f_j, u))``,

        .. math:: (f\,U_{[0,w]}\,g)(k) = h_k \circ h_{k+1} \circ \dots \circ h_{k+w}(-\infty), \qquad
                  (f\,U_{[a,b]}\,g)(k) = \mathrm{conj}\big(\mathrm{conj}_{[k,k+a-1]} f,\ (f\,U_{[0,b-a]}\,g)(k+a)\big),

        and the unbounded ``f U g`` composes every map to the end of the trace. ``since`` mirrors it
        in time. So ``f`` is needed on ``[k, k'-1]``, not at the instant ``k'`` where ``g`` is met, and
        the value at ``k`` reads samples ``k .. k+b`` only (the horizon is ``b``, whatever the
        semantics). Under the standard semantics this is exactly the textbook
        ``max_{k'} min(g(k'), min f[k, k'-1])``."""
        core = self.until_core(ops, f, g, future) if hi is None else self.until_window(ops, f, g, hi - lo + 1, future)
        if lo == 0:
            return core
        shifted = ops.shift(core, (1 if future else -1) * lo, -math.inf)
        held = self.window(ops, f, 0, lo - 1, "min", future)   # f on [k, k+lo-1] (future) or [k-lo+1, k]
        return self.conj2(ops, held, shifted)

    def until_core(self, ops, f, g, future: bool):
        """The unbounded ``U(k) = disj(g_k, conj(f_k, U(k +- 1)))``, ``-inf`` outside the trace."""
        return ops.recurrence(f, g, self, future)

    def until_window(self, ops, f, g, length: int, future: bool):
        """``f until[0, length-1] g``: by default the lattice identity
        ``conj(disj of g over the window, unbounded until)`` (exact for min/max)."""
        return self.conj2(ops, self.window(ops, g, 0, length - 1, "max", future), self.until_core(ops, f, g, future))

    def scalar_rules(self):
        """``(conj2, disj2, iff)`` on plain floats, for the online monitor's stream."""
        raise TypeError(f"the semantics {self} has no scalar rules for streaming")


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

    # the clamp maps u -> max(g, min(f, u)) compose in closed form: array backends scan them
    def until_core(self, ops, f, g, future):
        return ops.clamp_scan(f, g, future)

    def until_window(self, ops, f, g, length, future):
        return ops.clamp_window(f, g, length, future)

    def scalar_rules(self):
        def iff(x, y):
            return -abs(0.0 if x == y else x - y)
        return (lambda x, y: x if x < y else y), (lambda x, y: x if x > y else y), iff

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

    # the maps are Moebius maps of e^{kU} (see stlc.smooth_until): they compose too
    def until_core(self, ops, f, g, future):
        return ops.moebius_scan(f, g, self, future)

    def until_window(self, ops, f, g, length, future):
        # The composition of the window's maps, not the lattice identity: under a smooth disj that
        # identity would read the whole rest of the trace, past the spec's horizon.
        return ops.moebius_window(f, g, self, length, future)

    def scalar_rules(self):
        kk = float(self.k)
        inv = 1.0 / kk

        def disj2(x, y):
            return logaddexp(x * kk, y * kk) * inv

        def conj2(x, y):
            return -disj2(-x, -y)

        def iff(x, y):
            d = 0.0 if x == y else x - y   # the lowering's ``difference``: 0 for equal infinities
            return -disj2(d, -d)
        return conj2, disj2, iff

    def __str__(self) -> str:
        return f"logsumexp(k={self.k:g})"


def logaddexp(x: float, y: float) -> float:
    """numpy's ``logaddexp`` on two floats, operation for operation (so streamed values equal the
    arrays' to the bit)."""
    if x == y:
        return x + _LOG2
    tmp = x - y
    if tmp > 0:
        return x + math.log1p(math.exp(-tmp))
    if tmp <= 0:
        return y + math.log1p(math.exp(tmp))
    return tmp


_LOG2 = math.log(2.0)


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
