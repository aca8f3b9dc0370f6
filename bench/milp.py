"""MILP encodings side by side: stlc's memoised big-M encoding (cvxpy backend) against stlpy's.

For each spec and horizon T (samples), the same synthesis problem -- a 2-D double integrator from
(1, 1), |a| <= 1, maximise robustness -- is built and solved with HiGHS through cvxpy twice:

* ``stlc``: the spec written in stlc's language, ``backend="cvxpy", encoding="milp"``;
* ``stlpy``: the same spec built with stlpy 0.3.0's own ``STLTree`` objects (``always``, ``eventually``,
  ``until``, ``&``, ``|``) and encoded by a line-for-line port of ``GurobiMICPSolver.AddSubformulaConstraints``
  (a continuous ``z`` per sub-formula occurrence, a binary per predicate occurrence, big-M = 1000)
  emitted into cvxpy, because gurobipy is not installed here. The port drops stlpy's ``rho >= 0`` bound
  only so that both sides report the same optimum when the spec cannot be satisfied; counts are stlpy's.

Counts exclude the dynamics and the signals (the same for both): variables are the encoding's
auxiliary variables (binaries included), constraints its scalar rows. Build = encoding to cvxpy
constraints; solve = ``Problem.solve`` (cvxpy compilation + HiGHS). Times are median and p95 over
``--repeats`` runs, in milliseconds.

Run: python bench/milp.py [--horizons 10 20 30 40 50] [--repeats 3] [--count-only]
"""

from __future__ import annotations

import argparse
import statistics
import time

import numpy as np

import stlc

DT = 1.0
START = (1.0, 1.0)
A_MAX = 1.0

HEADER = """
signal px, py
param T = 10
param w = 5
def in_box(a, lo, hi) = a >= lo and a <= hi
def clear = px <= 3 or px >= 6 or py <= 3 or py >= 6
def in_goal = in_box(px, 7, 9) and in_box(py, 7, 9)
def in_workspace = in_box(px, 0, 10) and in_box(py, 0, 10)
"""

# name -> (stlc spec body, stlpy builder(T, w))
SPECS = {
    "reach_avoid": "always[0, T] (clear and in_workspace) and eventually[0, T] in_goal",
    "recurrence": "always[0, T] clear and always[0, T - w] (eventually[0, w] (px >= 5))",
    "reach_until": "always[0, T] in_workspace and (clear until[0, T] in_goal)",
}


# ---------------------------------------------------------------------------- stlpy side


def stlpy_spec(name: str, T: int, w: int):
    from stlpy.STL import LinearPredicate

    def ge(axis, c):   # y[axis] >= c
        a = np.zeros(2)
        a[axis] = 1.0
        return LinearPredicate(a, c)

    def le(axis, c):   # y[axis] <= c
        a = np.zeros(2)
        a[axis] = -1.0
        return LinearPredicate(a, -c)

    def in_box(axis, lo, hi):
        return ge(axis, lo) & le(axis, hi)

    clear = le(0, 3) | ge(0, 6) | le(1, 3) | ge(1, 6)
    in_goal = in_box(0, 7, 9) & in_box(1, 7, 9)
    workspace = in_box(0, 0, 10) & in_box(1, 0, 10)
    if name == "reach_avoid":
        return (clear & workspace).always(0, T) & in_goal.eventually(0, T)
    if name == "recurrence":
        return clear.always(0, T) & ge(0, 5).eventually(0, w).always(0, T - w)
    if name == "reach_until":
        return workspace.always(0, T) & clear.until(in_goal, 0, T)
    raise KeyError(name)


