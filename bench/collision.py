"""Leg self-collision: time per query of the learned MLP vs the geometric check, side by side.

    python bench/collision.py            # 300 geometric queries, 2000 MLP single queries
    python bench/collision.py --n 100    # shorter

Variants (same reachable queries, one thread):
  geometric       leg IK with the closed chains (Gauss-Newton on MuJoCo Jacobians) + 49 mj_geomDistance
  distance only   the 49 mj_geomDistance calls at an already solved configuration (a lower bound for
                  any exact check that still needs a configuration)
  mlp numpy 1     clearance_numpy on one (6,) query
  mlp numpy batch clearance_numpy on a (1000, 6) batch, time per query
  mlp casadi      a casadi Function (SX) of the value (and gradient), one query per call, and
                  the same Function mapped over 1000 queries
Median and p95 of the per-query time [us], and the ratio geometric / variant. The CPU model comes from
/proc/cpuinfo. Thread CPU time is used (the machine may be shared).
"""
from __future__ import annotations

import argparse
import os
import sys
import time

import numpy as np
from machine import cpu_model

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))


def _times(fn, items, per=1):
    out = []
    for it in items:
        t = time.thread_time_ns()
        fn(it)
        out.append((time.thread_time_ns() - t) / 1e3 / per)
    return np.array(out)


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--n", type=int, default=300, help="geometric queries (default 300)")
    ap.add_argument("--single", type=int, default=2000, help="MLP single queries (default 2000)")
    ap.add_argument("--seed", type=int, default=7)
    args = ap.parse_args(argv)

    import casadi as ca

    from stlc.collision.dataset import sample_queries
    from stlc.collision.geometry import LegIK
    from stlc.collision.model import clearance_numpy, leg_clearance_casadi, load_weights

    w = load_weights()
    ik = LegIK()
    x = sample_queries(3 * args.n, seed=args.seed)
    geo = []
    xs = []
    for xi in x:
        t = time.thread_time_ns()
        dist, _ = ik.label(xi)
        dt = (time.thread_time_ns() - t) / 1e3
        if np.isfinite(dist):
            geo.append(dt); xs.append(xi)
        if len(xs) >= args.n:
            break
    geo = np.array(geo)
    xs = np.array(xs)
    dist_only = []
    for xi in xs[:100]:
        ik.solve(xi)
        t = time.thread_time_ns()
        ik.distance()
        dist_only.append((time.thread_time_ns() - t) / 1e3)
    dist_only = np.array(dist_only)

    xq = sample_queries(args.single, seed=args.seed + 1)
    for xi in xq[:50]:
        clearance_numpy(xi, w)   # warm-up
    single = _times(lambda xi: clearance_numpy(xi, w), xq)
    batch_x = sample_queries(1000, seed=args.seed + 2)
    batch = _times(lambda b: clearance_numpy(b, w), [batch_x] * 50, per=1000)
    s = ca.SX.sym("x", 6)
    e = leg_clearance_casadi(s, w)
    f = ca.Function("clearance", [s], [e, ca.gradient(e, s)])
    for xi in xq[:50]:
        f(xi)
    cas = _times(lambda xi: f(xi), xq)
    # casadi value-only as well, for the NLP's constraint evaluation
    fv = ca.Function("clearance_v", [s], [e])
    casv = _times(lambda xi: fv(xi), xq)

    fm = f.map(1000)
    xb = ca.DM(batch_x.T)
    fm(xb)
    casm = _times(lambda b: fm(b), [xb] * 50, per=1000)

    print(f"CPU: {cpu_model()}  ({os.cpu_count()} logical cores; thread CPU time, one thread)")
    print(f"{'variant':40s} {'median [us]':>12s} {'p95 [us]':>10s} {'geom/variant':>13s}")
    g_med = np.median(geo)
    rows = [("geometric (IK + 49 distances)", geo), ("  distance only (49 mj_geomDistance)", dist_only),
            ("mlp numpy, single query", single), ("mlp numpy, batch of 1000 (per q)", batch),
            ("mlp casadi Function, value", casv), ("mlp casadi Function, value+grad", cas),
            ("mlp casadi map(1000) value+grad (per q)", casm)]
    for name, t in rows:
        print(f"{name:40s} {np.median(t):12.2f} {np.percentile(t, 95):10.2f} {g_med / np.median(t):13.0f}x")
    print(f"{len(geo)} reachable geometric queries; the paper claims 1000x. A casadi Function call from Python "
          "is dominated by call overhead; inside the NLP the MLP is part of the compiled expression graph.")


if __name__ == "__main__":
    main()
