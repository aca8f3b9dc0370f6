"""Synthesis with the cvxpy backend: a 2-D double integrator reaches a goal around a box obstacle.

The mission is an STL spec (below, compiled by stlc): stay inside the 10 m x 10 m workspace, never
enter the box obstacle (a disjunction of four half-planes, so the problem is mixed-integer), and reach
the goal, staying there for 2 s. The MILP maximises the robustness (minus a small L1 control effort),
solved with HiGHS through cvxpy; the optimal trajectory is then re-checked with the numpy monitor.

Run: python examples/double_integrator.py [--plot double_integrator.png]
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

import stlc

SPEC = """
signal px, py

param horizon = 12        # s
param hold = 2            # s in the goal

def in_box(a, lo, hi) = a >= lo and a <= hi
def in_workspace = in_box(px, 0, 10) and in_box(py, 0, 10)
def clear_of_obstacle = px <= 3 or px >= 6 or py <= 3 or py >= 6
def in_goal = in_box(px, 7, 9) and in_box(py, 7, 9)

spec mission = always[0, horizon] (in_workspace and clear_of_obstacle)
               and eventually[0, horizon - hold] (always[0, hold] in_goal)
"""

DT = 0.5
START = (1.0, 1.0)
A_MAX = 1.0      # m/s^2, each axis
V_MAX = 2.0      # m/s, each axis
EFFORT = 0.0     # weight of an L1 control effort (0: robustness only; > 0 makes HiGHS prove much more)


@dataclass
class Result:
    t: np.ndarray
    px: np.ndarray
    py: np.ndarray
    rho_solver: float
    rho_monitor: float
    stats: object
    solve_s: float


def solve(dt: float = DT, horizon: float = 12.0, verbose: bool = False) -> Result:
    import cvxpy as cp

    doc = stlc.loads(SPEC, "double_integrator.stl", params={"horizon": horizon})
    n = int(round(doc.horizon("mission", dt))) + 1
    # Positions are the STL signals; their box bounds (a Variable's own bounds) make big-M tight.
    px = cp.Variable(n, bounds=[-1.0, 11.0], name="px")
    py = cp.Variable(n, bounds=[-1.0, 11.0], name="py")
    vx, vy = cp.Variable(n, name="vx"), cp.Variable(n, name="vy")
    ax, ay = cp.Variable(n - 1, name="ax"), cp.Variable(n - 1, name="ay")
    dynamics = [px[0] == START[0], py[0] == START[1], vx[0] == 0, vy[0] == 0]
    for p, v, a in ((px, vx, ax), (py, vy, ay)):
        dynamics += [p[1:] == p[:-1] + dt * v[:-1] + 0.5 * dt ** 2 * a,
                     v[1:] == v[:-1] + dt * a,
                     cp.abs(a) <= A_MAX, cp.abs(v) <= V_MAX]
    enc = doc.robustness("mission", {"px": px, "py": py}, dt, backend="cvxpy", encoding="milp")
    problem = enc.problem(objective=-EFFORT * (cp.sum(cp.abs(ax)) + cp.sum(cp.abs(ay))),
                          constraints=dynamics)
    start = time.perf_counter()
    problem.solve(solver=cp.HIGHS, verbose=verbose, mip_rel_gap=0.0, mip_abs_gap=1e-9,
                  mip_feasibility_tolerance=1e-9, primal_feasibility_tolerance=1e-9)
    solve_s = time.perf_counter() - start
    if problem.status != "optimal":
        raise RuntimeError(f"HiGHS: {problem.status}")
    traj = {"px": np.asarray(px.value), "py": np.asarray(py.value)}
    rho_monitor = float(doc.robustness("mission", traj, dt)[0])
    return Result(np.arange(n) * dt, traj["px"], traj["py"], float(enc.rho.value), rho_monitor, enc.stats,
                  solve_s)


def plot(result: Result, path: str) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Rectangle

    fig, ax = plt.subplots(figsize=(5, 5))
    ax.add_patch(Rectangle((3, 3), 3, 3, color="tab:red", alpha=0.4, label="obstacle"))
    ax.add_patch(Rectangle((7, 7), 2, 2, color="tab:green", alpha=0.4, label="goal"))
    ax.plot(result.px, result.py, "o-", ms=3, color="tab:blue", label="optimal trajectory")
    ax.set(xlim=(0, 10), ylim=(0, 10), aspect="equal", xlabel="x [m]", ylabel="y [m]",
           title=f"robustness {result.rho_monitor:.4f}")
    ax.legend(loc="lower right")
    fig.savefig(path, dpi=120, bbox_inches="tight")
    plt.close(fig)
    return path


def main(argv=None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--plot", default="double_integrator.png", help="where to save the PNG")
    parser.add_argument("--verbose", action="store_true")
    args = parser.parse_args(argv)
    r = solve(verbose=args.verbose)
    print(f"encoding: {r.stats.variables} variables ({r.stats.binaries} binary), {r.stats.constraints} rows; "
          f"built in {r.stats.build_s:.3f} s, solved in {r.solve_s:.3f} s")
    print(f"robustness: solver {r.rho_solver:.9f}, numpy monitor {r.rho_monitor:.9f}")
    assert abs(r.rho_solver - r.rho_monitor) <= 1e-6, "the monitor disagrees with the MILP"
    print(f"plot: {plot(r, args.plot)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
