"""The torch backend: the one lowering of :mod:`stlc.lowering` over :class:`stlc_torch.ops.TorchOps`.

torch is imported only when a robustness is asked for, so ``stlc backends`` can list this backend (and
say that torch is missing) without importing it.
"""

from __future__ import annotations

import functools
from typing import Any, Mapping, Optional, Sequence

from stlc.diagnostics import Diagnostic, TraceError


class TorchBackend:
    """Robustness of a spec as a differentiable torch tensor.

    ``robustness(doc, name, signals, dt, semantics=, params=, **options)``:

    * ``signals`` maps each signal to a tensor with time on the last axis, ``(time,)`` or
      ``(batch, time)`` (any leading batch shape; the shapes broadcast), or is one tensor
      ``(..., time, n_signals)`` whose last axis follows ``signal_order`` (default: the file's signal
      declarations). The result is a tensor of the broadcast batch shape by ``time``, in the inputs'
      dtype (integer inputs become torch's default float) and on their device: the robustness at every
      sample, differentiable wherever the robustness is.
    * ``signals`` of numpy arrays or lists (as ``stlc check --backend torch`` passes) are validated as
      the numpy monitor validates them and evaluated in float64 on the CPU; the result is then a float64
      numpy array.
    * ``params`` may hold tensors (e.g. learnable thresholds, a ``(batch, 1)`` tensor per trace); they
      are used in terms, as for every backend. Interval bounds use the document's values.
    * Externs are the callables registered with ``doc.register(name, fn, backend="torch")``.

    Options: ``check_horizon`` (default ``True``: a trace shorter than the spec's finite horizon is
    E403, as in the numpy monitor), ``signal_order``, ``dtype`` and ``device`` (override those of the
    inputs).
    """

    name = "torch"
    description = "batched, differentiable robustness on torch tensors (CPU or GPU, float32/float64)"
    requires = ("torch",)
    semantics = ("standard", "logsumexp")
    encodings = ("differentiable",)
    unsupported: Mapping[str, str] = {}

    def robustness(self, doc, name: str, signals, dt: float, *, semantics=None, params=None,
                   check_horizon: bool = True, signal_order: Optional[Sequence[str]] = None,
                   dtype=None, device=None) -> Any:
        import numpy as np
        import torch

        from stlc.semantics import Standard

        from stlc.lowering import Lowering

        from .ops import TorchOps

        semantics = semantics if semantics is not None else Standard()
        compiled = doc.compiled(name, dt)   # built once: a training loop calls this thousands of times
        formula, info = compiled.formula, doc.info(name)

        if isinstance(signals, torch.Tensor):
            signals = _split_stacked(signals, list(signal_order or doc.signals))
        numpy_in = not any(isinstance(v, torch.Tensor) for v in signals.values())
        if numpy_in:
            checked = doc.check_signals(name, signals, dt, check_horizon)
            n = checked.n
            dtype = dtype or torch.float64
            tensors = {s: torch.as_tensor(checked[s], dtype=dtype, device=device) for s in info.signals}
        else:
            tensors, n, dtype, device = _check_tensors(doc, name, info, signals, dt,
                                                       check_horizon, dtype, device)

        ops = TorchOps(n, dtype, device)
        env = {k: ops.tensor(v) if isinstance(v, torch.Tensor) else v for k, v in doc.param_env(params).items()}
        functions = doc.extern_functions(name, "torch")
        rho = ops.broadcast(Lowering(ops, semantics, tensors, env, functions)(formula))

        batch = torch.broadcast_shapes(*(t.shape[:-1] for t in tensors.values())) if tensors else ()
        batch = torch.broadcast_shapes(batch, rho.shape[:-1])
        if rho.shape != (*batch, n):
            rho = rho.expand(*batch, n)
        if not rho.is_contiguous() or rho.data_ptr() in {t.data_ptr() for t in tensors.values()}:
            rho = rho.clone()  # never hand back a view of (or aliasing) the caller's signals
        if numpy_in:
            out = rho.detach().to("cpu", torch.float64).numpy()
            bad = np.flatnonzero(np.isnan(out))
            if bad.size:  # on the CPU cross-check path a host sync is free: never return a silent NaN
                from stlc import Diagnostic, TraceError

                raise TraceError([Diagnostic("E404", f"the robustness is undefined (NaN) at sample {int(bad[0])}",
                                             doc.scope.specs[name].span,
                                             "a term is undefined there (sqrt of a negative, 0/0); "
                                             "stlc check --backend numpy names it")], doc.sources)
            return out
        return rho


def _split_stacked(stacked, order: list[str]) -> dict:
    if stacked.ndim < 2 or stacked.shape[-1] != len(order):
        raise TraceError([Diagnostic(
            "E411", f"a stacked signal tensor must be (..., time, {len(order)}) for the signals "
                    f"{', '.join(order)}; got shape {tuple(stacked.shape)}",
            help="pass a dict of tensors, or signal_order=[...] naming the last axis")])
    return {s: stacked[..., i] for i, s in enumerate(order)}


def _check_tensors(doc, name, info, signals, dt, check_horizon, dtype, device):
    """Validate tensor signals through the shared :meth:`stlc.Document.signal_table` (without
    looking at their values, which would cost a device sync)."""
    import torch

    from stlc.document import SignalProblem

    def read(t):
        if not isinstance(t, torch.Tensor):
            t = torch.as_tensor(t)
        if t.ndim == 0:
            raise SignalProblem("E411", "must have a time axis (the last one), got a scalar")
        if t.is_complex():
            raise SignalProblem("E411", "is complex")
        return t, t.shape[-1]

    def length_of(v):
        return int(v.shape[-1]) if isinstance(v, torch.Tensor) and v.ndim > 0 else None

    given, n = doc.signal_table(name, signals, read, dt, check_horizon, length_of=length_of)
    devices = {t.device for t in given.values()}
    if len(devices) > 1 and device is None:
        raise TraceError([Diagnostic("E411", f"signals are on different devices: "
                                             f"{', '.join(sorted(map(str, devices)))}",
                                     help="move them to one device, or pass device=...")])
    others = [v for v in signals.values() if isinstance(v, torch.Tensor) and v.ndim > 0]
    if given:
        device = device or devices.pop()
        if dtype is None:
            dtype = functools.reduce(torch.promote_types, (t.dtype for t in given.values()))
            if not dtype.is_floating_point:
                dtype = torch.get_default_dtype()
    else:
        device = device or (others[0].device if others else None)
        dtype = dtype or (others[0].dtype if others and others[0].dtype.is_floating_point
                          else torch.get_default_dtype())
    tensors = {s: t.to(device=device, dtype=dtype) for s, t in given.items()}
    return tensors, n, dtype, device
