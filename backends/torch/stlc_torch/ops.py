r"""The torch array API of the one lowering (:class:`stlc.lowering.ArrayOps`).

A signal is a tensor whose *last* axis is time: ``(time,)``, ``(batch, time)`` or any leading batch
shape; scalars (constants, params) are Python floats or tensors that broadcast (a per-trace param is a
``(batch, 1)`` tensor). Constants and fills take the dtype and device of the inputs, so the same code
runs in float32 or float64, on the CPU or a GPU.

Every kernel is vectorised over time and uses ``O(n)`` memory whatever the window:

* sliding ``min``/``max`` over a window of ``w`` samples: van Herk / Gil-Werman. Cut the (padded)
  signal into blocks of ``w``; ``torch.cummin``/``cummax`` give each block's prefix ``P`` and suffix
  ``S`` scans; the window starting at ``i`` is the tail of one block and the head of the next, so
  ``y[i] = op(S[i], P[i + w - 1])``. Three passes, ``O(n)`` work, independent of ``w``. The gradient
  is torch's: ``cummax`` sends it to the (last) arg-max, ``torch.maximum`` splits ties in halves.
* sliding log-sum-exp: the same block decomposition with ``torch.logcumsumexp``. The two parts are
  disjoint except at block starts, where ``S[i]`` alone is the window (``P[i + w - 1]`` would count the
  block twice), so ``y[i] = S[i]`` there and ``logaddexp(S[i], P[i + w - 1])`` elsewhere. Exact, unlike
  a difference of one running log-sum-exp, which cancels catastrophically.
* unbounded windows: one ``cummin``/``cummax``/``logcumsumexp`` (flipped for the future).
* ``until``/``since`` under :class:`~stlc.semantics.Standard`: the associative clamp-map scan of
  :mod:`stlc.lowering` (``O(n log n)`` work, ``log n`` vectorised steps) when unbounded; over
  ``[a, b]``, the same maps composed over the ``b - a + 1`` samples of the window from its
  power-of-two blocks (``O(n log(b - a))``, :meth:`TorchOps.clamp_window`).
* ``until``/``since`` under :class:`~stlc.semantics.LogSumExp`: the smooth recurrence
  ``U_k = disj_k(g_k, conj_k(f_k, U_{k+1}))`` is a *Moebius map* of ``z = exp(k U)``:

  .. math::  e^{kU_k} = \frac{(e^{k(g-f)} + 1)\,z + e^{kg}}{e^{-kf}\,z + 1}, \qquad z = e^{kU_{k+1}},

  i.e. the matrix ``[[e^{k(g-f)} + 1, e^{kg}], [e^{-kf}, 1]]`` acting projectively. Maps compose by
  matrix products, which are associative, so the whole recurrence is a doubling scan of 2x2 matrices
  kept in log space (each entry of a product is a ``logaddexp``) and normalised so the ``(2,2)`` entry
  is 1; with ``U = -inf`` past the trace (``z = 0``) the answer is ``U_k = log(M_12 / M_22) / k``.
  Two levels (within blocks of 16 samples, then over the blocks' products): about ``O(n)`` work in
  ``O(log n)`` vectorised steps instead of ``n`` sequential ones. It runs in
  float64 (entries of long products grow like ``n k |g - f|``). Infinite operands (``true``,
  ``false``, empty windows at the trace's end) get finite stand-ins that act exactly like them (see
  :func:`stlc.smooth_until.finite_stand_ins`). The scan is written once, against numpy's names, in
  :mod:`stlc.smooth_until` (the numpy monitor runs the same code); over ``[a, b]`` the window's maps
  are multiplied from power-of-two blocks (:func:`stlc.smooth_until.smooth_until_window`), so the
  value never reads past the horizon; :meth:`TorchOps.recurrence` is the plain loop, kept as the
  reference.

Infinite robustness values never produce NaN gradients here: ``logaddexp`` is written so both
arguments may be the same infinity, and ``logcumsumexp``'s NaN gradient at infinite entries is
replaced by 0 (those entries are constants or padding; no signal reaches them).
"""

