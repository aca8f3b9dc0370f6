"""The STL-MPC (Gu et al.) controller: ``StlMpc(gait, MpcConfig())(state) -> FootCommand``.

Three walking steps of the enhanced LIPM, step durations as decision variables, cost = control
effort - robustness of ``phi_loco``, constraint ``rho >= 0``: the NLP (variables, parameters, knots,
spec samples, constraints, cost, solvers) is built once by :func:`stlc.loco.nlp.build_nlp` and
described there; this module holds its configuration and what happens at each tick (the NaN
evaluations IPOPT backtracks from are counted in ``stats["nan_evals"]``, see there).

Touchdown commitment (``commit_window``, 0.05 s): once the previous tick's plan lands the swing foot
within ``commit_window``, the new plan may keep or advance that touchdown but not postpone it
(ubx of T_1 = the previous plan's remaining time). A swing leg in its last tens of milliseconds is
committed anyway, and without it a push overlapping the nominal touchdown made every tick re-plan a
slightly later touchdown that slid past the end of the push.

Pushes (``disturbance_accel``, ``push_persist``): the model is exact for the reduced plant and close for
Cassie, so the CoM velocity observed at a tick against the one predicted from the previous tick reveals
an external acceleration (:mod:`stlc.loco.observer`). Above ``disturbance_accel`` it is a push, and
the NLP's parameters tell the model that it goes on for ``push_persist`` more seconds (each knot
integrates the pushed part of its interval with the acceleration, then the rest without; tau = 0 is the
unpushed model exactly). Only the knots of the current step and the first of the next can overlap the
push (``push_persist`` <= T_min / N, checked), so only those carry the split. Under a push the plan is
also solved a second time with the touchdown kept (not postponed), and the plan whose first keyframe
inside ``phi_step`` comes sooner (exact numpy monitor on its knots) is taken. Why: without a model of
the push every tick under it saw a CoM that had been pushed so far and no further, planned a later
touchdown to reach a farther foothold, and was behind again at the next tick; after a late backward push
(sweep cell 180 deg, phase 0.75) that chase ended in two 0.5 s steps and no recovery by the second
keyframe, while a quick step (touchdown kept, then a short step) recovers 10 % larger pushes. After an
outward push the longer step is the better one; comparing the two plans lets the spec decide instead of
a rule. While a push is observed, and unless it is inward, the current step lasts at least
``push_min_t1`` more (no touchdown while the push is taken to act: a foothold placed then is placed
for a CoM velocity the push has not finished making). After a push the plan's ``eventually`` ranges
only over the keyframes of the push's first ``recovery_steps`` steps, those the verdict reads
(:meth:`StlMpc._due`; "Keyframes due" in :mod:`stlc.loco.nlp`).

The attempts of one tick, in order: FATROP with rho >= 0 ("solved"), IPOPT with rho >= 0
("solved_backup"; FATROP cannot warm-start multipliers and occasionally fails where IPOPT does not),
IPOPT with the robustness constraint released and a heavy penalty on footholds off the treadmill
(``relaxed_foot_w`` times softplus(-rho(phi_foot)) at each planned foothold; "relaxed": the spec is
infeasible from this state within the horizon, e.g. right after a large push; the plan still maximises
rho, weighted ``relaxed_rho_w`` instead of ``w_rho``: it should come as close to rho >= 0 as it can, not
trade robustness against the reference terms), the same without that penalty ("relaxed_foot"), with the
learned clearance the relaxed attempt again with the clearance rows >= 0 instead of >= ``clearance_min``
("relaxed_margin"), the shifted previous plan ("fallback_shift"), the ALIP step ("fallback_alip"). Why
the margin attempt: the 2 cm margin is the plan's allowance for the motion between checked points, not a
contact (the judge's bound is 0). A swing foot that is already within it late in its step, beside the
stance leg, cannot always leave it before the touchdown, and then every attempt before is infeasible by
a few mm (IPOPT: "Infeasible_Problem_Detected" on the current step's last clearance row). On Cassie, 90
deg, phase 0.25, 170 N (above that cell's limit) 1.3 s after the push, the ticks that fell back to ALIP
there, and then fell, solved with the clearance >= 0. Why the penalty: the recovery clause is the one a
push makes infeasible, and with the whole spec released (then at weight w_rho) against the reference
terms, the plan traded the treadmill for catching the lateral velocity, step after step (on Cassie, 100
N at 90 deg, phase 0.6 -- a tuning cell, not a campaign cell -- the footholds walked left to y = 2.15 m,
1.55 m off the treadmill). With the learned clearance (IPOPT only) a quiet tick's first attempt is the
iteration-capped solve (``mlp_max_iter``, see MpcConfig): its iterate is taken when feasible, otherwise
the solve goes on from it. With ``mlp_solver = "sqp"`` (not the default: :mod:`stlc.loco.nlp_solvers`)
casadi's SQP method comes first, then the capped IPOPT solve (quiet ticks) and IPOPT; the tick after a
quiet tick whose SQP attempt failed starts with the capped solve (those failures come in runs). """

