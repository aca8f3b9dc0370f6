"""The torch backend: the one lowering of :mod:`stlc.lowering` over :class:`stlc_torch.ops.TorchOps`.

torch is imported only when a robustness is asked for, so ``stlc backends`` can list this backend (and
say that torch is missing) without importing it.
"""

from __future__ import annotations

import functools
from typing import Any, Mapping, Optional

from stlc.backend import LoweringBackend
from stlc.diagnostics import Diagnostic, TraceError
from stlc.document import SignalProblem


class TorchBackend(LoweringBackend):
    """Robustness of a spec as a differentiable torch tensor (through :func:`stlc.backend.robustness`,
    or ``doc.robustness(..., backend="torch")``).

    * ``signals`` maps each signal to a tensor with time on the last axis, ``(time,)`` or
      ``(batch, time)`` (any leading batch shape; the shapes broadcast), or is one tensor
      ``(..., time, n_signals)`` whose last axis follows ``signal_order`` (default: the file's signal
      declarations). The result is a tensor of the broadcast batch shape by ``time``, in the inputs'
      dtype (integer inputs become torch's default float) and on their device (for a spec that reads
      no signal, those of the first tensor given): the robustness at every sample, differentiable
      wherever the robustness is.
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

    def prepare(self, doc, signals, options: dict) -> Mapping[str, Any]:
        import torch

        order = options.pop("signal_order", None)
        if isinstance(signals, torch.Tensor):
            return _split_stacked(signals, list(order or doc.signals))
        return doc.signal_mapping(signals)

    def numbers(self, value):
        import torch

        return None if isinstance(value, torch.Tensor) else value

    def read_signal(self, t) -> tuple[Any, int]:
        import torch

        if not isinstance(t, torch.Tensor):
            t = torch.as_tensor(t)
        if t.ndim == 0:
            raise SignalProblem("E411", "must have a time axis (the last one), got a scalar")
        if t.is_complex():
            raise SignalProblem("E411", "is complex")
        return t, t.shape[-1]

    def signal_length(self, value) -> Optional[int]:
        import torch

        return int(value.shape[-1]) if isinstance(value, torch.Tensor) and value.ndim > 0 else None

    def lower(self, compiled, signals, semantics, params, functions, *, dtype=None, device=None) -> Any:
        import torch

        from stlc.lowering import Lowering

        from .ops import TorchOps

        n = signals.n
        if signals.numeric:
            dtype = dtype or torch.float64
            tensors = {s: torch.as_tensor(a, dtype=dtype, device=device) for s, a in signals.items()}
        else:
            tensors, dtype, device = _on_one_device(signals.arrays, signals.given, dtype, device)

        ops = TorchOps(n, dtype, device)
        env = {k: ops.tensor(v) if isinstance(v, torch.Tensor) else v for k, v in params.items()}
        rho = ops.broadcast(Lowering(ops, semantics, tensors, env, functions)(compiled.formula))

        batch = torch.broadcast_shapes(*(t.shape[:-1] for t in tensors.values())) if tensors else ()
        batch = torch.broadcast_shapes(batch, rho.shape[:-1])
        if rho.shape != (*batch, n):
            rho = rho.expand(*batch, n)
        if not rho.is_contiguous() or rho.data_ptr() in {t.data_ptr() for t in tensors.values()}:
            rho = rho.clone()  # never hand back a view of (or aliasing) the caller's signals
        if signals.numeric:   # numpy in, numpy out (stlc.backend.robustness refuses a NaN in it)
            return rho.detach().to("cpu", torch.float64).numpy()
        return rho


def _split_stacked(stacked, order: list[str]) -> dict:
    if stacked.ndim < 2 or stacked.shape[-1] != len(order):
        raise TraceError([Diagnostic(
            "E411", f"a stacked signal tensor must be (..., time, {len(order)}) for the signals "
                    f"{', '.join(order)}; got shape {tuple(stacked.shape)}",
            help="pass a dict of tensors, or signal_order=[...] naming the last axis")])
    return {s: stacked[..., i] for i, s in enumerate(order)}


def _on_one_device(given: Mapping[str, Any], others: Mapping[str, Any], dtype, device):
    """The validated tensors on one device in one dtype (without looking at their values, which would
    cost a device sync): ``device``/``dtype`` if given, else the tensors' own (floating, promoted), or
    for a spec that reads none, those of the first tensor among ``others``."""
    import torch

    devices = {t.device for t in given.values()}
    if len(devices) > 1 and device is None:
        raise TraceError([Diagnostic("E411", f"signals are on different devices: "
                                             f"{', '.join(sorted(map(str, devices)))}",
                                     help="move them to one device, or pass device=...")])
    if given:
        device = device or devices.pop()
        if dtype is None:
            dtype = functools.reduce(torch.promote_types, (t.dtype for t in given.values()))
            if not dtype.is_floating_point:
                dtype = torch.get_default_dtype()
    else:
        like = [v for v in others.values() if isinstance(v, torch.Tensor) and v.ndim > 0]
        device = device or (like[0].device if like else None)
        dtype = dtype or (like[0].dtype if like and like[0].dtype.is_floating_point else None)
    dtype = dtype or torch.get_default_dtype()
    return {s: t.to(device=device, dtype=dtype) for s, t in given.items()}, dtype, device
