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
Variants side by side: the leg self-collision constraint as the learned clearance (``collision="mlp"``,
issue 13: IPOPT with the structured exact derivatives of stlc.collision.swing; FATROP takes no user
derivatives; a quiet tick's solve capped at ``mlp_max_iter`` iterations, "capped" counts the ticks
that used the capped, feasible iterate), the same without the cap ("uncapped"; with ``--all`` also
with 4 checked points per knot interval instead of 3), the same with the clearance rows' curvature
left out of the Hessian ("gauss-newton", ``MpcConfig.clearance_hessian``), casadi's SQP method first
("sqp+ipopt", ``MpcConfig.mlp_solver``: then the capped IPOPT solve, then IPOPT; not the default, see
stlc.loco.nlp_solvers), and as the ellipse stand-in (FATROP, IPOPT as backup), all compiled to C, in
the same run and on the same pushed walk; optionally the ellipse with IPOPT only (the same solver as the MLP's)
and the MLP in casadi's SX virtual machine (``--all``); the ALIP baseline's per-tick cost for scale. Targets: issue 4 median <= 5 ms, p95 <= 10 ms; issue 13 (MLP) median <= 4 ms,
p95 <= 10 ms on a 2.0 GHz Xeon core.

Where the time goes (printed under each variant): the solver's own timers summed over the walk
(casadi ``t_proc_*``: objective, constraints, their Jacobian, the Hessian of the Lagrangian; the rest of
the solver calls' wall time is the solver itself: linear algebra, line search), the iterations per solve, the
time of the second ("kept touchdown") solves under a push, and for the IPOPT variants IPOPT's own floor at
the NLP's size and options (:func:`ipopt_floor`: the same solver on functions that cost next to nothing),
the part of a tick that no faster function evaluation removes.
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
from stlc.loco.mpc_config import FALLBACKS, RELAXED, count_of  # noqa: E402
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


class SolverTimer:
    """Stands in for one casadi solver of an :class:`StlMpc`: calls it and sums its timers."""

    def __init__(self, solver, sums, calls):
        self.solver, self.sums, self.calls = solver, sums, calls

    def __call__(self, **kw):
        t0 = time.perf_counter()
        try:
            return self.solver(**kw)
        finally:
            # the whole call (casadi 3.8 reports no t_proc_total with print_time off)
            self.sums["total"] = self.sums.get("total", 0.0) + time.perf_counter() - t0
            for k, v in self.solver.stats().items():
                if k.startswith("t_wall_nlp") and isinstance(v, float):
                    self.sums[k[7:]] = self.sums.get(k[7:], 0.0) + v
                elif k.startswith("n_call_") and isinstance(v, int):
                    self.calls[k[7:]] = self.calls.get(k[7:], 0) + v

    def stats(self):
        return self.solver.stats()


class Timed:
    """Sums the solvers' timers over a walk and the time of each tick's second (kept-touchdown) solve."""

    def __init__(self, ctrl):
        self.ctrl, self.kept_time, self.solves = ctrl, 0.0, 0
        self.timers = {}
        wrapped = {}   # one timer per solver object (with the MLP, "fatrop" and "ipopt" are one IPOPT)
        for name, solver in list(ctrl.solvers.items()):
            if id(solver) not in wrapped:
                self.timers[solver.name().replace("stl_mpc_", "")] = ({}, {})
                wrapped[id(solver)] = SolverTimer(solver, *self.timers[solver.name().replace("stl_mpc_", "")])
            ctrl.solvers[name] = wrapped[id(solver)]
        inner_solve, inner_nlp = ctrl.solve, ctrl._solve_nlp
        tick = {"n": 0}

        def solve_nlp(*a, **kw):
            tick["n"] += 1
            t0 = time.perf_counter()
            try:
                return inner_nlp(*a, **kw)
            finally:
                self.solves += 1
                if tick["n"] > 1:
                    self.kept_time += time.perf_counter() - t0

        def solve(state):
            tick["n"] = 0
            return inner_solve(state)

        ctrl._solve_nlp, ctrl.solve = solve_nlp, solve

    def report(self, stats):
        total = float(np.sum(stats["solve_times"])) * 1e3
        it = np.asarray(stats["iterations"])
        kept = 100 * self.kept_time * 1e3 / max(total, 1e-9)
        lines = [(f"    time: {total:.0f} ms over {stats['ticks']} ticks, {self.solves} solves, {stats.get('capped', 0)} "
                  f"capped; second (kept touchdown) solves {self.kept_time * 1e3:.0f} ms ({kept:.1f} %); "
                  f"iterations per tick median {np.median(it):.0f}, p95 {np.percentile(it, 95):.0f}, max {it.max()}")]
        for name, (sums, calls) in self.timers.items():
            if not sums:
                continue
            tot = sums.get("total", 0.0)
            fun = {k: v for k, v in sums.items() if k.startswith("nlp_")}
            desc = ", ".join(f"{k[4:]} {v * 1e3:.0f} ms ({calls.get(k, 0)} x {1e6 * v / max(calls.get(k, 1), 1):.0f} us)"
                             for k, v in sorted(fun.items(), key=lambda kv: -kv[1]) if v > 0)
            lines.append(f"    {name}: total {tot * 1e3:.0f} ms = function evaluations {sum(fun.values()) * 1e3:.0f} ms "
                         f"[{desc}] + solver itself (linear algebra, line search) {(tot - sum(fun.values())) * 1e3:.0f} ms")
        return "\n".join(lines)


_FLOORS = {}   # (nz, ng, IPOPT's options) -> the line: the variants share it, measured once


def ipopt_floor(cfg, nz: int, ng: int, repeat: int = 300) -> str:
    """What IPOPT itself costs at the MPC's size and options, whatever the functions: the same
    ``solver_options`` on an NLP of nz variables and ng constraints whose functions cost next to
    nothing (a Rosenbrock chain, linear constraints: it needs > 20 iterations, so a cap of k runs
    exactly k), timed at 0, 1 and ``cfg.mlp_max_iter`` iterations (median of ``repeat`` calls)."""
    from stlc.loco.nlp_solvers import solver_options

    key = (nz, ng, repr(sorted(solver_options("ipopt", cfg, nz, ng).items())), int(cfg.mlp_max_iter))
    if key not in _FLOORS:
        _FLOORS[key] = _measure_floor(cfg, nz, ng, repeat)
    return _FLOORS[key]


def _measure_floor(cfg, nz: int, ng: int, repeat: int) -> str:
    import casadi as ca

    from stlc.loco.nlp_solvers import solver_options

    x = ca.SX.sym("x", nz)
    f = ca.sum1(100 * (x[1:] - x[:-1] ** 2) ** 2 + (1 - x[:-1]) ** 2)
    A = np.random.default_rng(0).normal(size=(ng, nz)) / nz
    nlp = {"x": x, "f": f, "g": ca.mtimes(A, x)}
    cap = int(cfg.mlp_max_iter) or 5
    med, its = {}, {}
    for k in (0, 1, cap):
        S = ca.nlpsol("floor", "ipopt", nlp, solver_options("ipopt", cfg, nz, ng, max_iter=k))
        ts = []
        for _ in range(repeat):
            t0 = time.perf_counter()
            S(x0=np.zeros(nz), lbx=-2, ubx=2, lbg=-1, ubg=1)
            ts.append(time.perf_counter() - t0)
        med[k], its[k] = float(np.median(ts)) * 1e3, S.stats()["iter_count"]
    assert its == {k: k for k in med}, its   # each cap ran exactly its iterations
    per = (med[cap] - med[1]) / (cap - 1) if cap > 1 else med[1] - med[0]
    return (f"    IPOPT's own floor at this size (nz {nz}, ng {ng}) and these options, functions next to free: "
            f"a call {med[0]:.2f} ms + {per:.2f} ms an iteration; {cap} iterations {med[cap]:.2f} ms")


def row(name, stats, recovered):
    wall = np.asarray(stats["solve_times"]) * 1e3
    cpu = np.asarray(stats["solve_cpu_times"]) * 1e3
    n = stats["ticks"]
    relaxed = count_of(stats, RELAXED)
    conv = stats.get("solved", n) + stats.get("solved_backup", 0) + relaxed
    fb = count_of(stats, FALLBACKS)
    pushed = f"{stats.get('disturbed', 0)}/{stats.get('kept_touchdown', 0)}"
    return (f"{name:<22} {n:>5} {stats.get('solved', n):>6} {stats.get('solved_backup', 0):>6} {relaxed:>7} {fb:>8} "
            f"{pushed:>7} "
            f"{100.0 * conv / n:>6.1f}% {np.median(wall):>7.2f} {np.percentile(wall, 95):>7.2f} {wall.max():>7.2f} "
            f"{np.median(cpu):>7.2f} {np.percentile(cpu, 95):>7.2f} {'yes' if recovered else 'no':>9}")


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--ticks", type=int, default=520)
    ap.add_argument("--all", action="store_true", help="also IPOPT only and the (slow) SX virtual machine")
    ap.add_argument("--no-vm", action="store_true", help="(with --all) skip the SX virtual machine variant")
    ap.add_argument("--only", choices=("mlp", "ellipse"), default=None, help="one collision model only")
    a = ap.parse_args(argv)
    from stlc.loco.mpc import MpcConfig, StlMpc

    gait = Gait()
    doc = load_loco_spec(gait)
    variants = [("mlp, ipopt, C", dict(codegen=True, collision="mlp")),
                ("mlp, uncapped, C", dict(codegen=True, collision="mlp", mlp_max_iter=0)),
                ("mlp, gauss-newton, C", dict(codegen=True, collision="mlp", clearance_hessian="gauss-newton")),
                ("mlp, sqp+ipopt, C", dict(codegen=True, collision="mlp", mlp_solver="sqp")),
                ("ellipse, fatrop+ipopt, C", dict(codegen=True, collision="ellipse"))]
    if a.all:
        variants.append(("mlp, 4 pts, uncapped, C", dict(codegen=True, collision="mlp", mlp_max_iter=0,
                                                         collision_points=4)))
        variants.append(("ellipse, ipopt only, C", dict(codegen=True, collision="ellipse", solver="ipopt",
                                                        backup_solver=None)))
        if not a.no_vm:
            variants.append(("mlp, ipopt, SX VM", dict(codegen=False, collision="mlp")))
    if a.only:
        variants = [v for v in variants if v[1]["collision"] == a.only]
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
        timer = Timed(ctrl)
        res = walk(ctrl, gait, a.ticks)
        rec = evaluate_recovery(res, doc).success
        st = ctrl.stats
        assert st["ticks"] >= a.ticks, st["ticks"]
        print(row(name, st, rec) + f"   (build {build:.1f} s)")
        # the first tick is a cold start (no previous solution): show the rest separately
        warm = dict(st, solve_times=st["solve_times"][1:], solve_cpu_times=st["solve_cpu_times"][1:])
        print(row("  without cold tick", dict(warm, ticks=st["ticks"] - 1, solved=st["solved"] - 1), rec))
        print(timer.report(st))
        if "ipopt" in {sv.solver.name().replace("stl_mpc_", "") for sv in ctrl.solvers.values()}:
            print(ipopt_floor(ctrl.cfg, ctrl._nz, ctrl._ng))
    ctrl = TimedAlip(gait)
    res = walk(ctrl, gait, a.ticks)
    print(row("alip (baseline)", ctrl.stats, evaluate_recovery(res, doc).success))


if __name__ == "__main__":
    main()