class StlpyMicpPort:
    """``stlpy.solvers.GurobiMICPSolver.AddSTLConstraints`` re-emitted as sparse rows for cvxpy.

    Columns: ``zc`` (continuous z of every sub-formula occurrence), ``zb`` (the binaries stlpy adds at
    each predicate), ``rho``. Each row: ``coef . [zc, zb, rho] + a . y_t + const <= 0`` (or ``== 0``).
    """

    def __init__(self, spec, M: float = 1000.0):
        self.M = M
        self.n_zc = 0
        self.n_zb = 0
        self.rows = []   # (zc dict, zb dict, rho coef, (a, t) or None, const, is_eq)
        z_spec = self._zc()
        self._sub(spec, z_spec, 0)
        self.rows.append(({z_spec: 1.0}, {}, 0.0, None, -1.0, True))          # z_spec == 1

    def _zc(self):
        self.n_zc += 1
        return self.n_zc - 1

    def _sub(self, formula, z, t):
        from stlpy.STL import LinearPredicate

        if isinstance(formula, LinearPredicate):
            # a.T y_t - b + (1 - z) M >= rho  ->  -a.T y_t + b - M + M z + rho <= 0
            self.rows.append(({z: self.M}, {}, 1.0, (-formula.a.ravel(), t), float(formula.b[0]) - self.M, False))
            b = self.n_zb
            self.n_zb += 1
            self.rows.append(({z: 1.0}, {b: -1.0}, 0.0, None, 0.0, True))     # z == b
            return
        if formula.combination_type == "and":
            for i, sub in enumerate(formula.subformula_list):
                z_sub = self._zc()
                self._sub(sub, z_sub, t + formula.timesteps[i])
                self.rows.append(({z: 1.0, z_sub: -1.0}, {}, 0.0, None, 0.0, False))   # z <= z_sub
        else:
            subs = []
            for i, sub in enumerate(formula.subformula_list):
                z_sub = self._zc()
                subs.append(z_sub)
                self._sub(sub, z_sub, t + formula.timesteps[i])
            coef = {z: 1.0}
            for s in subs:
                coef[s] = coef.get(s, 0.0) - 1.0
            self.rows.append((coef, {}, 0.0, None, 0.0, False))              # z <= sum z_sub

    @property
    def counts(self):
        return {"variables": self.n_zc + self.n_zb + 1, "binaries": self.n_zb, "constraints": len(self.rows)}

    def to_cvxpy(self, px, py):
        import cvxpy as cp
        import scipy.sparse as sparse

        n = px.shape[0]
        zc = cp.Variable(self.n_zc)
        zb = cp.Variable(self.n_zb, boolean=True)
        rho = cp.Variable()
        y = cp.hstack([px, py])   # y[axis * n + t]
        out = []
        for eq in (False, True):
            rows = [r for r in self.rows if r[5] == eq]
            if not rows:
                continue
            C, B, Y, R, K = ([], [], []), ([], [], []), ([], [], []), np.zeros(len(rows)), np.zeros(len(rows))
            for i, (cd, bd, rc, ay, const, _) in enumerate(rows):
                for k, v in cd.items():
                    C[0].append(i), C[1].append(k), C[2].append(v)
                for k, v in bd.items():
                    B[0].append(i), B[1].append(k), B[2].append(v)
                if ay is not None:
                    a, t = ay
                    for axis, v in enumerate(a):
                        if v:
                            Y[0].append(i), Y[1].append(axis * n + t), Y[2].append(v)
                R[i], K[i] = rc, const
            expr = K + sparse.csr_matrix((C[2], (C[0], C[1])), shape=(len(rows), self.n_zc)) @ zc + R * rho
            if B[0]:
                expr = expr + sparse.csr_matrix((B[2], (B[0], B[1])), shape=(len(rows), self.n_zb)) @ zb
            if Y[0]:
                expr = expr + sparse.csr_matrix((Y[2], (Y[0], Y[1])), shape=(len(rows), 2 * n)) @ y
            out.append(expr == 0 if eq else expr <= 0)
        return rho, out


# ---------------------------------------------------------------------------- the problem


def dynamics(n):
    import cvxpy as cp

    px, py = cp.Variable(n, bounds=[-1.0, 11.0]), cp.Variable(n, bounds=[-1.0, 11.0])
    vx, vy = cp.Variable(n), cp.Variable(n)
    ax, ay = cp.Variable(n - 1), cp.Variable(n - 1)
    cons = [px[0] == START[0], py[0] == START[1], vx[0] == 0, vy[0] == 0]
    for p, v, a in ((px, vx, ax), (py, vy, ay)):
        cons += [p[1:] == p[:-1] + DT * v[:-1] + 0.5 * DT ** 2 * a, v[1:] == v[:-1] + DT * a,
                 cp.abs(a) <= A_MAX]
    return px, py, cons


