"""stlc-torch: the torch backend of stlc.

Robustness of STL specs as batched, differentiable torch tensors (float32/float64, CPU or GPU) under
``Standard`` and ``LogSumExp(k)``, through the one lowering of :mod:`stlc.lowering`::

    import stlc, torch
    doc = stlc.loads("signal x, y\\nspec s = always[0, 2] (x > 0 implies eventually[0, 1] (y < 1))")
    x = torch.randn(16, 100, requires_grad=True)
    rho = doc.robustness("s", {"x": x, "y": torch.zeros(16, 100)}, dt=0.1, backend="torch")  # (16, 100)
    rho[:, 0].sum().backward()

The package imports torch lazily: importing it (as ``stlc backends`` does) does not load torch.
"""

from .backend import TorchBackend

__all__ = ["TorchBackend", "TorchOps"]


def __getattr__(name):
    if name == "TorchOps":
        from .ops import TorchOps

        return TorchOps
    raise AttributeError(name)