from __future__ import annotations

from typing import Callable, Optional

import torch
import torch.nn.functional as F

from stlc.lowering import INF, ArrayOps
from stlc.semantics import Semantics
from stlc.smooth_until import smooth_until_scan as _shared_smooth_until_scan
from stlc.smooth_until import smooth_until_window as _shared_smooth_until_window


class TorchOps(ArrayOps):
    """Torch tensors with time on the last axis; ``n`` samples; constants in ``dtype`` on ``device``."""

    name = "torch"

    def __init__(self, n: int, dtype: torch.dtype = torch.float64, device=None):
        super().__init__(n)
        self.dtype = dtype
        self.device = torch.device(device) if device is not None else torch.device("cpu")

    # ---- conversion ------------------------------------------------------------------------
    def tensor(self, x) -> torch.Tensor:
        """``x`` as a tensor of this dtype and device (a scalar becomes a 0-d tensor)."""
        if isinstance(x, torch.Tensor):
            if x.dtype != self.dtype or x.device != self.device:
                x = x.to(device=self.device, dtype=self.dtype)
            return x
        return torch.tensor(float(x), dtype=self.dtype, device=self.device)

    def full(self, value):
        return torch.full((self.n,), float(value), dtype=self.dtype, device=self.device)

    def broadcast(self, x):
        x = self.tensor(x)
        if x.ndim == 0:
            return x.expand(self.n)
        if x.shape[-1] != self.n:
            if x.shape[-1] == 1:  # a per-trace value, e.g. a (batch, 1) param
                return x.expand(*x.shape[:-1], self.n)
            raise ValueError(f"expected {self.n} samples on the last axis, got shape {tuple(x.shape)}")
        return x

    # ---- elementwise -----------------------------------------------------------------------
    def shift(self, x, k, fill):
        x = self.broadcast(x)
        if k == 0:
            return x
        if abs(k) >= self.n:
            return torch.full(x.shape, float(fill), dtype=x.dtype, device=x.device)
        if k > 0:
            return F.pad(x[..., k:], (0, k), value=float(fill))
        return F.pad(x[..., :k], (-k, 0), value=float(fill))

    def div(self, a, b):
        """``a / b``, undefined (NaN) where ``b == 0``, as in the reference monitor."""
        a, b = self.tensor(a), self.tensor(b)
        return torch.where(b == 0, torch.nan, a / b)

    def pow(self, a, k):
        if k < 0:  # 0 ^ -k is a division by zero
            return self.div(1.0, torch.pow(self.tensor(a), -k))
        return torch.pow(self.tensor(a), k)

    def abs(self, a):
        return torch.abs(self.tensor(a))

    def sqrt(self, a):
        return torch.sqrt(self.tensor(a))

    def minimum(self, a, b):
        return torch.minimum(self.tensor(a), self.tensor(b))

    def maximum(self, a, b):
        return torch.maximum(self.tensor(a), self.tensor(b))

    def logaddexp(self, a, b):
        return safe_logaddexp(self.tensor(a), self.tensor(b))

    def difference(self, a, b):
        """``a - b``, ``0`` where both are the same infinity (``iff`` needs it). The infinite entries are
        masked out of the subtraction itself, so no ``inf - inf`` NaN reaches a gradient."""
        a, b = self.tensor(a), self.tensor(b)
        same = (a == b) & torch.isinf(a)
        zero = torch.zeros((), dtype=self.dtype, device=self.device)
        return torch.where(same, zero, a) - torch.where(same, zero, b)

    def neg_abs_difference(self, a, b):
        return -torch.abs(self.difference(a, b))

    # ---- windows ---------------------------------------------------------------------------
    def _kind(self, op: Callable) -> Optional[str]:
        if op == self.minimum:
            return "min"
        if op == self.maximum:
            return "max"
        if op == self.logaddexp:
            return "lse"
        return None

    def scan(self, x, op, identity, reverse):
        kind = self._kind(op)
        if kind is None:
            return super().scan(x, op, identity, reverse)
        x = self.broadcast(x)
        cumulative = _CUMULATIVE[kind]
        if reverse:
            return cumulative(x.flip(-1)).flip(-1)
        return cumulative(x)

    def sliding(self, x, length, op, identity, future):
        kind = self._kind(op)
        if kind is None:
            return super().sliding(x, length, op, identity, future)
        if length >= self.n:
            return self.scan(x, op, identity, reverse=future)
        x = self.broadcast(x)
        if length <= 1:
            return x
        if future:
            return block_window(x, length, kind, identity)
        return block_window(x.flip(-1), length, kind, identity).flip(-1)

    # ---- until / since ---------------------------------------------------------------------
    def moebius_scan(self, f, g, semantics: Semantics, future: bool):
        f, g = torch.broadcast_tensors(self.broadcast(f), self.broadcast(g))
        return smooth_until_scan(f, g, semantics.k, future).to(self.dtype)

    def moebius_window(self, f, g, semantics: Semantics, length: int, future: bool):
        f, g = torch.broadcast_tensors(self.broadcast(f), self.broadcast(g))
        return smooth_until_window(f, g, semantics.k, length, future).to(self.dtype)

    def clamp_window(self, f, g, length: int, future: bool):
        """Standard ``f until[0, length-1] g`` (``future``) or ``f since[0, length-1] g``, exactly: the
        composition ``h_k o h_{k+1} o ... o h_{k+length-1}`` of the clamp maps
        ``h_j(u) = max(g_j, min(f_j, u))`` applied to ``-inf``, slid over the trace from the
        power-of-two blocks of ``length`` (``O(n log length)``, against the ``O(n log n)`` of the
        unbounded scan plus a window that the generic decomposition needs)."""
        if length >= self.n:
            return self.clamp_scan(f, g, future)
        a, b = torch.broadcast_tensors(self.broadcast(g), self.broadcast(f))
        step = 1 if future else -1

        def compose(outer, inner):  # (outer o inner)(u) = max(A, min(B, u))
            (a1, b1), (a2, b2) = outer, inner
            return torch.maximum(a1, torch.minimum(b1, a2)), torch.minimum(b1, b2)

        def shifted(m, s):  # the identity map (-inf, +inf) past the trace
            return self.shift(m[0], step * s, -INF), self.shift(m[1], step * s, INF)

        result, offset, block, size, remaining = None, 0, (a, b), 1, length
        while remaining:
            if remaining & 1:
                part = shifted(block, offset) if offset else block
                result = part if result is None else compose(result, part)
                offset += size
            remaining >>= 1
            if remaining:
                block = compose(block, shifted(block, size))
                size *= 2
        return result[0]

    def recurrence(self, f, g, semantics, future):
        """``U(k) = disj(g_k, conj(f_k, U(k+-1)))``, one sample at a time (``n`` sequential steps)."""
        f, g = torch.broadcast_tensors(self.broadcast(f), self.broadcast(g))
        previous = torch.full(f.shape[:-1], -INF, dtype=self.dtype, device=self.device)
        out = [None] * self.n
        order = range(self.n - 1, -1, -1) if future else range(self.n)
        for i in order:
            previous = semantics.disj2(self, g[..., i], semantics.conj2(self, f[..., i], previous))
            out[i] = previous
        return torch.stack(out, dim=-1)


