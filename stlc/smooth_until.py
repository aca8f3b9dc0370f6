r"""Unbounded ``until``/``since`` under :class:`~stlc.semantics.LogSumExp` as a vectorised scan.

One implementation for every array library whose module offers numpy's names (``where``,
``logaddexp``, ``isfinite``, ``maximum``, ``minimum``, ``amax``/``amin`` with ``axis``/``keepdims``,
``concatenate``, ``full_like``, ``zeros_like``): numpy for the reference
monitor (:meth:`stlc.monitor.NumpyOps.moebius_scan`) and torch >= 2 for the differentiable backend
(``stlc_torch.ops.smooth_until_scan``). Time is the *last* axis; leading axes are a batch.

The math. With ``disj(a, b) = log(e^{ka} + e^{kb})/k`` and ``conj(a, b) = -disj(-a, -b)``, the
recurrence of ``f until g``

.. math::  U_k = \mathrm{disj}\big(g_k, \mathrm{conj}(f_k, U_{k+1})\big), \qquad U_n = -\infty,

is, in ``z = e^{kU}``, a *Moebius map*: ``e^{k\,conj(f, U)} = z / (e^{-kf} z + 1)``, so

.. math::  e^{kU_k} = \frac{(e^{k(g_k-f_k)} + 1)\,z + e^{kg_k}}{e^{-kf_k}\,z + 1}, \qquad z = e^{kU_{k+1}},

the projective action of ``M_k = [[e^{k(g_k-f_k)} + 1, e^{kg_k}], [e^{-kf_k}, 1]]``. Moebius maps
compose by matrix products, and products are associative, so ``U_k`` is ``M_k M_{k+1} ... M_{n-1}``
applied to ``z = 0`` (``U = -inf`` past the trace): ``U_k = log(P_12 / P_22) / k`` for that product
``P``. Products ``P^{(s)}_k = M_k ... M_{k+s-1}`` follow by doubling (a Hillis-Steele scan),
``P^{(2s)}_k = P^{(s)}_k P^{(s)}_{k+s}``, padded with the identity past the end: ``ceil(log2 n)``
vectorised steps instead of ``n`` sequential ones. To keep the work near ``O(n)`` rather than
``O(n log n)``, the scan runs in two levels (:func:`smooth_until_scan`): within blocks of
:data:`BLOCK` samples, then over the blocks' products. ``since`` is ``until`` on the reversed trace.

The entries grow like ``e^{n k |g - f|}``, so a matrix is kept in log space and normalised by its
``(2,2)`` entry: ``(p, q, r) = log(M_11, M_12, M_21) - log M_22``; with ``A = (p, q, r)`` and
``B = (p', q', r')`` the product is, in log space (each entry one ``logaddexp``),

.. math::  c_{22} = \mathrm{lae}(r + q', 0),\ (p, q, r)_{AB} = \big(\mathrm{lae}(p + p', q + r'),\ \mathrm{lae}(p + q', q),\ \mathrm{lae}(r + p', r')\big) - c_{22},

and the identity is ``(0, -inf, -inf)``. The left factor's entries are always finite (``g`` and ``f``
are, see below), so no ``inf - inf`` arises. It runs in float64 (the callers convert): the log
entries reach ``n k |g - f|``, and their rounding is what the result loses.

Infinite operands (``true``, ``false``, empty windows at the trace's end) would make entries
infinite; :func:`finite_stand_ins` replaces them by finite values that act exactly like them, and the
results are mapped back to ``+-inf`` afterwards. Nothing reads a value back to the host (no ``if`` on
array contents), so a torch graph stays on its device and differentiable: the gradient of the scan is
that of ``logaddexp`` and ``where``, finite everywhere.

:meth:`stlc.monitor.NumpyOps.recurrence` (and its torch twin) is the plain loop, kept as the reference
the scan is tested against.
"""

from __future__ import annotations

import math
from typing import Any, Callable

import numpy as np

INF = math.inf


def _identity(x):
    return x


BLOCK = 16  # samples per block of the two-level scan (see smooth_until_scan)


