"""The learned leg-clearance model: one small smooth MLP, three evaluations (numpy, casadi, torch).

Input convention (identical for every evaluation; see :mod:`stlc.collision.geometry` for the frame):
a left-stance query ``x = (dx, dy, dz, px, py, pz)`` [m]

    dx, dy  swing foot - stance foot (capsule centres), horizontal, heading frame (x forward, y left)
    dz      swing foot height above the stance foot
    px, py  pelvis - stance foot, horizontal (the reduced models identify pelvis and CoM horizontally)
    pz      pelvis height above the floor

For a *right* stance mirror y: pass ``dy = -(swing_y - foot_y)`` and ``py = -(com_y - foot_y)``; the
spec-level functions (:func:`leg_clearance_numpy` & co., ``extern def leg_clearance``) do that from
the ``stance`` signal (+1 left, -1 right): dy_left = stance * (swing_y - foot_y).

Output: the predicted signed distance between the two legs' collision capsules [m] (clipped above at
the training cap, 0.15 m: beyond it the exact value is irrelevant), trained to err on the safe side.
The constraint is ``clearance(x) >= clearance_min`` (0.02 m by default, ``specs/loco/collision.stl``).

Network: ``z = (x - mean) / scale``; ``h1 = tanh(W1 z + b1)``; ``h2 = tanh(W2 h1 + b2)``;
``y = w3 . h2 + b3``. tanh is smooth, so the NLP gets exact and continuous first and second
derivatives (casadi builds the same expression from SX/MX operations, so ``ca.jacobian`` and
``ca.hessian`` work).
"""
from __future__ import annotations

import os
from typing import Mapping

import numpy as np

__all__ = ["WEIGHTS_PATH", "N_INPUTS", "load_weights", "save_weights", "clearance_numpy", "clearance_casadi",
           "clearance_torch", "leg_clearance_casadi", "leg_clearance_numpy", "leg_clearance_torch",
           "leg_clearance_inputs", "register_leg_clearance", "init_weights", "asymmetric_loss"]

N_INPUTS = 6
WEIGHTS_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "data", "leg_clearance.npz")
_KEYS = ("mean", "scale", "W1", "b1", "W2", "b2", "W3", "b3")
_cache: dict = {}


def init_weights(hidden=(32, 32), seed: int = 0, mean=None, scale=None) -> dict:
    rng = np.random.default_rng(seed)
    sizes = (N_INPUTS, *hidden, 1)
    w = {"mean": np.zeros(N_INPUTS) if mean is None else np.asarray(mean, float),
         "scale": np.ones(N_INPUTS) if scale is None else np.asarray(scale, float)}
    for i in range(3):
        w[f"W{i + 1}"] = rng.normal(0, 1 / np.sqrt(sizes[i]), (sizes[i + 1], sizes[i]))
        w[f"b{i + 1}"] = np.zeros(sizes[i + 1])
    return w


def save_weights(weights: Mapping, path: str, **meta) -> None:
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    np.savez(path, **{k: np.asarray(weights[k], float) for k in _KEYS},
             **{f"meta_{k}": np.asarray(v) for k, v in meta.items()})


def load_weights(path: str | None = None) -> dict:
    """The shipped weights (``stlc/data/leg_clearance.npz``) or those at ``path``; cached per path."""
    path = path or WEIGHTS_PATH
    if path not in _cache:
        with np.load(path) as f:
            _cache[path] = {k: np.array(f[k], dtype=float) for k in _KEYS}
            _cache[path]["meta"] = {k[5:]: f[k].item() if f[k].ndim == 0 else f[k] for k in f.files if k.startswith("meta_")}
    return _cache[path]


# ------------------------------------------------------------------ the MLP on (..., 6) inputs
def clearance_numpy(x, weights=None):
    """Predicted clearance [m] for left-stance queries ``x`` of shape (6,) or (n, 6)."""
    w = weights or load_weights()
    z = (np.asarray(x, dtype=float) - w["mean"]) / w["scale"]
    h = np.tanh(z @ w["W1"].T + w["b1"])
    h = np.tanh(h @ w["W2"].T + w["b2"])
    return h @ w["W3"][0] + w["b3"][0]


def clearance_grad_numpy(x, weights=None):
    """d clearance / d x, shape like ``x`` (the analytic gradient, for the monitor and the tests)."""
    w = weights or load_weights()
    z = (np.asarray(x, dtype=float) - w["mean"]) / w["scale"]
    h1 = np.tanh(z @ w["W1"].T + w["b1"])
    h2 = np.tanh(h1 @ w["W2"].T + w["b2"])
    g2 = (1 - h2 ** 2) * w["W3"][0]
    g1 = (g2 @ w["W2"]) * (1 - h1 ** 2)
    return (g1 @ w["W1"]) / w["scale"]