# ------------------------------------------------------------------------------------ kernels


def safe_logaddexp(a: torch.Tensor, b: torch.Tensor) -> torch.Tensor:
    """``log(e^a + e^b)`` whose value and gradient are defined when ``a`` and ``b`` are the same
    infinity (``torch.logaddexp`` gives a NaN gradient there): ``max(a, b) + log1p(e^{-|a - b|})``
    where the maximum is finite, the maximum itself elsewhere."""
    m = torch.maximum(a, b)
    finite = torch.isfinite(m)
    zero = torch.zeros((), dtype=m.dtype, device=m.device)
    d = torch.where(finite, a, zero) - torch.where(finite, b, zero)
    return torch.where(finite, m + torch.log1p(torch.exp(-torch.abs(d))), m)


def _zero_grad_at_infinities(x: torch.Tensor) -> torch.Tensor:
    """Identity whose gradient is 0 wherever ``x`` is infinite (logcumsumexp's backward gives NaN
    there; those entries are constants or padding, so 0 is the right answer)."""
    if x.requires_grad:
        infinite = torch.isinf(x.detach())
        x = x.clone()
        x.register_hook(lambda g: None if g is None else
                        torch.where(infinite, torch.zeros((), dtype=g.dtype, device=g.device), g))
    return x


def _logcumsumexp(x: torch.Tensor) -> torch.Tensor:
    return torch.logcumsumexp(_zero_grad_at_infinities(x), dim=-1)