TIME_LIMIT = 60.0


def run_stlc(name, T, w, solve):
    import cvxpy as cp

    doc = stlc.loads(HEADER + f"spec {name} = {SPECS[name]}\n", f"{name}.stl", params={"T": T, "w": w})
    n = T + 1
    px, py, cons = dynamics(n)
    t0 = time.perf_counter()
    enc = doc.robustness(name, {"px": px, "py": py}, DT, backend="cvxpy", encoding="milp")
    build = time.perf_counter() - t0
    counts = {"variables": enc.stats.variables, "binaries": enc.stats.binaries,
              "constraints": enc.stats.constraints}
    if not solve:
        return counts, build, None, None
    problem = enc.problem(constraints=cons)
    t0 = time.perf_counter()
    problem.solve(solver=cp.HIGHS, time_limit=TIME_LIMIT)
    return counts, build, time.perf_counter() - t0, float(enc.rho.value) if problem.status == "optimal" else None


def run_stlpy(name, T, w, solve):
    import cvxpy as cp

    n = T + 1
    px, py, cons = dynamics(n)
    t0 = time.perf_counter()
    port = StlpyMicpPort(stlpy_spec(name, T, w))
    rho, enc_cons = port.to_cvxpy(px, py)
    build = time.perf_counter() - t0
    if not solve:
        return port.counts, build, None, None
    problem = cp.Problem(cp.Maximize(rho), [*enc_cons, *cons])
    t0 = time.perf_counter()
    problem.solve(solver=cp.HIGHS, time_limit=TIME_LIMIT)
    return port.counts, build, time.perf_counter() - t0, float(rho.value) if problem.status == "optimal" else None


def p95(xs):
    return float(np.percentile(xs, 95)) if xs else float("nan")


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description="stlc vs stlpy MILP encodings (counts, build, solve)")
    parser.add_argument("--horizons", type=int, nargs="+", default=[10, 20, 30, 40, 50])
    parser.add_argument("--specs", nargs="+", default=list(SPECS))
    parser.add_argument("--window", type=int, default=5, help="w of the recurrence spec")
    parser.add_argument("--repeats", type=int, default=3)
    parser.add_argument("--count-only", action="store_true", help="build and count, do not solve")
    parser.add_argument("--solve-limit", type=int, default=50,
                        help="solve only for T <= this (stlpy's encoding of long untils is slow)")
    parser.add_argument("--time-limit", type=float, default=60.0, help="HiGHS time limit per solve (s)")
    args = parser.parse_args(argv)
    global TIME_LIMIT
    TIME_LIMIT = args.time_limit

    print("| spec | T | encoder | variables | binaries | constraints | build ms (med / p95) "
          "| solve ms (med / p95) | robustness |")
    print("|---|---:|---|---:|---:|---:|---:|---:|---:|")
    for name in args.specs:
        for T in args.horizons:
            solve = not args.count_only and T <= args.solve_limit
            for label, fn in (("stlc", run_stlc), ("stlpy 0.3.0 rules", run_stlpy)):
                builds, solves, rho, counts = [], [], None, None
                for _ in range(max(1, args.repeats)):
                    counts, b, s, r = fn(name, T, args.window, solve)
                    builds.append(b * 1e3)
                    if s is not None:
                        solves.append(s * 1e3)
                        rho = r
                sol = f"{statistics.median(solves):.0f} / {p95(solves):.0f}" if solves else "-"
                rho_s = ("-" if not solves else "no optimum in the time limit") if rho is None else f"{rho:.4f}"
                print(f"| {name} | {T} | {label} | {counts['variables']} | {counts['binaries']} | "
                      f"{counts['constraints']} | {statistics.median(builds):.1f} / {p95(builds):.1f} | {sol} | "
                      f"{rho_s} |", flush=True)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