def clearance_casadi(x, weights=None):
    """casadi expression of the MLP. ``x``: a 6-vector (SX/MX/DM, column or row) -> scalar, or an
    (n, 6) matrix -> (n, 1), one query per row."""
    import casadi as ca

    w = weights or load_weights()
    if x.shape == (N_INPUTS, 1):
        z = (x - ca.DM(w["mean"])) / ca.DM(w["scale"])
        h = ca.tanh(ca.mtimes(ca.DM(w["W1"]), z) + ca.DM(w["b1"]))
        h = ca.tanh(ca.mtimes(ca.DM(w["W2"]), h) + ca.DM(w["b2"]))
        return ca.mtimes(ca.DM(w["W3"]), h) + float(w["b3"][0])
    if x.shape == (1, N_INPUTS):
        return clearance_casadi(x.T, w)
    n = x.shape[0]
    z = (x - ca.repmat(ca.DM(w["mean"]).T, n, 1)) / ca.repmat(ca.DM(w["scale"]).T, n, 1)
    h = ca.tanh(ca.mtimes(z, ca.DM(w["W1"]).T) + ca.repmat(ca.DM(w["b1"]).T, n, 1))
    h = ca.tanh(ca.mtimes(h, ca.DM(w["W2"]).T) + ca.repmat(ca.DM(w["b2"]).T, n, 1))
    return ca.mtimes(h, ca.DM(w["W3"]).T) + float(w["b3"][0])


def leg_clearance_casadi(inputs, weights=None):
    """For the NLP: the clearance expression of a left-stance query ``inputs`` (a 6-vector of casadi
    SX/MX, ``(dx, dy, dz, px, py, pz)`` as in the module docstring; mirror y for a right stance).
    The constraint is ``leg_clearance_casadi(x) >= clearance_min``."""
    return clearance_casadi(inputs, weights)


def clearance_torch(x, weights=None):
    """torch evaluation (float64 when ``x`` is float64; differentiable) on (..., 6)."""
    import torch

    w = weights or load_weights()
    t = lambda a: torch.as_tensor(a, dtype=x.dtype, device=x.device)  # noqa: E731
    z = (x - t(w["mean"])) / t(w["scale"])
    h = torch.tanh(z @ t(w["W1"]).T + t(w["b1"]))
    h = torch.tanh(h @ t(w["W2"]).T + t(w["b2"]))
    return h @ t(w["W3"][0]) + t(w["b3"][0])


# ------------------------------------------------------------------ spec-level functions (world signals)
def leg_clearance_inputs(dx, dy, dz, px, py, pz, stance):
    """World-frame offsets + stance (+1 left, -1 right) -> the left-stance query (mirror y)."""
    return dx, stance * dy, dz, px, stance * py, pz


def leg_clearance_numpy(dx, dy, dz, px, py, pz, stance, weights=None):
    """``extern def leg_clearance(dx, dy, dz, px, py, pz, stance)`` for the numpy monitor: arguments are
    world-frame offsets (swing - stance foot; pelvis - stance foot; pelvis height) and the stance sign."""
    args = np.broadcast_arrays(*[np.asarray(a, float) for a in leg_clearance_inputs(dx, dy, dz, px, py, pz, stance)])
    return clearance_numpy(np.stack(args, axis=-1), weights)


def leg_clearance_casadi_signals(dx, dy, dz, px, py, pz, stance, weights=None):
    """The same for the casadi backend (each argument an (n, 1) SX/MX/DM column, or a scalar)."""
    import casadi as ca

    cols = [c if isinstance(c, (ca.SX, ca.MX, ca.DM)) else ca.DM(c)
            for c in leg_clearance_inputs(dx, dy, dz, px, py, pz, stance)]
    if any(isinstance(c, ca.MX) for c in cols):
        cols = [ca.MX(c) if isinstance(c, ca.DM) else c for c in cols]
    n = max(c.shape[0] for c in cols)
    cols = [ca.repmat(c, n, 1) if c.shape[0] == 1 else c for c in cols]
    return clearance_casadi(ca.horzcat(*cols), weights)


def leg_clearance_torch(dx, dy, dz, px, py, pz, stance, weights=None):
    import torch

    args = torch.broadcast_tensors(*leg_clearance_inputs(dx, dy, dz, px, py, pz, stance))
    return clearance_torch(torch.stack(args, dim=-1), weights)


def register_leg_clearance(doc, weights=None) -> None:
    """Register ``leg_clearance`` on a loaded Document for the numpy, casadi and torch backends."""
    doc.register("leg_clearance", lambda *a: leg_clearance_numpy(*a, weights=weights), backend="numpy")
    doc.register("leg_clearance", lambda *a: leg_clearance_casadi_signals(*a, weights=weights), backend="casadi")
    doc.register("leg_clearance", lambda *a: leg_clearance_torch(*a, weights=weights), backend="torch")


# ------------------------------------------------------------------ training loss
def asymmetric_loss(pred, target, over: float = 20.0, under: float = 1.0):
    """Weighted squared error: over-predicting the clearance (pred > target: unsafe) costs ``over``
    times the square, under-predicting (conservative) ``under`` times. torch tensors or numpy arrays."""
    e = pred - target
    pos = e * (e > 0)
    neg = e * (e <= 0)
    return (over * pos ** 2 + under * neg ** 2).mean()
