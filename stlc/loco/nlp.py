"""The STL-MPC's NLP (Gu et al.), built once per controller: three walking steps of the enhanced LIPM, step durations as decision
variables, cost = control effort - robustness of ``phi_loco``, constraint ``rho >= 0``.

Decision variables (single shooting: the LIPM flow is exact, so the knot states are closed-form
functions of the durations and the inputs and need not be variables)::

    z = [T_1, T_2, T_3, u_{1,0..N-1}, u_{2,0..N-1}, u_{3,0..N-1}]      (3 + 6N numbers)

``T_1`` is the time left in the current step (its bounds follow from the time already spent in
it: T_1 in [max(T_min - t_step, dt_min), T_max - t_step]), T_2, T_3 in [T_min, T_max]; u_{j,k} is the
swing-foot velocity, constant over the k-th of N equal knots of step j, |u| <= u_max per axis.
Parameters (set per tick, the problem is built once): the reduced state
x0 = [p, v, s] in the stance-foot frame, t_step, the stance side, the stance foot in world xy, the
keyframe references, an observed push (acceleration, how long it is assumed to go on; see "Pushes"
in :mod:`stlc.loco.mpc`) and the weight of the foothold term of the cost (below). Their layout in
the parameter vector P is :data:`PARAMS` (one :class:`ParamLayout`, used where P is packed,
:meth:`StlMpc._params`, and where it is read, here).

Knot states: x_{j,k+1} = flow(x_{j,k}, u_{j,k}, T_j / N) and x_{j+1,0} = reset(x_{j,N})
(:mod:`stlc.loco.lipm`, the same function the simulator integrates).

Specification samples: one sample per knot, k = 0..N of each step (k = N and the next step's k = 0
are the two sides of a touchdown), plus the state after the third touchdown: 3 (N + 1) + 1 samples.
The signals of ``specs/loco/signals.stl`` are computed at each sample in world coordinates and the
robustness of ``phi_loco`` is compiled from the ``.stl`` files with the casadi backend on this
sample axis with dt = 1 (the knot grid is not uniform in time: the durations are variables).
That is sound because ``phi_loco`` uses only unbounded ``always``/``eventually``, which depend on
the order of the samples and not on their times. The NLP uses the smooth ``LogSumExp(50)``
semantics (with the exact min/max IPOPT stalled at the kinks in a probe); its value is within
log(m)/k of the exact robustness, and the tests re-check the plans with the exact numpy monitor. ``keyframe`` is 1 on the first sample after each
predicted touchdown that is due (the current state is excluded: the plan must recover a gait in the future).

Keyframes due (the parameter ``due``): the keyframe flag marks the samples at which the verdict
reads a step, and ``eventually`` ranges over them. Normally every keyframe of the horizon is due
(``due`` >= S). After an observed push the judge (:func:`stlc.loco.limits.judge_recovery`) wants a
keyframe in the region within the push's first ``recovery_steps`` touchdowns, so the controller
makes only those due (``due`` = recovery_steps - the touchdowns since the push, :mod:`stlc.loco.mpc`):
with all three, ``phi_loco`` was content with a recovery at the horizon's third step, one step
after the judge's last. The flag is a function of the parameter only, so the NLP's derivatives
are those of a fixed 0/1 signal.

Constraints: rho(phi_loco) >= rho_min (rho_min = 0: correct by construction), footholds in the
kinematic box (|s_x| <= step_max_x, lateral offset on the swing leg's side q = -side s_y in
[-cross_max, width_max]), CoM within ``reach_mpc`` of the stance foot (checked at both ends of each
step, which is exact because |p|^2 is convex in time along a LIPM orbit), and leg
self-collision (below). With ``allow_cross=False`` q >= width_min at every knot instead.

Leg self-collision (``MpcConfig.collision``: the learned leg clearance "mlp" along the whole
swing, or the "ellipse" stand-in at the knots): one row per knot interval, :mod:`stlc.loco.leg_collision`.

Cost: w_u sum_jk |u_jk|^2 T_j / N + w_T sum_j (duration_j - T)^2
      + w_ref sum_keyframes [(v_x - v_des)^2 + (sigma_y - sigma_y,ref)^2]
      (with ``MpcConfig.lateral_ref = "velocity"`` the lateral term is (s v_y - v_y,ref)^2 instead:
      s the new stance side, v_y,ref = (W/2) w tanh(w T/2) the nominal gait's lateral velocity
      towards the new stance foot right after a touchdown)
      + w_step sum_keyframes softplus(-rho(phi_step)) - rho_w rho
      + foot_w sum_footholds softplus(-rho(phi_foot)).
(rho_w, a parameter: ``MpcConfig.w_rho``, or ``relaxed_rho_w`` in the attempts that release rho >= 0.)
The reference term matters: ``eventually`` rewards only the best keyframe of the horizon, and in a
receding horizon a planner that maximises it alone keeps postponing the good step (a probe walked
in place and fell); a weak pull of every keyframe orbit towards the nominal gait's
(parameters v_des and sigma_y,ref = -w^2 d_apex^2) removes that without touching the spec. The
sagittal reference is the touchdown velocity rather than sigma_x, whose sign-blindness let a probe
settle into walking backwards after a backward push. Laterally sigma_y has the same blindness: on
Cassie a gait whose CoM still moved away from the new stance foot at each right touchdown drifted
0.2 m left a stride, off the treadmill, at no cost; the signed reference removes that
(docs/results/campaign.md, session 12).
The ``phi_foot`` term (the compiled robustness signal of the foothold spec at the sample right after
each predicted touchdown) has its weight ``foot_w`` in the parameters: 0 in a normal solve, where
rho >= 0 already holds every foothold on the treadmill (a zero weight leaves the solve as it was,
which rows with loose bounds did not: they cost IPOPT extra iterations, over its cap in a probe),
and ``MpcConfig.relaxed_foot_w`` in the "relaxed" one, which releases rho >= 0 (:mod:`stlc.loco.mpc`).
The ``phi_step`` term (the compiled robustness signal of ``specs/loco/loco.stl``'s one-step spec,
read at each predicted keyframe) asks every keyframe of the horizon to be back in the region as
early as possible: ``eventually`` over three steps is content with a recovery at the third step,
while the push protocol asks for two.

Solvers (FATROP or IPOPT, exact Hessian, warm-started, compiled to C) and the counting of casadi's
NaN-evaluation warnings: :mod:`stlc.loco.nlp_solvers`. A solve that fails (the solver's status, or a
non-finite value) is retried, then the shifted previous plan is used, then the ALIP step
(:mod:`stlc.loco.mpc`); every outcome is counted in ``stats``; a command is never NaN.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from .leg_collision import COLLISION_MODELS, SwingCollisionRows
from .lipm import Gait, casadi_ops, flow, orbital_energy, reset
from .nlp_solvers import CountEvalWarnings, build_solvers, solver_options
from .spec import signal_names

__all__ = [
    "COLLISION_MODELS",
    "PARAMS",
    "CountEvalWarnings",
    "MpcNlp",
    "MpcPlan",
    "ParamLayout",
    "build_nlp",
    "solver_options",
]


class ParamLayout:
    """Named blocks of a flat parameter vector, laid out in order: ``ParamLayout(("x0", 6), ("side", 1))``.

    ``slice(name)`` is the block's slice; :meth:`pack` builds the vector from named values (every
    block required, sizes checked); :meth:`unpack` reads the blocks of a vector (numpy or casadi):
    a size-1 block as its element, others as slices.
    """

    def __init__(self, *blocks):
        self.blocks = tuple((str(n), int(k)) for n, k in blocks)
        self.slices, at = {}, 0
        for name, k in self.blocks:
            if k < 1 or name in self.slices:
                raise ValueError(f"bad parameter block {name!r} of size {k}")
            self.slices[name] = slice(at, at + k)
            at += k
        self.size = at

    def slice(self, name: str) -> slice:
        return self.slices[name]

    def pack(self, **values) -> np.ndarray:
        if set(values) != set(self.slices):
            raise ValueError(f"parameters {sorted(self.slices)} expected, got {sorted(values)}")
        out = np.empty(self.size)
        for name, k in self.blocks:
            v = np.ravel(np.asarray(values[name], dtype=float))
            if v.size != k:
                raise ValueError(f"parameter {name!r} has {v.size} values, expected {k}")
            out[self.slices[name]] = v
        return out

    def unpack(self, P) -> dict:
        return {name: (P[self.slices[name].start] if k == 1 else P[self.slices[name]]) for name, k in self.blocks}


#: The STL-MPC's parameters: the reduced state x0 = [p, v, s] in the stance-foot frame, the time
#: in the step, the stance side, the stance foot (world xy), the keyframe references (v_des,
#: sigma_y,ref), an observed push acceleration and how much longer it is assumed to act, the weight
#: of the foothold term and how many of the horizon's keyframes are due (the keyframe flag of the
#: rest is 0; "Keyframes due" in the module docstring).
PARAMS = ParamLayout(("x0", 6), ("t_step", 1), ("side", 1), ("foot", 2), ("ref", 2), ("push_a", 2), ("push_tau", 1),
                     ("foot_w", 1), ("rho_w", 1), ("due", 1))


@dataclass
class MpcPlan:
    """One solution: durations (3,), footholds in world xy (3, 2), inputs (3, N, 2), knot CoM in
    world (3 (N+1) + 1, 2), the robustness, and how it was obtained."""

    durations: np.ndarray
    footholds: np.ndarray
    inputs: np.ndarray
    com: np.ndarray
    rho: float
    status: str
    z: np.ndarray = field(repr=False, default=None)
    params: np.ndarray = field(repr=False, default=None)   # the NLP's parameters it was solved for
    solve_time: float = 0.0
    iterations: int = 0



@dataclass
class MpcNlp:
    """The built problem: the casadi NLP and its solvers, the constraint bounds, the index of the
    robustness constraint, the multiplier shift map for a touchdown and the plan / rho / signal
    functions of (z, P)."""

    nlp: dict
    solvers: dict
    codegen_paths: dict
    lbg: np.ndarray
    ubg: np.ndarray
    nz: int
    ng: int
    N: int
    S: int
    rho_index: int
    shift_g: np.ndarray
    clear_index: np.ndarray   # the learned-clearance rows (empty with the ellipse)
    plan_fn: object
    rho_fn: object
    signals_fn: object
    signal_names: tuple
    kf_index: tuple = ()      # the samples right after a predicted touchdown (whether due or not)


def build_nlp(gait: Gait, cfg, robustness: Callable, step_robustness: Callable | None = None,
              foot_robustness: Callable | None = None) -> MpcNlp:
    """Build the NLP of the module docstring for ``gait`` and ``cfg`` (a :class:`stlc.loco.mpc.MpcConfig`).
    ``robustness``: signals -> rho of the whole spec; ``step_robustness`` / ``foot_robustness``:
    signals -> the robustness signal of the one-step spec / of the foothold spec (``phi_foot``)."""
    import casadi as ca

    g, c = gait, cfg
    N, S = c.knots, c.steps
    w = g.w
    ops = casadi_ops()
    nz = S + S * N * 2
    z = ca.SX.sym("z", nz)
    P = ca.SX.sym("P", PARAMS.size)
    par = PARAMS.unpack(P)
    x0, t_step0, side0, foot0, ref = par["x0"], par["t_step"], par["side"], par["foot"], par["ref"]
    # an observed push (StlMpc._disturbance): acceleration a, assumed to act for tau more seconds
    push_a, push_tau = par["push_a"], par["push_tau"]
    if c.lateral_ref not in ("energy", "velocity"):
        raise ValueError(f"MpcConfig.lateral_ref must be 'energy' or 'velocity', got {c.lateral_ref!r}")
    if c.push_persist > g.T_min / N:
        raise ValueError(f"push_persist {c.push_persist} s must not exceed T_min / knots = {g.T_min / N:g} s "
                         "(the model integrates the push over the current step and the next one's first knot)")
    T = [z[j] for j in range(S)]
    U = ca.reshape(z[S:], 2, S * N)  # column j*N+k is u_{j,k}
    collision = SwingCollisionRows(g, c, T, t_step0)   # g_list holds None for a learned-clearance row

    # the signals of specs/loco/signals.stl, in their declared order (sample() fills each)
    sig = {n: [] for n in signal_names()}

    tracking = 0

    kf_index = []   # the samples right after a predicted touchdown

    def sample(X, foot, side, ts, kf):
        nonlocal tracking
        if kf:
            # keyframe states near the nominal gait's (a reference where the spec is indifferent):
            # the sagittal velocity at touchdown, not sigma_x, which is blind to its sign (a probe
            # kept walking backwards after a backward push at the nominal |v|); laterally sigma_y
            # or, with MpcConfig.lateral_ref = "velocity", the signed velocity towards the stance foot
            lateral = side * X[3] if c.lateral_ref == "velocity" else orbital_energy(X[1], X[3], w)
            tracking += (X[2] - ref[0]) ** 2 + (lateral - ref[1]) ** 2
        sig["com_x"].append(foot[0] + X[0]); sig["com_y"].append(foot[1] + X[1])
        sig["com_vx"].append(X[2]); sig["com_vy"].append(X[3])
        sig["foot_x"].append(foot[0]); sig["foot_y"].append(foot[1])
        sig["stance"].append(side)
        sig["swing_x"].append(foot[0] + X[4]); sig["swing_y"].append(foot[1] + X[5])
        sig["t_step"].append(ts)
        if kf:
            kf_index.append(len(sig["keyframe"]))
        # the flag of the i-th keyframe (i = 1..S): 1 when due (i <= the parameter "due"), else 0
        sig["keyframe"].append(ca.if_else(len(kf_index) <= par["due"], 1.0, 0.0) if kf else 0.0)
        sig["sigma_x"].append(orbital_energy(X[0], X[2], w)); sig["sigma_y"].append(orbital_energy(X[1], X[3], w))
        sig["pelvis_z"].append(g.H + g.pelvis_offset)

    g_list, lbg, ubg, tags = [], [], [], []

    def con(expr, lo, hi, tag):
        # tag = (step, kind, knot): lets the warm start shift multipliers across a touchdown
        g_list.append(expr); lbg.append(lo); ubg.append(hi); tags.append(tag)

    X = x0
    foot = foot0
    side = side0
    effort = 0
    footholds, coms = [], []
    elapsed = 0    # time from now to the current knot
    for j in range(S):
        dtj = T[j] / N
        t_base = t_step0 if j == 0 else 0
        if j > 0:
            # CoM reach right after touchdown. Along a LIPM orbit (p^2)'' = 2 p'^2 + 2 w^2 p^2 >= 0,
            # so |p|^2 is convex in time and its maximum over a step is at one of its two ends:
            # checking the ends is exact for the model, no need for every knot.
            con(X[0] ** 2 + X[1] ** 2, -ca.inf, c.reach_mpc ** 2, (j, "reach0", 0))
        for k in range(N + 1):
            sample(X, foot, side, t_base + k * dtj, kf=(k == 0 and j > 0))
            coms.append(ca.vertcat(foot[0] + X[0], foot[1] + X[1]))
            if k == N:
                break
            X_start = X
            u = U[:, j * N + k]
            effort += ca.sumsqr(u) * dtj
            if j == 0 or (j == 1 and k == 0):
                # the part of this knot still under the push, then the rest (identity when tau = 0).
                # Only these knots can be: every later knot starts after T_1 + T_min / N >= tau.
                h = ca.fmin(ca.fmax(push_tau - elapsed, 0), dtj)
                X = flow(X, u, w, h, accel=(push_a[0], push_a[1]), ops=ops)
                X = flow(X, u, w, dtj - h, ops=ops)
            else:
                X = flow(X, u, w, dtj, ops=ops)
            elapsed = elapsed + dtj
            collision.add(con, X_start, X, side, j, k, dtj)
        con(X[0] ** 2 + X[1] ** 2, -ca.inf, c.reach_mpc ** 2, (j, "reachN", 0))
        # foothold: kinematic box
        q = -side * X[5]
        con(X[4], -g.step_max_x, g.step_max_x, (j, "box_x", 0))
        con(q, -g.cross_max if c.allow_cross else g.width_min, g.width_max, (j, "box_q", 0))
        footholds.append(ca.vertcat(foot[0] + X[4], foot[1] + X[5]))
        foot = ca.vertcat(foot[0] + X[4], foot[1] + X[5])
        X = reset(X, ops=ops)
        side = -side
    con(X[0] ** 2 + X[1] ** 2, -ca.inf, c.reach_mpc ** 2, (S, "reach0", 0))
    sample(X, foot, side, 0, kf=True)
    coms.append(ca.vertcat(foot[0] + X[0], foot[1] + X[1]))

    missing = [n for n, v in sig.items() if len(v) != len(sig["keyframe"])]
    if missing:
        raise ValueError(f"the MPC does not compute the spec signal(s) {', '.join(missing)} of signals.stl")
    signals = {n: ca.vertcat(*v) for n, v in sig.items()}
    rho = robustness(signals)

    def softplus(r):
        """softplus(-k r) / k (k = softplus_k), written so that it never overflows"""
        x = -c.softplus_k * r
        return (ca.fmax(x, 0) + ca.log(1 + ca.exp(-ca.fabs(x)))) / c.softplus_k

    # early recovery: the compiled robustness *signal* of the one-step spec (phi_step: a keyframe
    # in the region), read at the keyframe samples; violations are penalised softly (softplus)
    early = 0
    if step_robustness is not None and c.w_step > 0:
        rho_step = step_robustness(signals)
        early = sum(softplus(rho_step[i]) for i in kf_index)
    # the footholds (the samples right after a touchdown) on the treadmill, weighted by a parameter
    off_treadmill = 0
    if foot_robustness is not None:
        rho_foot = foot_robustness(signals)
        off_treadmill = sum(softplus(rho_foot[i]) for i in kf_index)
    rho_index = len(g_list)
    con(rho, c.rho_min, ca.inf, (-1, "rho", 0))
    # multiplier map for a touchdown: new constraint (j, kind, k) takes the old (j + 1, kind, k)
    index = {t: i for i, t in enumerate(tags)}
    shift = []
    for i, (j, kind, k) in enumerate(tags):
        if j < 0:
            shift.append(i)
        else:
            src = (min(j + 1, S - 1 if kind != "reach0" else S), kind, k)
            shift.append(index.get(src, i))
    shift_g = np.array(shift, dtype=int)

    dur = [t_step0 + T[0]] + T[1:]
    J = (c.w_u * effort + c.w_T * sum((d - g.T) ** 2 for d in dur) + c.w_ref * tracking
         + c.w_step * early - par["rho_w"] * rho + par["foot_w"] * off_treadmill)

    g_vec, custom = collision.finish(z, P, J, g_list)
    nlp = {"x": z, "p": P, "f": J, "g": g_vec}
    solvers, codegen_paths = build_solvers(nlp, c, nz, len(g_list), custom)
    return MpcNlp(
        nlp=nlp, solvers=solvers, codegen_paths=codegen_paths, lbg=np.array(lbg, dtype=float),
        ubg=np.array(ubg, dtype=float), nz=nz, ng=len(g_list), N=N, S=S, rho_index=rho_index, shift_g=shift_g,
        clear_index=np.array([i for i, t in enumerate(tags) if t[1] == "clear"], dtype=int),
        plan_fn=ca.Function("plan", [z, P], [ca.horzcat(*footholds).T, ca.horzcat(*coms).T, rho]),
        rho_fn=ca.Function("rho", [z, P], [rho]),
        signals_fn=ca.Function("signals", [z, P], [ca.horzcat(*[signals[n] for n in sig])]),
        signal_names=tuple(sig), kf_index=tuple(kf_index))
