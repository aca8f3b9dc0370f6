r"""Quantitative semantics as objects.

A semantics says how ``and``/``or`` (and so ``always``/``eventually``, ``until``/``since``) aggregate
robustness values. It is written once against the small array API of :class:`stlc.lowering.ArrayOps`,
so every backend gets it.

Each operator's meaning is written once, in the docstrings of this module's classes: :class:`Semantics`
defines every operator at sample ``k`` in terms of the semantics' own ``conj``/``disj``, with the
conventions every semantics shares (closed intervals, ``until``'s, the end of the trace); each
semantics says what its ``conj``/``disj`` are and, where it reads better, restates a row in its own
terms. :mod:`stlc.semantics_table` renders them into docs/language.md (a test keeps the two equal).

:class:`Standard` is the Donze-Maler semantics (``min``/``max``) and equals rtamt's discrete-time
offline semantics exactly. :class:`LogSumExp` replaces them with

.. math::  \max_K(x) = \tfrac1K \log \textstyle\sum_i e^{K x_i}, \qquad \min_K(x) = -\max_K(-x),

a consistent pair (``min_K(x) = -max_K(-x)`` exactly, so ``not`` commutes as in the standard case) with
``min(x) - log(m)/K <= min_K(x) <= min(x)`` and ``max(x) <= max_K(x) <= max(x) + log(m)/K`` for ``m``
values. Windows aggregate flat (one log-sum-exp over the whole window, not nested pairs).

``until``/``since`` are defined once, for every semantics, in :meth:`Semantics.until`: the composition of
the maps ``u -> disj(g_j, conj(f_j, u))`` over the window (so the value at ``k`` reads ``k .. k+b`` and
nothing later). Each semantics says how its maps compose on arrays: clamp maps for :class:`Standard`
(:meth:`ArrayOps.clamp_scan`), Moebius maps of ``e^{KU}`` for :class:`LogSumExp`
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
    """Base class: subclasses give ``conj2``/``disj2`` and the window aggregations.

    Discrete time: a trace is sampled uniformly with period ``dt``, samples ``x_0 .. x_{n-1}``;
    ``rho(f, k)`` is the robustness of ``f`` at sample ``k``, ``conj``/``disj`` the semantics' own
    conjunction and disjunction of any number of values (associative, ``conj(x) = -disj(-x)``).

    Robustness at sample ``k``:

    ``conj``, ``disj`` of ``x_1 .. x_m``
        each semantics' own (below)
    ``a >= b``, ``a > b``
        ``a_k - b_k``
    ``a <= b``, ``a < b``
        ``b_k - a_k``
    ``true``, ``false``
        ``+inf``, ``-inf``
    ``not f``
        ``-rho(f, k)``
    ``f and g``, ``f or g``
        ``conj(rho(f, k), rho(g, k))``, ``disj(rho(f, k), rho(g, k))``
    ``f implies g``
        ``disj(-rho(f, k), rho(g, k))``
    ``f iff g``
        ``-disj(d, -d)`` with ``d = rho(f, k) - rho(g, k)``, taken as ``0`` where both are the same infinity
    ``always[a, b] f``
        ``conj`` of ``rho(f, k')`` over ``k'`` in ``[k + a, k + b]``
    ``eventually[a, b] f``
        ``disj`` over the same window
    ``historically[a, b] f``, ``once[a, b] f``
        ``conj``, ``disj`` over ``[k - b, k - a]``
    ``f until[a, b] g``
        ``conj(conj of rho(f) over [k, k + a - 1], h_{k+a}(h_{k+a+1}(... h_{k+b}(-inf))))`` with the maps
        ``h_j(u) = disj(rho(g, j), conj(rho(f, j), u))``; ``b = inf`` composes every map to the end of
        the trace (``Semantics.until``)
    ``f wuntil[a, b] g``
        weak until: ``(f until[a, b] g) or always[0, b] f`` (``g`` need not come if ``f`` holds
        throughout; ``always f`` when unbounded)
    ``f since[a, b] g``
        ``conj(conj of rho(f) over [k - a + 1, k], h_{k-a}(h_{k-a-1}(... h_{k-b}(-inf))))``, the same maps
        composed back in time

    Conventions:

    * **Intervals are closed** at both ends; bounds are in seconds and must be whole multiples of
      ``dt`` (to 1e-9 relative), otherwise error E304 names the nearest valid bounds; ``b = inf`` is
      allowed.
    * **until** does not require ``f`` at the instant ``k'`` where ``g`` is met (nor at ``k'`` when
      ``a = 0`` and ``g`` holds now): ``f`` must hold on ``[k, k' - 1]``. The value at ``k`` reads
      samples ``k .. k + b`` only, under every semantics: the horizon of ``f until[a, b] g`` is ``b``
      plus its operands'.
    * **The end of the trace**: windows are clipped to ``[0, n - 1]``. A ``conj`` over an empty window
      is ``+inf`` and a ``disj`` is ``-inf``, so ``always[1, 2] f`` is ``+inf`` at the last sample and
      ``eventually[1, 2] f`` is ``-inf``. ``stlc check`` refuses a trace shorter than a spec's finite
      horizon (error E403) so that the value at ``t = 0`` never depends on clipping; the API's
      ``check_horizon=False`` lifts that.
    """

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
    """The standard (Donze-Maler) robustness: ``and = min``, ``or = max``; it equals rtamt's
    discrete-time offline semantics exactly.

    Robustness at sample ``k``:

    ``conj``, ``disj`` of ``x_1 .. x_m``
        ``min``, ``max``
    ``f iff g``
        ``-abs(rho(f, k) - rho(g, k))`` (rtamt's convention; ``0`` where both are the same infinity)
    ``f until[a, b] g``
        ``max`` over ``k'`` in ``[k + a, k + b]`` of ``min(rho(g, k'), min of rho(f) over [k, k' - 1])``
        (the maps' composition, in closed form)
    ``f since[a, b] g``
        ``max`` over ``k'`` in ``[k - b, k - a]`` of ``min(rho(g, k'), min of rho(f) over [k' + 1, k])``
    """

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
    """Smooth robustness: log-sum-exp with sharpness ``k > 0`` (larger is closer to min/max), written
    ``K`` below (``k`` is the sample).

    Robustness at sample ``k``:

    ``conj``, ``disj`` of ``x_1 .. x_m``
        ``min_K(x) = -max_K(-x)``, ``max_K(x) = (1/K) log(exp(K x_1) + ... + exp(K x_m))``: flat over a
        whole window, within ``log(m)/K`` of ``min``, ``max``
    """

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
