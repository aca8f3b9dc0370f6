"""Training and evaluation of the leg-clearance MLP (:mod:`stlc.collision.model`).

* Data: the reachable queries of a :func:`stlc.collision.dataset.generate` file, split by a seeded
  permutation into train (70 %), calibration (15 %) and held-out test (15 %).
* Target: the signed leg distance clipped above at ``cap`` (0.15 m: far from contact only "clear"
  matters, and the clip lets the small net spend its capacity near the boundary).
* Loss: :func:`stlc.collision.model.asymmetric_loss`: over-predicting (unsafe) costs ``over`` = 20 times
  more than under-predicting; full-batch Adam in float64.
* Calibration: the output bias is then lowered by the smallest amount that makes every in-contact
  (distance <= 0) calibration sample predict below ``-calib_gap`` = -6 mm (a conformal-style safety offset on
  data not used for fitting); the test split is never looked at until the report.
"""
from __future__ import annotations

import time

import numpy as np

from .model import asymmetric_loss, init_weights

__all__ = ["split", "train", "evaluate", "ellipse_clear"]

KEEPOUT_A, KEEPOUT_B = 0.14, 0.12   # stlc.loco.mpc.MpcConfig.keepout_a / keepout_b


def ellipse_clear(x, a: float = KEEPOUT_A, b: float = KEEPOUT_B):
    """The MPC's analytic stand-in (``stlc/loco/nlp.py``, ``allow_cross``): the swing foot must stay
    outside the ellipse (s_x / a)^2 + (q / b)^2 >= 1 around the stance foot, with s_x = dx and
    q = -side * s_y the lateral offset on the swing leg's own side (= -dy in the left-stance frame).
    Returns the constraint value minus 1 (>= 0: allowed); it ignores dz and the pelvis."""
    x = np.asarray(x, dtype=float)
    return (x[..., 0] / a) ** 2 + (-x[..., 1] / b) ** 2 - 1.0


def split(data: dict, seed: int = 0):
    x = data["x"][data["reachable"]]
    d = data["distance"][data["reachable"]]
    p = np.random.default_rng(seed).permutation(len(x))
    n1, n2 = int(0.7 * len(x)), int(0.85 * len(x))
    return (x[p[:n1]], d[p[:n1]]), (x[p[n1:n2]], d[p[n1:n2]]), (x[p[n2:]], d[p[n2:]])


def train(data: dict, seed: int = 0, hidden=(32, 32), steps: int = 2000, lr: float = 3e-3, over: float = 20.0,
          cap: float = 0.15, calib_gap: float = 0.006, progress: bool = True):
    """Fit the MLP; returns (weights, report dict)."""
    import torch
    from tqdm import tqdm

    torch.manual_seed(seed)
    torch.set_num_threads(1)   # small net: threads only contend (and the machine may be shared)
    (xt, dt), (xc, dc), (xs, ds) = split(data, seed)
    w0 = init_weights(hidden, seed, mean=xt.mean(0), scale=xt.std(0))
    params = {k: torch.tensor(v, dtype=torch.float64, requires_grad=k not in ("mean", "scale")) for k, v in w0.items()}
    opt = torch.optim.Adam([p for p in params.values() if p.requires_grad], lr=lr)
    sched = torch.optim.lr_scheduler.CosineAnnealingLR(opt, steps)
    X = torch.tensor(xt, dtype=torch.float64)
    Y = torch.tensor(np.minimum(dt, cap), dtype=torch.float64)
    from .model import clearance_torch

    t0 = time.perf_counter()
    bar = tqdm(range(steps), desc="train", disable=not progress)
    for _ in bar:
        opt.zero_grad()
        loss = asymmetric_loss(clearance_torch(X, params), Y, over=over)
        loss.backward()
        opt.step()
        sched.step()
        bar.set_postfix(loss=f"{loss.item():.2e}", refresh=False)
    w = {k: v.detach().numpy().copy() for k, v in params.items()}
    from .model import clearance_numpy

    pc = clearance_numpy(xc, w)
    contact = dc <= 0
    shift = max(0.0, float(pc[contact].max()) + calib_gap) if contact.any() else 0.0
    w["b3"] = w["b3"] - shift
    report = {"train_seconds": time.perf_counter() - t0, "final_loss": float(loss.item()), "calib_shift": shift,
              "n_train": len(xt), "n_calib": len(xc), "n_test": len(xs), "hidden": list(hidden), "over": over,
              "cap": cap}
    report.update(evaluate(w, xs, ds))
    return w, report


def evaluate(w, x, d, margins=(0.0, 0.02)) -> dict:
    """Held-out metrics of the MLP and of the ellipse stand-in."""
    from .model import clearance_grad_numpy, clearance_numpy

    p = clearance_numpy(x, w)
    contact, free = d <= 0, d > 0
    out = {"n": int(len(x)), "n_contact": int(contact.sum()), "n_free": int(free.sum())}
    for m in margins:
        ok = p >= m
        out[f"mlp_false_safe@{m}"] = float((ok & contact).sum() / max(contact.sum(), 1))   # P(allowed | contact)
        out[f"mlp_false_safe_all@{m}"] = float((ok & contact).mean())                       # of all samples
        out[f"mlp_forbidden_free@{m}"] = float((~ok & free).sum() / max(free.sum(), 1))      # P(forbidden | free)
        out[f"mlp_forbidden_clear@{m}"] = float((~ok & (d > m)).sum() / max((d > m).sum(), 1))
    e = ellipse_clear(x) >= 0
    out["ellipse_false_safe"] = float((e & contact).sum() / max(contact.sum(), 1))
    out["ellipse_false_safe_all"] = float((e & contact).mean())
    out["ellipse_forbidden_free"] = float((~e & free).sum() / max(free.sum(), 1))
    near = np.abs(d) < 0.05
    out["mae_near_boundary"] = float(np.abs(p[near] - d[near]).mean()) if near.any() else float("nan")
    g = clearance_grad_numpy(x[near], w)[:, :2] if near.any() else np.zeros((1, 2))
    out["lipschitz_xy_near_boundary"] = float(np.linalg.norm(g, axis=1).max())
    return out