from __future__ import annotations

import math
import time
from typing import Callable, Optional

import numpy as np

from .alip import AlipFootPlacement, FootCommand
from .codegen import compile_nlp
from .lipm import Gait, apex_of_gait, periodic_touchdown_state
from .mpc_config import FALLBACKS, RELAXED, MpcConfig
from .observer import Observation, observed_acceleration
from .nlp import PARAMS, CountEvalWarnings, MpcPlan, build_nlp
from .spec import spec_robustness

__all__ = ["MpcConfig", "StlMpc", "MpcPlan", "spec_robustness", "compile_nlp", "PARAMS"]




class StlMpc:
    """The STL-MPC controller: ``__call__(state) -> FootCommand`` on a reduced state
    (:class:`stlc.loco.state.ReducedState`)."""

    name = "stl-mpc"

    def __init__(self, gait: Gait | None = None, config: MpcConfig | None = None, *, doc=None,
                 robustness: Callable | None = None, step_robustness: Callable | None = None,
                 control_dt: float = 0.02):
        """``robustness``: signals dict -> casadi scalar; by default compiled from ``doc`` (or from
        ``specs/loco/loco.stl`` loaded with the gait's w)."""
        self.gait = gait or Gait()
        self.cfg = config or MpcConfig()
        self.control_dt = control_dt
        if robustness is None:
            if doc is None:
                from .spec import load_loco_spec

                doc = load_loco_spec(self.gait)
            robustness = spec_robustness(doc, self.cfg.spec_name, self.cfg.semantics)
            if step_robustness is None and self.cfg.step_spec_name:
                step_robustness = spec_robustness(doc, self.cfg.step_spec_name, self.cfg.semantics, signal=True)
        foot_robustness = None
        if doc is not None and self.cfg.foot_spec_name:
            foot_robustness = spec_robustness(doc, self.cfg.foot_spec_name, self.cfg.semantics, signal=True)
        self.doc = doc    # None with a caller's robustness: then no plan comparison under a push
        self._build(robustness, step_robustness, foot_robustness)
        self.fallback = AlipFootPlacement(self.gait, control_dt)
        self.reset()

    # ------------------------------------------------------------------ problem construction
    def _build(self, robustness: Callable, step_robustness: Callable | None = None,
               foot_robustness: Callable | None = None) -> None:
        p = build_nlp(self.gait, self.cfg, robustness, step_robustness, foot_robustness)
        self.problem = p
        self.nlp, self.solvers, self.codegen_paths = p.nlp, p.solvers, p.codegen_paths
        self._lbg, self._ubg, self._nz, self._ng, self._N, self._S = p.lbg, p.ubg, p.nz, p.ng, p.N, p.S
        self._rho_index, self._shift_g, self._clear_index = p.rho_index, p.shift_g, p.clear_index
        self._has_foot = foot_robustness is not None
        self._plan_fn, self._rho_fn, self._signals_fn = p.plan_fn, p.rho_fn, p.signals_fn
        self.signal_names = p.signal_names

    # ------------------------------------------------------------------ runtime
    def reset(self) -> None:
        self.stats = {"ticks": 0, "solved": 0, "solved_backup": 0, **{k: 0 for k in RELAXED + FALLBACKS},
                      "nan_evals": 0, "disturbed": 0, "kept_touchdown": 0, "capped": 0, "solve_times": [], "solve_cpu_times": [], "iterations": []}
        self._z = None
        self._lam_g = None
        self._lam_x = None
        self._last_plan: Optional[MpcPlan] = None
        self._last_side = None
        self._last_t = None
        self._last_obs = None
        self._last_status = None
        self._first_failed = False    # the last quiet tick's SQP attempt failed (solve)
        self._push = None             # (touchdowns since the push was observed, stance side): _due

    def _params(self, state, push: Optional[np.ndarray] = None, due: Optional[int] = None) -> np.ndarray:
        g = self.gait
        if self.cfg.lateral_ref == "velocity":
            # the nominal gait's lateral velocity right after a touchdown, towards the new stance foot
            ref = [g.v_des, periodic_touchdown_state(g, 1)[3]]
        else:
            ref = [g.v_des, -(g.w * apex_of_gait(g)[1]) ** 2]
        a = np.zeros(2) if push is None else push
        tau = 0.0 if push is None else self.cfg.push_persist
        return PARAMS.pack(x0=np.concatenate([state.p, state.v, state.s]), t_step=state.t_step, side=float(state.side),
                           foot=state.foot, ref=ref, push_a=a, push_tau=tau, foot_w=0.0, rho_w=self.cfg.w_rho,
                           due=float(self._S if due is None else due))

    def _due(self, state, pushed: bool) -> int:
        """How many of the horizon's keyframes are due ("Keyframes due" in :mod:`stlc.loco.nlp`): all
        of them, except in the first ``recovery_steps`` steps after an observed push, where only the
        push's remaining ones are (recovery_steps - the touchdowns since the push was first observed).
        A push observed again within them is the same push."""
        R, S = self.cfg.recovery_steps, self._S
        if R <= 0:
            return S
        if self._push is not None:
            n, side = self._push
            n += int(state.side != side)
            self._push = (n, state.side) if n < R else None
        if self._push is None and pushed:
            self._push = (0, state.side)
        return S if self._push is None else R - self._push[0]

    def _bounds(self, t_step: float):
        g, c = self.gait, self.cfg
        lbx = np.full(self._nz, -g.u_max)
        ubx = np.full(self._nz, g.u_max)
        hi1 = max(g.T_max - t_step, c.dt_min)
        lbx[0] = min(max(g.T_min - t_step, c.dt_min), hi1)
        ubx[0] = hi1
        lbx[1:self._S] = g.T_min
        ubx[1:self._S] = g.T_max
        return lbx, ubx

    def cold_guess(self, state) -> np.ndarray:
        """Nominal durations, and constant swing velocities that carry each swing foot straight to the
        nominal foothold (one nominal step length ahead, one step width to the swing leg's side)."""
        g = self.gait
        N, S = self._N, self._S
        z = np.zeros(self._nz)
        z[0] = max(g.T - state.t_step, self.cfg.dt_min)
        z[1:S] = g.T
        v_apex, _ = apex_of_gait(g)
        step = 2 * v_apex * math.sinh(g.w * g.T / 2) / g.w
        s = np.asarray(state.s, dtype=float)
        side = state.side
        for j in range(S):
            target = np.array([step, -side * g.width])
            u = np.clip((target - s) / z[j], -g.u_max, g.u_max)
            z[S + 2 * j * N:S + 2 * (j + 1) * N] = np.tile(u, N)
            s = -(s + u * z[j])
            side = -side
        return z

    def _initial_guess(self, state, lbx, ubx) -> np.ndarray:
        N, S = self._N, self._S
        if self._z is None:
            z = self.cold_guess(state)
        else:
            z = self._z.copy()
            if state.side != self._last_side:
                # a touchdown since the last solve: shift one step (the new T_1 is the old T_2)
                z[0:S - 1] = z[1:S].copy()
                z[S:] = np.concatenate([z[S + 2 * N:], z[S + 2 * (S - 1) * N:]])
                if self._lam_g is not None:
                    # shift the multipliers the same way (constraints by tag, bounds by block)
                    self._lam_g = self._lam_g[self._shift_g]
                    lx = self._lam_x.copy()
                    lx[0:S - 1] = self._lam_x[1:S]
                    lx[S:] = np.concatenate([self._lam_x[S + 2 * N:], self._lam_x[S + 2 * (S - 1) * N:]])
                    self._lam_x = lx
            else:
                z[0] = z[0] - (state.t - self._last_t)
        return np.clip(z, lbx, ubx)

    def _disturbance(self, state) -> Optional[np.ndarray]:
        """The external acceleration [m/s^2] that explains the CoM velocity observed now against the
        model's prediction from the previous observation (:func:`stlc.loco.observer.observed_acceleration`),
        or None when it is below ``disturbance_accel`` (or in the first ``disturbance_settle`` s of a stance)."""
        last = self._last_obs
        self._last_obs = Observation.of(state)
        thr = self.cfg.disturbance_accel
        if thr <= 0 or last is None or state.t_step < self.cfg.disturbance_settle:
            return None
        a = observed_acceleration(last, state, self.gait.w)
        return a if a is not None and float(np.hypot(*a)) > thr else None

    def solve(self, state) -> MpcPlan:
        """Solve once for ``state`` (see the module docstring for the fall-back chain and the
        touchdown commitment)."""
        c = self.cfg
        push = self._disturbance(state)
        pushed = push is not None
        P = self._params(state, push, self._due(state, pushed))
        lbx, ubx = self._bounds(state.t_step)
        if pushed and c.push_min_t1 > 0 and not state.side * push[1] > 0.5 * float(np.hypot(*push)):
            # no touchdown while the observed push is taken to act: a foothold placed then is placed
            # for a CoM velocity the push has not finished making. Not for an inward push (more than
            # 30 deg towards the stance side), whose crossed step has to come early
            lbx[0] = min(max(lbx[0], c.push_min_t1), ubx[0])
        left = None   # time left to the previous plan's touchdown (same stance only)
        if self._last_plan is not None and self._z is not None and state.side == self._last_side:
            left = float(self._last_plan.durations[0]) - (state.t - self._last_t)
        # the bounds that keep the previous plan's touchdown (advance it, never postpone it)
        ubx_kept = None
        if left is not None:
            ubx_kept = ubx.copy()
            ubx_kept[0] = max(min(ubx[0], left), lbx[0])
        committed = left is not None and c.commit_window > 0 and left <= c.commit_window
        if committed:
            ubx = ubx_kept
        z0 = self._initial_guess(state, lbx, ubx)
        t0 = time.perf_counter()
        c0 = time.thread_time()   # CPU time: robust to other processes on a shared machine
        # the SQP method's quiet-tick failures come in runs of 3-5 ticks (early in a stance, where the
        # robustness' curvature is indefinite: nlp_solvers): the tick after a failure starts capped
        skip_first, self._first_failed = self._first_failed, False
        # a quiet tick: no push observed and the last tick solved with rho >= rho_min (by the first
        # solver or its backup)
        quiet = not pushed and self._last_status in ("solved", "solved_backup")
        found = self._solve_nlp(P, z0, lbx, ubx, committed, capped=quiet, skip_first=skip_first)
        if pushed:
            self.stats["disturbed"] += 1
        if pushed and left is not None and not committed and self.doc is not None and (
                found is None or found[0].durations[0] > left + 1e-3):
            # under a push, also try keeping the touchdown; take the plan that recovers first
            kept = self._solve_nlp(P, np.clip(z0, lbx, ubx_kept), lbx, ubx_kept, True)
            if kept is not None and (found is None or self._recovery_time(kept[0], state)
                                     < self._recovery_time(found[0], state)):
                found = kept
                self.stats["kept_touchdown"] += 1
        # the time of the tick (both solves under a push)
        self.stats["solve_times"].append(time.perf_counter() - t0)
        self.stats["solve_cpu_times"].append(time.thread_time() - c0)
        self._last_status = None if found is None else found[0].status
        if found is None:
            return None
        plan, lam_g, lam_x = found
        self.stats[plan.status] += 1
        self.stats["iterations"].append(plan.iterations)
        self._z = plan.z
        self._lam_g, self._lam_x = lam_g, lam_x
        return plan

    def _solve_nlp(self, P, z0, lbx, ubx, committed: bool, capped: bool = False, skip_first: bool = False):
        """The attempts of one solve (module docstring); returns (plan, lam_g, lam_x) or None.
        ``capped``: a quiet tick: the iteration-capped IPOPT solve (``mlp_max_iter``), where there
        is one, runs right before IPOPT's own attempt (the first solver, or the SQP method's backup);
        its iterate is taken when feasible, else IPOPT goes on from it. ``skip_first``: leave out the
        SQP method's attempt; a failed one on a quiet tick sets ``_first_failed`` (see solve)."""
        c = self.cfg
        # never a fixed variable (lbx == ubx, e.g. T_1 at dt_min late in a stance): after a solve with
        # one, FATROP (1.1.8 through casadi) silently drops its options for every later solve (mu_init
        # back to 0.1, max_iter to 1000: in bench/mpc.py 677 of 694 solves ran so, and two ticks took
        # 1000 iterations, 250 ms). A 1 us gap keeps the options and changes no plan.
        ubx = np.maximum(ubx, lbx + 1e-6)   # only widens: z0 stays inside
        if committed:
            # the shifted warm start sits exactly on the new bound: start 1 ms inside it (an
            # interior-point start on the bound cost FATROP ~2x the iterations, p95 11 vs 9 ms)
            z0 = z0.copy()
            z0[0] = max(min(z0[0], ubx[0] - 1e-3), lbx[0])
        t0 = time.perf_counter()
        status, sol = None, None
        lam_g0, lam_x0 = self._lam_g, self._lam_x
        before = 0    # iterations of the capped solve when the solve goes on from it
        # (status, solver role, lower bound of rho, weight of the cost's foothold term, lower bound of
        # the learned clearance rows: None = clearance_min)
        attempts = [("solved", "first", c.rho_min, 0.0, None)]
        if "backup" in self.solvers:
            attempts.append(("solved_backup", "backup", c.rho_min, 0.0, None))
        relax = attempts[-1][1]
        sqp_first = capped and "capped" in self.solvers and "backup" in self.solvers
        if capped and "capped" in self.solvers:
            if skip_first and sqp_first:
                attempts.pop(0)
            attempts.insert(len(attempts) - 1, ("solved", "capped", c.rho_min, 0.0, None))
        if self._has_foot and c.relaxed_foot_w > 0:
            attempts += [("relaxed", relax, -np.inf, c.relaxed_foot_w, None), ("relaxed_foot", relax, -np.inf, 0.0, None)]
        else:
            attempts.append(("relaxed", relax, -np.inf, 0.0, None))
        if len(self._clear_index) and c.clearance_min > 0:
            # the last attempt before the fallbacks: the learned clearance >= 0 (no contact, the
            # judge's bound) instead of clearance_min. A swing foot already within the margin of
            # the stance leg late in its step cannot always get out of it in time: then every row set
            # above is infeasible (module docstring)
            attempts.append(("relaxed_margin", relax, -np.inf, c.relaxed_foot_w if self._has_foot else 0.0, 0.0))
        for attempt, name, rho_lo, foot_w, clear_lo in attempts:
            out, st = self._run(self.solvers[name], z0, P, lbx, ubx, rho_lo, lam_g0, lam_x0, foot_w, clear_lo)
            zs = None if out is None else np.asarray(out["x"]).ravel()
            ok = out is not None and self._converged(st) and bool(np.all(np.isfinite(zs)))
            if name == "capped" and out is not None and not ok:
                if st.get("return_status") == "Maximum_Iterations_Exceeded" and self._feasible(
                        zs, np.asarray(out["g"]).ravel(), lbx, ubx, self._lbg_for(c.rho_min)):
                    self.stats["capped"] += 1
                    ok = True
                else:
                    before = int(st.get("iter_count", 0))
                    lam_g, lam_x = np.asarray(out["lam_g"]).ravel(), np.asarray(out["lam_x"]).ravel()
                    if all(np.all(np.isfinite(v)) for v in (zs, lam_g, lam_x)):
                        # go on from where it stopped (its iterate and multipliers)
                        z0, lam_g0, lam_x0 = np.clip(zs, lbx, ubx), lam_g, lam_x
            if ok:
                status, sol = attempt, (zs, out, st)
                break
            if name == "first" and sqp_first:
                self._first_failed = True
        elapsed = time.perf_counter() - t0
        if sol is None:
            return None
        zs, out, st = sol
        lam_g = np.asarray(out["lam_g"]).ravel()
        lam_x = np.asarray(out["lam_x"]).ravel()
        # multipliers seed IPOPT's next warm start: never pass on non-finite ones
        if not (np.all(np.isfinite(lam_g)) and np.all(np.isfinite(lam_x))):
            lam_g = lam_x = None
        feet, com, rho = self._plan_fn(zs, P)
        N, S = self._N, self._S
        plan = MpcPlan(durations=zs[:S].copy(), footholds=np.asarray(feet), inputs=zs[S:].reshape(S, N, 2),
                       com=np.asarray(com), rho=float(rho), status=status, z=zs, solve_time=elapsed,
                       iterations=before + int(st.get("iter_count", 0)), params=P)
        return plan, lam_g, lam_x

    def _lbg_for(self, rho_lo: float, clear_lo: float | None = None) -> np.ndarray:
        """The constraints' lower bounds of an attempt: rho >= ``rho_lo`` and, unless None, the
        learned clearance rows >= ``clear_lo`` (else the NLP's ``clearance_min``)."""
        lbg = self._lbg.copy()
        lbg[self._rho_index] = rho_lo
        if clear_lo is not None:
            lbg[self._clear_index] = clear_lo
        return lbg

    def _run(self, solver, z0, P, lbx, ubx, rho_lo, lam_g0, lam_x0, foot_w: float = 0.0, clear_lo=None):
        """One solver call with the spec constraint rho >= ``rho_lo``, weight ``foot_w`` on the
        cost's foothold term (the relaxed attempt's) and, unless None, the learned clearance rows >=
        ``clear_lo``: (its output, its stats), or (None, None) when casadi raises on an evaluation
        error (e.g. NaN in a function)."""
        if foot_w or rho_lo == -np.inf:
            P = P.copy()
            P[PARAMS.slice("foot_w")] = foot_w
            if rho_lo == -np.inf:
                P[PARAMS.slice("rho_w")] = self.cfg.relaxed_rho_w
        args = {"x0": z0, "p": P, "lbx": lbx, "ubx": ubx, "lbg": self._lbg_for(rho_lo, clear_lo), "ubg": self._ubg}
        if lam_g0 is not None:
            args["lam_g0"], args["lam_x0"] = lam_g0, lam_x0
        try:
            with CountEvalWarnings(self.stats):
                out = solver(**args)
            # casadi 3.8's sqpmethod raises here when a solve ended before it set a status
            return out, solver.stats()
        except RuntimeError:
            return None, None

    @staticmethod
    def _converged(st: dict) -> bool:
        return bool(st.get("success", False)) or st.get("return_status") in ("Solved_To_Acceptable_Level",)

    def _feasible(self, z, g, lbx, ubx, lbg) -> bool:
        """Whether a solver's iterate satisfies every constraint and bound within ``tol`` (finite)."""
        tol = self.cfg.tol
        return bool(np.all(np.isfinite(z)) and np.all(np.isfinite(g)) and np.all(g >= lbg - tol)
                    and np.all(g <= self._ubg + tol) and np.all(z >= lbx - tol) and np.all(z <= ubx + tol))

    def _recovery_time(self, plan: MpcPlan, state) -> float:
        """Predicted time from now to the plan's first due keyframe that satisfies ``phi_step``, by the
        exact numpy monitor on the plan's knots (+inf if none does)."""
        sig = self.plan_signals(plan, state)
        rho = np.asarray(self.doc.robustness(self.cfg.step_spec_name, sig, 1.0), dtype=float)
        touchdowns = np.cumsum(plan.durations)
        for i, k in enumerate(self.problem.kf_index):
            if sig["keyframe"][k] > 0.5 and rho[k] >= 0:
                return float(touchdowns[i])
        return math.inf

    def __call__(self, state) -> FootCommand:
        self.stats["ticks"] += 1
        plan = self.solve(state)
        N = self._N
        if plan is not None:
            self._last_plan = plan
            self._last_side, self._last_t = state.side, state.t
            T1 = float(plan.durations[0])
            foothold = plan.footholds[0] - state.foot
            return FootCommand(foothold=foothold, t_remaining=T1, u_knots=plan.inputs[0], knot_dt=T1 / N,
                               plan=plan, status=plan.status)
        prev = self._last_plan
        # a shifted plan is only trusted for a tick or two: after a push it goes stale fast (a probe
        # that held it for 0.2 s stepped forward while the CoM ran backwards), ALIP reacts to the state
        fresh = prev is not None and state.t - self._last_t <= 2.5 * self.control_dt
        if fresh and self._last_side == state.side:
            # shift the previous plan by the time elapsed since it was made
            elapsed = state.t - self._last_t
            T1 = float(prev.durations[0]) - elapsed
            if T1 > self.cfg.dt_min and np.all(np.isfinite(prev.inputs)):
                kdt = float(prev.durations[0]) / N
                k0 = min(int(elapsed / kdt), N - 1)
                self.stats["fallback_shift"] += 1
                # the rest of the previous knots, re-timed to start now
                u = prev.inputs[0][k0:]
                return FootCommand(foothold=prev.footholds[0] - state.foot, t_remaining=T1, u_knots=u,
                                   knot_dt=T1 / len(u), plan=prev, status="fallback_shift")
        self.stats["fallback_alip"] += 1
        self._z = None
        self._lam_g = self._lam_x = None
        cmd = self.fallback(state)
        cmd.status = "fallback_alip"
        return cmd

    # ------------------------------------------------------------------ introspection
    def plan_signals(self, plan: MpcPlan, state) -> dict:
        """The spec signals at the plan's knots (numpy), e.g. to re-check rho with the numpy monitor."""
        P = plan.params if plan.params is not None else self._params(state)
        M = np.asarray(self._signals_fn(plan.z, P))
        return {n: M[:, i].copy() for i, n in enumerate(self.signal_names)}

