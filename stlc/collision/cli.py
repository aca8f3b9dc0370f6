"""``stlc collision data`` and ``stlc collision train``: regenerate the dataset and the shipped weights.

    stlc collision data  --n 24000 --seed 0 --workers 2 --out ~/.cache/stlc/leg_clearance_data.npz
    stlc collision train --data ~/.cache/stlc/leg_clearance_data.npz --seed 0 --out stlc/data/leg_clearance.npz
"""
from __future__ import annotations

import json
import os

__all__ = ["add_parser"]


def add_parser(sub):
    p = sub.add_parser("collision", help="learned leg self-collision model: generate data, train",
                       description="Leg self-collision model of Cassie: data from the real geometry (leg IK with "
                                   "the closed chains + mj_geomDistance), and the small MLP trained on it.")
    s = p.add_subparsers(dest="collision_command", metavar="SUBCOMMAND")
    p.set_defaults(run=lambda args: (p.print_help(), 2)[1])

    from .dataset import DEFAULT_DATA

    d = s.add_parser("data", help="sample queries and label them by IK + signed leg distance")
    d.add_argument("--n", type=int, default=24000, help="number of sampled queries (default 24000)")
    d.add_argument("--seed", type=int, default=0)
    d.add_argument("--workers", type=int, default=min(2, os.cpu_count() or 1), help="worker processes")
    d.add_argument("--near", type=float, default=0.6, help="fraction sampled near crossed feet (default 0.6)")
    d.add_argument("--out", default=DEFAULT_DATA, help=f"output .npz (default {DEFAULT_DATA})")
    d.set_defaults(run=run_data)

    t = s.add_parser("train", help="train the MLP with the asymmetric loss, report held-out metrics")
    t.add_argument("--data", default=DEFAULT_DATA, help="dataset .npz from 'stlc collision data'")
    t.add_argument("--seed", type=int, default=0)
    t.add_argument("--steps", type=int, default=2000)
    t.add_argument("--hidden", default="32,32", help="hidden layer widths (default 32,32)")
    t.add_argument("--over", type=float, default=20.0, help="weight of over-prediction in the loss (default 20)")
    t.add_argument("--out", default=None, help="weights .npz (default: the shipped stlc/data/leg_clearance.npz)")
    t.add_argument("--json", action="store_true", help="print the report as JSON")
    t.set_defaults(run=run_train)
    return p


def run_data(args) -> int:
    from .dataset import generate

    data = generate(args.n, seed=args.seed, workers=args.workers, near=args.near, out=args.out)
    r = data["reachable"]
    print(f"{args.n} queries, {int(r.sum())} reachable, {int((data['distance'][r] <= 0).sum())} in contact; "
          f"largest IK residual {float(data['residual'][r].max()):.1e} m; {float(data['seconds']):.0f} s -> {args.out}")
    return 0


def run_train(args) -> int:
    import numpy as np

    from .model import WEIGHTS_PATH, save_weights
    from .train import train

    with np.load(args.data) as f:
        data = {k: f[k] for k in f.files}
    hidden = tuple(int(h) for h in args.hidden.split(","))
    w, rep = train(data, seed=args.seed, hidden=hidden, steps=args.steps, over=args.over)
    out = args.out or WEIGHTS_PATH
    save_weights(w, out, seed=args.seed, data_seed=int(data["seed"]), n_data=len(data["x"]),
                 report=json.dumps(rep))
    if args.json:
        print(json.dumps(rep, indent=1))
    else:
        for k, v in rep.items():
            print(f"{k:32s} {v:.4g}" if isinstance(v, float) else f"{k:32s} {v}")
    print(f"weights -> {out}")
    return 0
