"""Before/after speed of the public calls: this tree against an older revision, side by side in one run.

    python bench/regression.py --base edf711a            # the revision before the core redesign (issue 12)
    python bench/regression.py --base HEAD~3 --rounds 5

The old revision is exported with ``git archive`` into a temporary folder (no worktree metadata is left
behind) and each measurement runs in a fresh child process whose ``PYTHONPATH`` puts that tree -- and
its in-tree backends -- ahead of the installed packages. Children alternate base, head, base, head, ...
so that load from other processes on a shared machine falls on both sides alike; every side's samples
are pooled before the median and p95 are taken. Only calls whose signature is the same on both sides
are timed: ``Document.robustness`` (numpy, LogSumExp, torch value and gradient) and the online
monitor's ``update``. Timing is CPU time of the child (``time.process_time``), which does not count the
time a process waits for a core.
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tarfile
import tempfile

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
sys.path.insert(0, ROOT)

from bench.machine import machine_line

# The child: one case, ``repeat`` timed calls after a warm-up, a JSON list of seconds on stdout.
CHILD = r'''
import json, sys, time
import numpy as np
import stlc

case, n, repeat = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
rng = np.random.default_rng(0)
x, y = rng.standard_normal(n), rng.standard_normal(n)
RESPONSE = "always[0, 5] ((x > 0) implies eventually[0, 0.5] (y < 1))"
UNTIL = "(x > -1) until[0.1, 0.5] (y > 1)"
WINDOWS = "always[0, 1.5] (x > -3) and eventually[0, 1] ((y < 1) and (x > -1))"
G_F = "always[0, 2] ((x > 0) implies eventually[0, 0.5] (y < 1))"


def doc(formula):
    return stlc.loads(f"signal x, y\nspec s = {formula}\n")


def offline(formula, dt, **kw):
    d = doc(formula)
    return lambda: d.robustness("s", {"x": x, "y": y}, dt, check_horizon=False, **kw)


def online(formula, dt):
    d = doc(formula)

    def run():
        m = d.online("s", dt)
        for k in range(n):
            m.update(k * dt, {"x": x[k], "y": y[k]})
    return run


def torch_grad(formula):
    import torch
    d = doc(formula)
    tx = torch.from_numpy(np.tile(x, (16, 1)))
    ty = torch.from_numpy(np.tile(y, (16, 1)))

    def run():
        xs, ys = tx.clone().requires_grad_(), ty.clone().requires_grad_()
        rho = d.robustness("s", {"x": xs, "y": ys}, 1.0, check_horizon=False, backend="torch")
        rho[:, 0].sum().backward()
    return run


run = {
    "offline response": lambda: offline(RESPONSE, 0.01),
    "offline until": lambda: offline(UNTIL, 0.01),
    "offline smooth until": lambda: offline(UNTIL, 0.01, semantics=stlc.LogSumExp(10.0)),
    "online g_implies_f": lambda: online(G_F, 0.005),
    "online windows": lambda: online(WINDOWS, 0.005),
    "torch value+grad": lambda: torch_grad("always[0, 50] ((x > 0) implies eventually[0, 20] (y < 1))"),
}[case]()
run()
times = []
for _ in range(repeat):
    t0 = time.process_time()
    run()
    times.append(time.process_time() - t0)
print(json.dumps(times))
'''

# (case, N, timed calls per child, per-sample?)
CASES = [
    ("offline response", 1_000, 200, False), ("offline response", 100_000, 10, False),
    ("offline until", 1_000, 200, False), ("offline until", 100_000, 10, False),
    ("offline smooth until", 10_000, 5, False),
    ("online g_implies_f", 20_000, 3, True), ("online windows", 20_000, 3, True),
    ("torch value+grad", 1_000, 10, False),
]


def export(rev: str, into: str) -> str:
    """The files of revision ``rev`` under ``into`` (``git archive``; no worktree metadata)."""
    archive = os.path.join(into, "tree.tar")
    subprocess.run(["git", "-C", ROOT, "archive", "--format=tar", "-o", archive, rev], check=True)
    tree = os.path.join(into, "tree")
    with tarfile.open(archive) as tar:
        tar.extractall(tree, filter="data")
    return tree


def child(tree: str, case: str, n: int, repeat: int) -> list[float]:
    paths = [tree] + [os.path.join(tree, "backends", b) for b in ("torch", "casadi", "cvxpy")]
    env = dict(os.environ, PYTHONPATH=os.pathsep.join(paths), OMP_NUM_THREADS="1", OPENBLAS_NUM_THREADS="1")
    out = subprocess.run([sys.executable, "-c", CHILD, case, str(n), str(repeat)], env=env, cwd=tree,
                         capture_output=True, text=True)
    if out.returncode != 0:
        raise SystemExit(f"{case} N={n} failed in {tree}:\n{out.stderr[-2000:]}")
    return json.loads(out.stdout.strip().splitlines()[-1])


def fmt(seconds: float) -> str:
    if seconds < 1e-3:
        return f"{seconds * 1e6:.2f} µs"
    return f"{seconds * 1e3:.2f} ms" if seconds < 1 else f"{seconds:.2f} s"


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--base", required=True, help="git revision to compare against (e.g. edf711a)")
    ap.add_argument("--rounds", type=int, default=3, help="child processes per side and case (alternating)")
    args = ap.parse_args(argv)
    head = subprocess.run(["git", "-C", ROOT, "rev-parse", "--short", "HEAD"], capture_output=True,
                          text=True).stdout.strip()
    print(machine_line())
    print(f"base = {args.base}, head = this tree ({head} + working changes); CPU time; "
          f"{args.rounds} alternating child processes per side\n")
    print("| case | N | base median | base p95 | head median | head p95 | head / base |")
    print("|---|---:|---:|---:|---:|---:|---:|")
    with tempfile.TemporaryDirectory() as tmp:
        base = export(args.base, tmp)
        for case, n, repeat, per_sample in CASES:
            sides = {"base": [], "head": []}
            for _ in range(args.rounds):
                for side, tree in (("base", base), ("head", ROOT)):
                    sides[side] += child(tree, case, n, repeat)
            scale = 1.0 / n if per_sample else 1.0
            med = {s: float(np.median(v)) * scale for s, v in sides.items()}
            p95 = {s: float(np.percentile(v, 95)) * scale for s, v in sides.items()}
            unit = " (per sample)" if per_sample else ""
            print(f"| {case}{unit} | {n:.0e} | {fmt(med['base'])} | {fmt(p95['base'])} | {fmt(med['head'])} | "
                  f"{fmt(p95['head'])} | {med['head'] / med['base']:.2f} |", flush=True)
    return 0


if __name__ == "__main__":
    sys.exit(main())
