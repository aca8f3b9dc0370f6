"""Labelled data for the leg-clearance model: sample reduced-order queries, label them by leg IK and the
exact distance between Cassie's collision capsules (:mod:`stlc.collision.geometry`).

Sampling (left-stance frame, metres; all draws from one seeded ``numpy`` generator, so a seed fixes
the dataset whatever the number of workers):

* **broad** (a fraction ``1 - near``): the MPC's whole foothold box, dx in [-0.6, 0.6] (step_max_x),
  dy in [-0.6, 0.25] (lateral offset q = -dy in [-0.25, 0.6]: the box [-cross_max, width_max] of
  ``stlc.loco.lipm.Gait`` plus 5 cm);
* **near** (``near``, default 0.6): crossed and nearly crossed feet, dx in [-0.35, 0.35],
  dy in [-0.3, 0.25], where the boundary distance = 0 lies (dense sampling of the boundary);

and in both: swing height dz in [0, 0.15] (the whole swing path, not only the touchdown knots: the
simulator's swing apex is 0.09 m), pelvis height pz in [0.85, 1.10], and the pelvis horizontally at
the feet's midpoint plus an offset in [-0.25, 0.25] x [-0.15, 0.15] (CoM excursions of a pushed
walk). Queries the legs cannot reach within the joint ranges are dropped (``reachable`` False).

**Swing path.** The model is a *pointwise* constraint on the swing foot's whole path, because the
data cover every intermediate swing height and horizontal position (not only footholds). The MPC's
swing foot is a single integrator with a constant velocity on each knot interval, so its path is the
straight segment between two knots; checking the constraint at the knots with a margin
``clearance_min`` >= L * h / 2 (L: the model's largest |d clearance / d (dx, dy)| near the boundary,
h: the horizontal distance between knots) covers the segment between them; the report of
``stlc collision train`` prints L. Cheaper still for coarse knots: also evaluate at the segment
midpoints (the integration's choice).
"""
from __future__ import annotations

import os
import time
from concurrent.futures import ProcessPoolExecutor

import numpy as np

__all__ = ["sample_queries", "label_queries", "generate", "DEFAULT_DATA"]

DEFAULT_DATA = os.path.join(os.path.expanduser("~"), ".cache", "stlc", "leg_clearance_data.npz")


def sample_queries(n: int, seed: int = 0, near: float = 0.6) -> np.ndarray:
    """(n, 6) left-stance queries (dx, dy, dz, px, py, pz); see the module docstring."""
    rng = np.random.default_rng(seed)
    is_near = rng.random(n) < near
    dx = np.where(is_near, rng.uniform(-0.35, 0.35, n), rng.uniform(-0.6, 0.6, n))
    dy = np.where(is_near, rng.uniform(-0.3, 0.25, n), rng.uniform(-0.6, 0.25, n))
    dz = rng.uniform(0.0, 0.15, n)
    pz = rng.uniform(0.85, 1.10, n)
    px = dx / 2 + rng.uniform(-0.25, 0.25, n)
    py = dy / 2 + rng.uniform(-0.15, 0.15, n)
    return np.stack([dx, dy, dz, px, py, pz], axis=1)


_IK = None


def _init_worker():
    global _IK
    from .geometry import LegIK

    _IK = LegIK()


def _label_chunk(x):
    out = np.full(len(x), np.nan)
    res = np.full(len(x), np.nan)
    for i, xi in enumerate(x):
        out[i], res[i] = _IK.label(xi)
    return out, res


def label_queries(x: np.ndarray, workers: int = 2, chunk: int = 200, progress: bool = True):
    """Label queries in a process pool: (distance [m] or nan when unreachable, IK residual [m])."""
    from tqdm import tqdm

    chunks = [x[i:i + chunk] for i in range(0, len(x), chunk)]
    dist, res = [], []
    bar = tqdm(total=len(x), desc="IK + distance", unit="q", disable=not progress)
    if workers <= 1:
        _init_worker()
        results = map(_label_chunk, chunks)
        for d, r in results:
            dist.append(d); res.append(r); bar.update(len(d))
    else:
        with ProcessPoolExecutor(max_workers=workers, initializer=_init_worker) as pool:
            for d, r in pool.map(_label_chunk, chunks):
                dist.append(d); res.append(r); bar.update(len(d))
    bar.close()
    return np.concatenate(dist), np.concatenate(res)


def generate(n: int, seed: int = 0, workers: int = 2, near: float = 0.6, out: str | None = DEFAULT_DATA,
             progress: bool = True) -> dict:
    """Sample, label, and (when ``out``) save ``x``, ``distance``, ``residual``, ``reachable``."""
    t0 = time.perf_counter()
    x = sample_queries(n, seed, near)
    dist, res = label_queries(x, workers=workers, progress=progress)
    data = {"x": x, "distance": dist, "residual": res, "reachable": np.isfinite(dist),
            "seed": np.asarray(seed), "near": np.asarray(near), "seconds": np.asarray(time.perf_counter() - t0)}
    if out:
        os.makedirs(os.path.dirname(os.path.abspath(out)), exist_ok=True)
        np.savez_compressed(out, **data)
    return data
