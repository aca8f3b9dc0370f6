"""The STL-MPC's configuration, :class:`MpcConfig` (what each field does and why its default: the
comments; the controller itself is :class:`stlc.loco.mpc.StlMpc`, its NLP :mod:`stlc.loco.nlp`)."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Optional

from ..semantics import LogSumExp, Semantics

__all__ = ["MpcConfig", "RELAXED", "FALLBACKS", "count_of"]

#: the statuses of an StlMpc tick answered with the spec constraint released (stlc.loco.mpc's
#: docstring), and of one that no solve answered (the shifted previous plan, the ALIP step); its
#: ``stats`` count each
RELAXED = ("relaxed", "relaxed_foot", "relaxed_margin")
FALLBACKS = ("fallback_shift", "fallback_alip")


def count_of(stats: dict, statuses) -> int:
    """How many ticks of ``stats`` (StlMpc.stats, or a planner's copy of it) ended in one of ``statuses``."""
    return sum(int(stats.get(s, 0)) for s in statuses)


@dataclass(frozen=True)
class MpcConfig:
    knots: int = 5                 # knots per step
    steps: int = 3                 # walking steps in the horizon [P]
    w_u: float = 0.02              # swing effort weight
    # duration regulariser weight [1/s^2]. 5 keeps the unpushed steps at the gait's T (0.352 s for
    # T = 0.35: the same cadence as ALIP, "the same gait"); with 1 the robustness term stretched
    # them to 0.37 s, which also moved every sweep phase against the touchdowns.
    w_T: float = 5.0
    w_rho: float = 1.0             # robustness weight
    w_ref: float = 2.0             # keyframe velocity / lateral orbital energy to the nominal gait's
    # the lateral part of that reference: "energy", sigma_y to the nominal's (the reduced model's
    # tuning), or "velocity", stance * v_y right after the touchdown to the nominal's (W/2) w tanh(w T/2),
    # towards the new stance foot (ALIP's lateral target). sigma_y is blind to the side the CoM moves
    # to, so with "energy" a gait that drifts sideways costs nothing (stlc.sim.planner's Cassie MPC
    # uses "velocity": docs/results/campaign.md, session 12)
    lateral_ref: str = "energy"
    # soft penalty on each predicted keyframe outside phi_step (early recovery). Off by default: with
    # w_step = 1 a probe fell on 230-250 N sagittal pushes that the default recovers.
    w_step: float = 0.0
    softplus_k: float = 20.0       # sharpness of that penalty [s/m]
    step_spec_name: str = "phi_step"
    # the foothold spec (a robustness signal, read at each planned foothold) that the "relaxed"
    # attempt penalises, weight relaxed_foot_w, while it releases rho >= 0 (stlc.loco.mpc);
    # "" or 0: the former relaxed attempt, everything released at once
    foot_spec_name: str = "phi_foot"
    relaxed_foot_w: float = 100.0
    # the robustness weight of the relaxed attempts (w_rho in the others): where rho >= 0 is
    # infeasible the plan should come as close to it as it can, and with w_rho = 1 against the
    # reference terms (w_ref = 2) it settled for rho = -0.14 with no constraint active (reduced, 330
    # deg, phase 0.75, 150 N). Session 18, on the Cassie tuning cells (phases 0.1 / 0.6, 48 trials,
    # with recovery_steps = 2): 10 recovered 37 against 34 with 1 (30: 35), none lost; phase 0.85:
    # 11 of 24 either way; the reduced model's tuning cells (0.1 / 0.6 / 0.85, 72 trials): 32 against 33
    relaxed_rho_w: float = 10.0
    allow_cross: bool = True
    # leg self-collision of a crossing plan: "mlp", the learned leg clearance of stlc.collision >=
    # clearance_min along the swing (collision_points interior points per knot interval and the knots,
    # swing height 16 h s^2 (1 - s)^2 with h = swing_height), or "ellipse", the analytic stand-in
    # (the swing foot outside a keepout_a x keepout_b ellipse around the stance foot at the knots)
    # With "mlp" the solver is IPOPT with the structured exact derivatives of stlc.collision.swing
    # (FATROP takes no user derivatives). "mlp" is the default: with leg contact judged by the learned
    # clearance (the signed distance >= 0: stlc.loco.limits.judge_recovery, recovery.stl; protocol
    # settings, phase 0.25) its inward limits are 323 / 188 / 192 N at 60 / 90 / 120 deg against the
    # ellipse's 145 / 159 / 169 N and ALIP's 145 / 127 / 145 N, and every ellipse failure there is a
    # leg contact (interpenetration of -0.07 to -0.10 m), where the MLP's first failures are the
    # walk's (a foothold off the treadmill, not walking on in the region). Its price: a compiled tick
    # ~1.8x the ellipse's at the median (bench/README.md), ~2-4x per reduced simulation. The plan keeps
    # clearance_min (2 cm) as a margin for the motion between checked points; its executed swing can dip
    # a few mm under it right after a touchdown (the plan checks that double support with the old
    # stance foot, the trace labels it with the new one: 0.027 vs 0.012-0.018 m), not under 0.
    collision: str = "mlp"
    clearance_min: float = 0.02    # [m], specs/loco/collision.stl
    # interior points per knot interval (plus its end knot); 3 cover 15 cm of swing travel per
    # interval by the margin argument of stlc.collision.swing (4: 19 cm, and a ~30 % dearer tick)
    collision_points: int = 3
    # one constraint per knot interval: the soft-min of its points' clearances, sharpness [1/m]
    # (conservative by at most log(collision_points + 1) / collision_kappa: 3.5 mm)
    collision_kappa: float = 400.0
    # the clearance rows' part of the Lagrangian Hessian: "exact" (the network's 6 x 6 Hessians and
    # the soft-min's curvature), or "gauss-newton" (both left out; stlc.collision.swing.
    # structured_derivatives: the Hessian evaluation 2.2 -> 0.8 ms, the same KKT points)
    clearance_hessian: str = "exact"
    swing_height: float = 0.09     # swing apex of the profile [m] (the full-model swing's)
    keepout_a: float = 0.14        # sagittal semi-axis of the self-collision ellipse [m]
    keepout_b: float = 0.12        # lateral semi-axis [m]
    reach_mpc: float = 0.5         # CoM reach kept by the plan (the plant falls at gait.reach_max)
    dt_min: float = 0.01           # shortest remaining step the plan may choose [s]
    rho_min: float = 0.0           # the spec constraint: rho >= rho_min
    # touchdown commitment: once the previous plan's touchdown is less than this far away [s], the
    # new plan may keep or advance it but not postpone it (the swing leg is in its final descent).
    # 0 disables. See the module docstring ("Touchdown commitment").
    commit_window: float = 0.05
    # a push: the observed CoM deviates from the model by more than this external acceleration
    # [m/s^2] (2 m/s^2 is 67 N on Cassie); 0 disables. See "Pushes" in the module docstring.
    disturbance_accel: float = 2.0
    push_persist: float = 0.05     # how much longer an observed push is assumed to act [s]
    # no push estimate in the first this-many seconds of a stance: a real robot's touchdown transient
    # (impact, weight transfer) is no push (Cassie: residuals up to 8 m/s^2 in the first 30 ms, below
    # 1.8 m/s^2 after 40 ms); the reduced plant's touchdown is instantaneous, hence 0 by default
    disturbance_settle: float = 0.0
    # The NLP needs a smooth robustness: with the exact min/max (Standard) IPOPT stalls at the kinks
    # (max_iter on most ticks in a probe); LogSumExp(k) converges in a few iterations. Its value is
    # within log(n)/k of the exact one; the tests re-check the plans with the exact numpy monitor.
    semantics: Semantics = LogSumExp(50.0)   # or Standard()
    codegen: bool = True           # compile the NLP's functions to C (cached), else the SX VM
    solver: str = "fatrop"         # or "ipopt" (both ship with casadi)
    backup_solver: Optional[str] = "ipopt"   # retried when the first fails (IPOPT warm-starts multipliers)
    # FATROP's initial barrier parameter and bound push (0: its default). A warm-start-sized barrier
    # (3e-4, bound push 1e-4) halves the solve time (bench/mpc.py: median 2.1 vs 3.8 ms) but keeps
    # each plan in the previous plan's basin: the push sweep with it lost 3 of 48 cells to ALIP, and
    # in 8 hard cells its limits were lower in 7 (by 12-47 %) than with FATROP's own 0.1, which
    # re-centres the iterate and lets a new step timing or a crossed step win (48 of 48 cells).
    mu_init: float = 0.1
    bound_push: float = 0.0
    max_iter: int = 60             # both solvers; a warm FATROP solve takes 10-40 iterations
    # With the learned clearance (IPOPT, ~5 ms an iteration) a quiet tick's solve (no push observed,
    # the previous tick solved with rho >= rho_min) first runs at most this many iterations; when it
    # stops there with a feasible iterate (every constraint within ``tol``, rho >= rho_min included)
    # that plan is used, counted in stats["capped"]: suboptimal but correct, improved by the next
    # tick's warm start (the real-time iteration argument); otherwise the solve goes on uncapped
    # from that iterate. Why: the hard quiet ticks (right after a touchdown, the first committed one)
    # took 16-60 iterations, 100-300 ms; bench/README.md. 0: off.
    mlp_max_iter: int = 5
    # the first solver of the learned-clearance NLP: "ipopt" (with the cap above) or "sqp" (casadi's
    # sqpmethod, its QPs solved by qp_solver, then the capped IPOPT solve and IPOPT as its backup).
    # IPOPT stays first: on the reduced model the SQP method's tick is 4.6x cheaper at the median,
    # but on Cassie (model mismatch at every tick) it answers almost no tick and costs ~1 ms more
    # (an indefinite Hessian: stlc.loco.nlp_solvers)
    mlp_solver: str = "ipopt"
    qp_solver: str = "daqp"
    sqp_max_iter: int = 15         # a solve the SQP method has not finished by then goes to IPOPT
    tol: float = 1e-4              # KKT tolerance; a 50 Hz plan gains nothing from more digits
    spec_name: str = "phi_loco"
    # after an observed push, only the keyframes of its first recovery_steps steps are due: the
    # plan's eventually ranges over the steps the push verdict reads (stlc.loco.limits.judge_recovery,
    # whose recovery_steps the campaign passes here; "Keyframes due" in stlc.loco.nlp). 0: every
    # keyframe of the horizon is always due. Session 18, Cassie tuning cells (48 trials): 34 recovered
    # against 33 with 0, and with relaxed_rho_w = 10 37 against 35; phase 0.85 and the reduced tuning
    # cells: the same verdicts (specs/loco/campaign.toml, [tuning])
    recovery_steps: int = 2
    # while a push is observed (and it is not inward: more than 30 deg towards the stance side), the
    # current step lasts at least this much longer [s]; 0: off. Without it the plan under a push often
    # touched down at once (T_1 0.06 -> 0.01 s over three ticks on Cassie, 300 deg, phase 0.6, 150 N),
    # with the foothold placed for the CoM velocity of that moment while the push went on: the CoM
    # then passed over the new stance foot (apex offset 0). ALIP, at its nominal step time, landed
    # 6 cm wider, after the push. Inward, the crossed step has to come early: with the bound for every
    # direction the inward tuning trials were lost. Session 19, tuning cells (stlc.campaign.tuning):
    # Cassie 0.1 / 0.6 43 of 48 recovered with 0.1 against 39 with 0 (0.08: 41; every direction,
    # 0.08: 38), none lost; phase 0.85 11 of 24 either way; the reduced model's 72 trials 41 against
    # 32, none lost
    push_min_t1: float = 0.1
