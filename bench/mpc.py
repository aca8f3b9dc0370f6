"""STL-MPC solve times over a pushed walk: median, p95, max and the convergence rate.

    python bench/mpc.py              # >= 500 ticks per variant (a 12 s walk with an inward push)
    python bench/mpc.py --ticks 200  # shorter

Every controller call is one tick; a tick's time covers everything the controller does to answer
(the robustness-constrained solve and, when it fails, the relaxed re-solve). "converged" counts ticks
answered by a converged solve (hard rho >= 0 or relaxed); the rest used a fall-back (the shifted
previous plan or the ALIP step) and are still answered: no NaN command ever leaves the controller.
Wall and CPU (thread) times are both reported: on a shared machine the CPU time is the stable one.
"pushed" is ticks that saw a push / ticks whose plan kept the touchdown (a second solve: the tick's
time includes both; see "Pushes" in stlc/loco/mpc.py).
Variants side by side: the NLP compiled to C (default) and in casadi's SX virtual machine, and the
ALIP baseline's per-tick cost for scale. Target (issue 4): median <= 5 ms, p95 <= 10 ms.
"""

from __future__ import annotations

import argparse
import math
import os
import platform
import sys
import time

import numpy as np
from machine import machine_line

sys.path.insert(0, os.path.join(os.path.dirname(__file__), ".."))

from stlc.loco.alip import AlipFootPlacement  # noqa: E402
from stlc.loco.lipm import Gait  # noqa: E402
from stlc.loco.reduced_sim import Push, evaluate_recovery, load_loco_spec, simulate  # noqa: E402


def walk(ctrl, gait, ticks):
    """A pushed walk long enough for ``ticks`` controller calls (50 Hz plus touchdowns)."""
    steps = int(math.ceil(ticks * 0.02 / gait.T)) + 2
    push = Push(150.0, 90.0, 0.25, 0.1)   # inward lateral: the hardest case for the baseline
    return simulate(ctrl, gait, push, steps_after_push=steps, max_time=ticks * 0.02 + 3.0)


class TimedAlip(AlipFootPlacement):
    def __call__(self, state):
        t0, c0 = time.perf_counter(), time.thread_time()
        out = super().__call__(state)
        self.stats.setdefault("solve_times", []).append(time.perf_counter() - t0)
        self.stats.setdefault("solve_cpu_times", []).append(time.thread_time() - c0)
        return out

    def reset(self):
        self.stats = {"ticks": 0}


def row(name, stats, recovered):
    wall = np.asarray(stats["solve_times"]) * 1e3
    cpu = np.asarray(stats["solve_cpu_times"]) * 1e3
    n = stats["ticks"]
    conv = stats.get("solved", n) + stats.get("solved_backup", 0) + stats.get("relaxed", 0)
    fb = stats.get("fallback_shift", 0) + stats.get("fallback_alip", 0)
    pushed = f"{stats.get('disturbed', 0)}/{stats.get('kept_touchdown', 0)}"
    return (f"{name:<22} {n:>5} {stats.get('solved', n):>6} {stats.get('solved_backup', 0):>6} {stats.get('relaxed', 0):>7} {fb:>8} "
            f"{pushed:>7} "
            f"{100.0 * conv / n:>6.1f}% {np.median(wall):>7.2f} {np.percentile(wall, 95):>7.2f} {wall.max():>7.2f} "
            f"{np.median(cpu):>7.2f} {np.percentile(cpu, 95):>7.2f} {'yes' if recovered else 'no':>9}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=520)
    ap.add_argument("--no-vm", action="store_true", help="skip the (slow) SX virtual machine variant")
    a = ap.parse_args(argv)
    from stlc.loco.mpc import MpcConfig, StlMpc

    gait = Gait()
    doc = load_loco_spec(gait)
    variants = [("fatrop+ipopt, C", dict(codegen=True)),
                ("ipopt only, C", dict(codegen=True, solver="ipopt", backup_solver=None))]
    if not a.no_vm:
        variants.append(("fatrop+ipopt, SX VM", dict(codegen=False)))
    print(f"# {machine_line()}, python {platform.python_version()}; "
          f"load average {os.getloadavg()[0]:.2f}")
    hdr = (f"{'controller':<22} {'ticks':>5} {'solved':>6} {'backup':>6} {'relaxed':>7} {'fallback':>8} {'pushed':>7} {'conv':>7} "
           f"{'med ms':>7} {'p95 ms':>7} {'max ms':>7} {'cpu med':>7} {'cpu p95':>7} {'recovered':>9}")
    print(hdr)
    print("-" * len(hdr))
    for name, kw in variants:
        t0 = time.perf_counter()
        ctrl = StlMpc(gait, MpcConfig(**kw), doc=doc)
        build = time.perf_counter() - t0
        res = walk(ctrl, gait, a.ticks)
        rec = evaluate_recovery(res, doc).success
        st = ctrl.stats
        assert st["ticks"] >= a.ticks, st["ticks"]
        print(row(name, st, rec) + f"   (build {build:.1f} s)")
        # the first tick is a cold start (no previous solution): show the rest separately
        warm = dict(st, solve_times=st["solve_times"][1:], solve_cpu_times=st["solve_cpu_times"][1:])
        print(row("  without cold tick", dict(warm, ticks=st["ticks"] - 1, solved=st["solved"] - 1), rec))
    ctrl = TimedAlip(gait)
    res = walk(ctrl, gait, a.ticks)
    print(row("alip (baseline)", ctrl.stats, evaluate_recovery(res, doc).success))


if __name__ == "__main__":
    main()