def smooth_until_scan(f, g, k: float, future: bool, xp: Any = np,
                      detach: Callable[[Any], Any] = _identity):
    """Unbounded smooth ``f until g`` (``future``) or ``f since g`` with sharpness ``k`` at every
    sample, by the Moebius-map scan of the module docstring.

    ``f`` and ``g`` are float64 arrays of the same shape from the array module ``xp`` (time on the
    last axis; the caller converts, so that it keeps control of copies and of the autograd graph); the
    result has that shape. ``detach`` cuts the gradient through the trace-wide bounds of
    :func:`finite_stand_ins` (``torch.Tensor.detach``; the identity for numpy).

    Two levels, so that the work is ``O(n)`` up to a small ``log`` term. The trace is padded with
    ``f = true, g = false`` (``U_k = U_{k+1}`` there: exact) to whole blocks of :data:`BLOCK`; the
    doubling scan gives, inside every block at once, the product ``P_i`` from ``i`` to the block's
    end (``log2 BLOCK`` steps on ``n`` entries); the same scan over the blocks' totals (``log2(n /
    BLOCK)`` steps on ``n / BLOCK`` entries) gives ``w_b = k U`` at the start of each block; and
    ``k U_i = log((e^{p_i + w} + e^{q_i}) / (e^{r_i + w} + 1))`` with ``w`` that of the next block
    (``-inf`` after the last). About 18 ``logaddexp`` passes over the trace instead of
    ``4 log2 n``. ``since`` is ``until`` on the time-reversed trace.
    """
    if not future:
        reverse = (-1,)
        return xp.flip(smooth_until_scan(xp.flip(f, reverse), xp.flip(g, reverse), k, True, xp, detach), reverse)
    n = f.shape[-1]
    blocks = max(1, -(-n // BLOCK))
    f, g = _pad_end(f, blocks * BLOCK, INF, xp), _pad_end(g, blocks * BLOCK, -INF, xp)
    f, g, top, bottom = finite_stand_ins(f, g, k, blocks * BLOCK, xp, detach)
    kf, kg = f * k, g * k
    zero = xp.zeros_like(kf[..., :1])
    shape = (*kf.shape[:-1], blocks, BLOCK)
    # M_i in log space, normalised by M_22 = 1: (log M_11, log M_12, log M_21); one row per block
    m = (xp.logaddexp(kg - kf, zero).reshape(shape), kg.reshape(shape), (-kf).reshape(shape))
    inner = _suffix_products(m, xp)                                # P_i: from i to its block's end
    total = _suffix_products(tuple(t[..., 0] for t in inner), xp)  # from block b to the trace's end
    last = total[1]                                                    # k U at each block's start
    w = xp.concatenate([last[..., 1:], xp.full_like(last[..., :1], -INF)], axis=-1)[..., None]  # the next one's
    p, q, r = inner
    u = (xp.logaddexp(p + w, q) - xp.logaddexp(r + w, zero[..., None, :])).reshape(kf.shape)[..., :n] / k
    return xp.where(u >= top, INF, xp.where(u <= bottom, -INF, u))


def smooth_until_window(f, g, k: float, length: int, future: bool, xp: Any = np,
                        detach: Callable[[Any], Any] = _identity):
    """Smooth ``f until[0, length-1] g`` (``future``) or ``f since[0, length-1] g``: the product
    ``M_i M_{i+1} ... M_{i+length-1}`` of the window's Moebius maps applied to ``z = 0``, so the value
    at ``i`` reads samples ``i .. i+length-1`` only. The product of the window is combined from the
    disjoint power-of-two blocks of ``length`` (``O(n log length)``; the maps do not commute, so the
    blocks multiply in time order). Arguments as :func:`smooth_until_scan`."""
    if not future:
        reverse = (-1,)
        return xp.flip(smooth_until_window(xp.flip(f, reverse), xp.flip(g, reverse), k, length, True, xp, detach),
                       reverse)
    n = f.shape[-1]
    f, g, top, bottom = finite_stand_ins(f, g, k, n, xp, detach)
    kf, kg = f * k, g * k
    zero = xp.zeros_like(kf)
    block = (xp.logaddexp(kg - kf, zero), kg, -kf)    # M_i, log space, normalised by M_22 = 1

    def later(m, s: int):  # the map at i + s; the identity (0, -inf, -inf) past the end
        fills = (0.0, -INF, -INF)
        return tuple(xp.concatenate([t[..., s:], xp.full_like(t[..., :min(s, n)], v)], axis=-1)[..., :n]
                     for t, v in zip(m, fills))

    result, offset, size, remaining = None, 0, 1, length
    while remaining:
        if remaining & 1:
            part = later(block, offset) if offset else block
            result = part if result is None else _compose(result, part, xp)
            offset += size
        remaining >>= 1
        if remaining:
            block = _compose(block, later(block, size), xp)
            size *= 2
    u = result[1] / k     # (M z)_1 / (M z)_2 at z = 0 is M_12 / M_22: k U = q
    return xp.where(u >= top, INF, xp.where(u <= bottom, -INF, u))


def _compose(a, b, xp):
    """The product ``A B`` of two Moebius maps in log space, each normalised by its ``(2,2)`` entry."""
    (p, q, r), (p2, q2, r2) = a, b
    zero = xp.zeros_like(p)
    c22 = xp.logaddexp(r + q2, zero)
    return (xp.logaddexp(p + p2, q + r2) - c22, xp.logaddexp(p + q2, q) - c22, xp.logaddexp(r + p2, r2) - c22)


def _suffix_products(m, xp):
    """Doubling scan along the last axis: ``M_i M_{i+1} ... M_{L-1}`` for every ``i``, each map
    ``(p, q, r)`` in log space normalised by its ``(2,2)`` entry; the identity ``(0, -inf, -inf)``
    past the end. ``ceil(log2 L)`` steps of four ``logaddexp``; every entry stays finite."""
    p, q, r = m
    length = p.shape[-1]

    def later(t, s: int, fill: float):  # t at i + s, fill (the identity's entry) past the end
        return xp.concatenate([t[..., s:], xp.full_like(t[..., :s], fill)], axis=-1)

    size = 1
    while size < length:
        p, q, r = _compose((p, q, r), (later(p, size, 0.0), later(q, size, -INF), later(r, size, -INF)), xp)
        size *= 2
    return p, q, r


def _pad_end(t, length: int, fill: float, xp):
    """``t`` (at least one sample) extended with ``fill`` to ``length`` samples on the last axis."""
    while t.shape[-1] < length:
        t = xp.concatenate([t, xp.full_like(t[..., :length - t.shape[-1]], fill)], axis=-1)
    return t


def finite_stand_ins(f, g, k: float, n: int, xp: Any = np, detach: Callable[[Any], Any] = _identity):
    """Replace the infinite entries of ``f`` and ``g`` by finite values that act exactly like them;
    return ``f``, ``g`` and the thresholds ``top``, ``bottom`` at or beyond which a result is ``+-inf``.

    With ``A``/``B`` the largest/smallest finite entry of the trace (or 0) and ``d = (log(n+1) + 60)/k``,
    every finite robustness of the until lies in ``[B - log(n)/k, A + log(n)/k]``, strictly inside
    ``(B - d, A + d)``. ``g = +inf`` becomes ``A + 2d`` (its results stay ``>= A + 2d``), ``f = +inf``
    becomes ``A + 4d`` (``conj`` with it is the identity on every value below ``A + 3d`` to a relative
    ``e^-60``), and symmetrically ``f = -inf`` becomes ``B - 2d``, ``g = -inf`` becomes ``B - 4d``. The
    results ``>= A + d`` are then ``+inf`` and those ``<= B - d`` are ``-inf``, as in the exact recurrence;
    the others are unchanged to rounding. ``A`` and ``B`` stay arrays (per trace of a batch): no host
    synchronisation.
    """
    finite_f, finite_g = xp.where(xp.isfinite(f), f, 0.0), xp.where(xp.isfinite(g), g, 0.0)
    top = detach(xp.maximum(xp.amax(finite_f, axis=-1, keepdims=True), xp.amax(finite_g, axis=-1, keepdims=True)))
    bottom = detach(xp.minimum(xp.amin(finite_f, axis=-1, keepdims=True),
                               xp.amin(finite_g, axis=-1, keepdims=True)))
    d = (math.log(n + 1) + 60.0) / k
    f = xp.where(f == INF, top + 4 * d, xp.where(f == -INF, bottom - 2 * d, f))
    g = xp.where(g == INF, top + 2 * d, xp.where(g == -INF, bottom - 4 * d, g))
    return f, g, top + d, bottom - d