_CUMULATIVE: dict[str, Callable[[torch.Tensor], torch.Tensor]] = {
    "min": lambda x: torch.cummin(x, dim=-1).values,
    "max": lambda x: torch.cummax(x, dim=-1).values,
    "lse": _logcumsumexp,
}


def block_window(x: torch.Tensor, w: int, kind: str, identity: float) -> torch.Tensor:
    """``y[..., i] = agg(x[..., i : i + w])`` clipped at the end of the trace, ``agg`` one of
    ``min``, ``max``, ``lse`` (log-sum-exp); ``O(n)`` time and memory (see the module docstring)."""
    n = x.shape[-1]
    blocks = -(-(n + w - 1) // w)
    padded = F.pad(x, (0, blocks * w - n), value=float(identity))
    grid = padded.reshape(*x.shape[:-1], blocks, w)
    cumulative = _CUMULATIVE[kind]
    prefix = cumulative(grid).reshape(*x.shape[:-1], blocks * w)[..., w - 1:w - 1 + n]
    suffix = cumulative(grid.flip(-1)).flip(-1).reshape(*x.shape[:-1], blocks * w)[..., :n]
    if kind == "min":
        return torch.minimum(suffix, prefix)
    if kind == "max":
        return torch.maximum(suffix, prefix)
    block_start = torch.arange(n, device=x.device) % w == 0
    return torch.where(block_start, suffix, safe_logaddexp(suffix, prefix))


def smooth_until_scan(f: torch.Tensor, g: torch.Tensor, k: float, future: bool) -> torch.Tensor:
    """Unbounded smooth ``f until g`` (``future``) or ``f since g`` under
    :class:`~stlc.semantics.LogSumExp` (``k``): the Moebius-map scan of the module docstring, the one
    implementation :func:`stlc.smooth_until.smooth_until_scan` that the numpy monitor runs too, here
    on torch tensors in float64 (or a wider input dtype), with the stand-ins' bounds detached."""
    work = _work_dtype(f)
    return _shared_smooth_until_scan(f.to(work), g.to(work), k, future, xp=torch, detach=torch.Tensor.detach)


def smooth_until_window(f: torch.Tensor, g: torch.Tensor, k: float, length: int, future: bool) -> torch.Tensor:
    """Smooth ``f until[0, length-1] g``: :func:`stlc.smooth_until.smooth_until_window` on tensors."""
    work = _work_dtype(f)
    return _shared_smooth_until_window(f.to(work), g.to(work), k, length, future, xp=torch,
                                       detach=torch.Tensor.detach)


def _work_dtype(f: torch.Tensor) -> torch.dtype:
    return torch.float64 if f.dtype in (torch.float16, torch.bfloat16, torch.float32) else f.dtype
