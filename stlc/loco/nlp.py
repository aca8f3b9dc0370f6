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
keyframe references, and an observed push (acceleration, how long it is assumed to go on; see "Pushes"
in :mod:`stlc.loco.mpc`). Their layout in the parameter vector P is :data:`PARAMS` (one
:class:`ParamLayout`, used where P is packed, :meth:`StlMpc._params`, and where it is read, here).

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
predicted touchdown (the current state is excluded: the plan must recover a gait in the future).

Constraints: rho(phi_loco) >= rho_min (rho_min = 0: correct by construction), footholds in the
kinematic box (|s_x| <= step_max_x, lateral offset on the swing leg's side q = -side s_y in
[-cross_max, width_max]), CoM within ``reach_mpc`` of the stance foot (checked at both ends of each
step, which is exact because |p|^2 is convex in time along a LIPM orbit), and leg
self-collision (below). With ``allow_cross=False`` q >= width_min at every knot instead.

Leg self-collision (``MpcConfig.collision``; crossed-leg steps allowed, ``allow_cross``):

* ``"mlp"`` (issue 13): the learned signed leg-leg clearance of :mod:`stlc.collision` (a tanh MLP,
  smooth) is kept >= ``clearance_min`` (0.02 m, ``specs/loco/collision.stl``) along the whole swing.
  Query, left-stance frame (a right stance mirrors y: side = -1):
  x = (s_x, side s_y, dz, p_x, side p_y, H + pelvis_offset) with s = X[4:6] the swing foot and
  p = X[0:2] the CoM (standing in for the pelvis horizontally), both relative to the stance foot
  (side s_y = -q). The MPC plans the swing foot in the plane; its height is the full model's
  swing profile dz = 16 h s^2 (1 - s)^2, h = ``swing_height`` (0.09 m), at the point's phase s in
  its step (the current step: (t_step + elapsed) / (t_step + T_1), a function of the variable T_1;
  later steps: (k + r) / N). Checked points: on every knot interval ``collision_points`` (4)
  equally spaced interior points and the interval's end knot, 5 per interval, 15 intervals: 75
  points, one constraint per interval, the soft-min of its points' clearances,
  -1/kappa log sum_k exp(-kappa h_k) >= clearance_min (``collision_kappa`` 400 /m: the soft-min is
  below the smallest h_k, by at most log(5)/kappa = 4 mm, so every point keeps the clearance; 15
  rows instead of 75 keep IPOPT's system the size of the ellipse problem's). The swing foot moves with a constant velocity on an interval, so the points lie
  exactly on its path; the CoM between knots is interpolated linearly (its arc over one knot is a
  few cm, and the clearance depends weakly on it). Coverage between the points (a Lipschitz
  margin argument) and its limits: :mod:`stlc.collision.swing`.
  Derivatives: exact, and cheap because of their structure. Each point's clearance is h(x_i(z))
  with a 6-input network h, so its Hessian is J_i^T H_i J_i + sum_m dh/dx_m d2x_{i,m}/dz2
  (J_i = dx_i/dz); the network's gradient and 6 x 6 Hessian are closed forms
  (:mod:`stlc.collision.derivatives`), and the NLP's constraint Jacobian and Hessian of the
  Lagrangian are assembled from them (:func:`stlc.collision.swing.structured_derivatives`: casadi's
  SX differentiation of everything but the network, plus the blocks) and given to IPOPT. casadi's
  own differentiation of the NLP with the network inside pushed each of the ~33 Hessian seed
  directions through all 75 networks (a compiled tick took ~1.4 s).
  Outside the data's domain (dx in +-0.6, dy in [-0.6, 0.25], dz in
  [0, 0.15], pelvis height [0.85, 1.10], pelvis within (0.25, 0.15) of the feet's midpoint) the
  network extrapolates; the footholds' kinematic box keeps dx, dy of the footholds inside it, and
  the swing points between lie on segments between them; a CoM farther than (0.25, 0.15) from the
  feet's midpoint (a large push) is outside the data, where the tanh network saturates smoothly.
* ``"ellipse"``: the conservative analytic stand-in used before the learned model: the swing foot
  stays outside an ellipse around the stance foot, (s_x / a)^2 + (q / b)^2 >= 1, at every knot;
  this keeps it at least min(a, b) from the stance foot, which is more than the simulator's contact
  distance, and forces crossings to pass in front of or behind the stance foot.

Cost: w_u sum_jk |u_jk|^2 T_j / N + w_T sum_j (duration_j - T)^2
      + w_ref sum_keyframes [(v_x - v_des)^2 + (sigma_y - sigma_y,ref)^2]
      + w_step sum_keyframes softplus(-rho(phi_step)) - w_rho rho.
The reference term matters: ``eventually`` rewards only the best keyframe of the horizon, and in a
receding horizon a planner that maximises it alone keeps postponing the good step (a probe walked
in place and fell); a weak pull of every keyframe orbit towards the nominal gait's
(parameters v_des and sigma_y,ref = -w^2 d_apex^2) removes that without touching the spec. The
sagittal reference is the touchdown velocity rather than sigma_x, whose sign-blindness let a probe
settle into walking backwards after a backward push.
The ``phi_step`` term (the compiled robustness signal of ``specs/loco/loco.stl``'s one-step spec,
read at each predicted keyframe) asks every keyframe of the horizon to be back in the region as
early as possible: ``eventually`` over three steps is content with a recovery at the third step,
while the push protocol asks for two.

Solver: FATROP (default) or IPOPT, both with the exact Hessian (with the learned clearance IPOPT
only, given the structured derivatives as its ``jac_g`` / ``hess_lag``: FATROP through casadi takes
none, and differentiates the NLP as a whole), warm-started from the shifted
previous solution (IPOPT also from the shifted multipliers, ``mu_init`` 1e-4; FATROP's multipliers
start cold, ``mu_init`` 0.1, see MpcConfig); the NLP's functions are
compiled to C (``codegen=True``, cached on disk). A solve that fails
(the solver's status, or a non-finite value) is retried (see below), then the shifted previous plan
is used, then the ALIP step.
Every outcome is counted in ``stats``; a command is never NaN.

NaN evaluations: when IPOPT tries a point where a function is not finite (large pushes), casadi
prints "nlp_g failed: NaN detected ..." and IPOPT backtracks. Those lines are counted in
``stats["nan_evals"]`` instead of printed (:class:`CountEvalWarnings`); other output passes through.

"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..collision.swing import clearance_inputs, interval_fractions, leg_clearance_function, structured_derivatives, swing_height
from .codegen import compile_nlp
from .lipm import Gait, casadi_ops, flow, orbital_energy, reset
from .spec import signal_names

__all__ = ["ParamLayout", "PARAMS", "MpcPlan", "MpcNlp", "build_nlp", "solver_options", "CountEvalWarnings",
           "COLLISION_MODELS", "interval_fractions", "swing_height", "clearance_inputs", "leg_clearance_function"]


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
#: sigma_y,ref), an observed push acceleration and how much longer it is assumed to act.
PARAMS = ParamLayout(("x0", 6), ("t_step", 1), ("side", 1), ("foot", 2), ("ref", 2), ("push_a", 2), ("push_tau", 1))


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
    plan_fn: object
    rho_fn: object
    signals_fn: object
    signal_names: tuple


def build_nlp(gait: Gait, cfg, robustness: Callable, step_robustness: Callable | None = None) -> MpcNlp:
    """Build the NLP of the module docstring for ``gait`` and ``cfg`` (a :class:`stlc.loco.mpc.MpcConfig`)."""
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
    if c.push_persist > g.T_min / N:
        raise ValueError(f"push_persist {c.push_persist} s must not exceed T_min / knots = {g.T_min / N:g} s "
                         "(the model integrates the push over the current step and the next one's first knot)")
    T = [z[j] for j in range(S)]
    U = ca.reshape(z[S:], 2, S * N)  # column j*N+k is u_{j,k}
    if c.collision not in COLLISION_MODELS:
        raise ValueError(f"unknown collision model {c.collision!r}: use one of {', '.join(COLLISION_MODELS)}")
    queries = []   # each clearance row's 6-vector queries (g_list holds None in its place)

    # the signals of specs/loco/signals.stl, in their declared order (sample() fills each)
    sig = {n: [] for n in signal_names()}

    tracking = 0

    def sample(X, foot, side, ts, kf):
        nonlocal tracking
        if kf:
            # keyframe states near the nominal gait's (a reference where the spec is indifferent):
            # the sagittal velocity at touchdown, not sigma_x, which is blind to its sign (a probe
            # kept walking backwards after a backward push at the nominal |v|)
            tracking += (X[2] - ref[0]) ** 2 + (orbital_energy(X[1], X[3], w) - ref[1]) ** 2
        sig["com_x"].append(foot[0] + X[0]); sig["com_y"].append(foot[1] + X[1])
        sig["com_vx"].append(X[2]); sig["com_vy"].append(X[3])
        sig["foot_x"].append(foot[0]); sig["foot_y"].append(foot[1])
        sig["stance"].append(side)
        sig["swing_x"].append(foot[0] + X[4]); sig["swing_y"].append(foot[1] + X[5])
        sig["t_step"].append(ts); sig["keyframe"].append(float(kf))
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
            q = -side * X[5]      # lateral swing offset on the swing leg's own side
            if not c.allow_cross:
                con(q, g.width_min, ca.inf, (j, "nocross", k))
            elif c.collision == "ellipse":
                con((X[4] / c.keepout_a) ** 2 + (q / c.keepout_b) ** 2, 1.0, ca.inf, (j, "keepout", k))
            else:
                # the learned leg clearance along this knot interval: collision_points interior
                # points and the knot at its end (see "Leg self-collision" in the module docstring)
                group = []
                for r in interval_fractions(c.collision_points):
                    if j == 0:   # phase in the current step: t_step0 already spent, T_1 to go
                        phase = (t_step0 + (k + r) * dtj) / (t_step0 + T[0])
                    else:
                        phase = (k + r) / N
                    group.append(clearance_inputs(X_start, X, r, side, phase, g, c))
                queries.append(group)      # one row: the soft-min of the interval's points
                con(None, c.clearance_min, ca.inf, (j, "clear", k))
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
    # early recovery: the compiled robustness *signal* of the one-step spec (phi_step: a keyframe
    # in the region), read at the keyframe samples; violations are penalised softly (softplus)
    early = 0
    if step_robustness is not None and c.w_step > 0:
        rho_step = step_robustness(signals)
        kf_idx = [i for i, v in enumerate(sig["keyframe"]) if isinstance(v, float) and v > 0.5]
        ks = c.softplus_k
        for i in kf_idx:
            x = -ks * rho_step[i]
            # softplus(x) = log(1 + e^x), written so that it never overflows
            early += (ca.fmax(x, 0) + ca.log(1 + ca.exp(-ca.fabs(x)))) / ks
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
         + c.w_step * early - c.w_rho * rho)

    custom = {}
    if queries:
        # the network in the clearance rows; the exact constraint Jacobian and Hessian assembled from
        # its closed-form 6 x 6 blocks (stlc.collision.swing), handed to IPOPT
        g_vec, jac_g, hess_lag = structured_derivatives(z, P, J, g_list, queries, c.collision_kappa)
        custom = {"jac_g": jac_g, "hess_lag": hess_lag}
    else:
        g_vec = ca.vertcat(*g_list)
    nlp = {"x": z, "p": P, "f": J, "g": g_vec}
    solvers, codegen_paths = {}, {}
    names = [c.solver] + ([c.backup_solver] if c.backup_solver else [])
    if custom:
        # FATROP (through casadi) takes no user derivatives: with the learned clearance the
        # solver is IPOPT, once (a retry with the same solver would repeat the same iterations)
        names = ["ipopt"]
    for name in dict.fromkeys(names):
        opts = solver_options(name, c, nz, len(g_list))
        solver = ca.nlpsol("stl_mpc_" + name, name, nlp, {**opts, **custom})
        if c.codegen:
            so = compile_nlp(solver, given_functions=bool(custom))
            if so is not None:
                # the same NLP, its functions (exact gradients, Jacobian, Hessian) as compiled C
                # (the library holds the custom nlp_jac_g / nlp_hess_l under their names)
                solver = ca.nlpsol("stl_mpc_" + name, name, so, opts)
                codegen_paths[name] = so
        solvers[name] = solver
    for name in dict.fromkeys([c.solver] + ([c.backup_solver] if c.backup_solver else [])):
        solvers.setdefault(name, solvers["ipopt"])
        if "ipopt" in codegen_paths:
            codegen_paths.setdefault(name, codegen_paths["ipopt"])
    return MpcNlp(
        nlp=nlp, solvers=solvers, codegen_paths=codegen_paths, lbg=np.array(lbg, dtype=float),
        ubg=np.array(ubg, dtype=float), nz=nz, ng=len(g_list), N=N, S=S, rho_index=rho_index, shift_g=shift_g,
        plan_fn=ca.Function("plan", [z, P], [ca.horzcat(*footholds).T, ca.horzcat(*coms).T, rho]),
        rho_fn=ca.Function("rho", [z, P], [rho]),
        signals_fn=ca.Function("signals", [z, P], [ca.horzcat(*[signals[n] for n in sig])]),
        signal_names=tuple(sig))


#: the leg self-collision constraints of a crossing plan (``MpcConfig.collision``)
COLLISION_MODELS = ("mlp", "ellipse")


def solver_options(name: str, cfg, nz: int, ng: int) -> dict:
    """The casadi ``nlpsol`` options of solver ``name`` for the NLP with nz variables and ng constraints."""
    c = cfg
    if name == "fatrop":
        # FATROP on the NLP as one dense stage (no dynamics: single shooting): its Riccati
        # recursion degenerates to one dense KKT solve with BLASFEO, much cheaper per iteration
        # than IPOPT + MUMPS on a problem this small (0.3 vs 0.8 ms in a probe).
        return {
            "print_time": False,
            "structure_detection": "manual", "N": 1, "nx": [0, 0], "nu": [nz, 0], "ng": [ng, 0],
            "fatrop.print_level": 0,
            "fatrop.mu_init": c.mu_init,
            "fatrop.tol": c.tol,
            "fatrop.tol_acceptable": 10 * c.tol,
            "fatrop.max_iter": c.max_iter,
            **({"fatrop.bound_push": c.bound_push} if c.bound_push else {}),
        }
    if name == "ipopt":
        return {
            "print_time": False,
            "ipopt.print_level": 0,
            "ipopt.sb": "yes",
            "ipopt.mu_init": 1e-4,
            "ipopt.warm_start_init_point": "yes",
            "ipopt.warm_start_bound_push": 1e-6,
            "ipopt.warm_start_mult_bound_push": 1e-6,
            "ipopt.warm_start_slack_bound_push": 1e-6,
            "ipopt.tol": c.tol,
            "ipopt.acceptable_tol": 10 * c.tol,
            "ipopt.acceptable_iter": 2,
            "ipopt.max_iter": c.max_iter,
            "ipopt.hessian_approximation": "exact",
        }
    raise ValueError(f"unknown solver {name!r}: use 'fatrop' or 'ipopt'")


class CountEvalWarnings:
    """Route casadi's evaluation warnings ("nlp_g failed: NaN detected for output g ...") during a
    solve into ``stats["nan_evals"]`` instead of stderr. IPOPT treats such an evaluation as a failed
    trial point and backtracks, so they are not errors, but they cluttered ``stlc walk``'s output.
    casadi writes its messages through Python's ``sys.stderr`` in pieces; they are collected into
    lines, the NaN/Inf warnings counted and any other line passed on unchanged."""

    def __init__(self, stats: dict):
        self.stats = stats

    def write(self, text: str) -> int:
        self._buf += text
        while "\n" in self._buf:
            line, self._buf = self._buf.split("\n", 1)
            self._line(line + "\n")
        return len(text)

    def _line(self, line: str) -> None:
        if "NaN detected" in line or "Inf detected" in line:
            self.stats["nan_evals"] = self.stats.get("nan_evals", 0) + 1
        else:
            self._stderr.write(line)

    def flush(self) -> None:
        pass

    def __enter__(self):
        import sys

        self._stderr, self._buf = sys.stderr, ""
        sys.stderr = self
        return self

    def __exit__(self, *exc):
        import sys

        sys.stderr = self._stderr
        if self._buf:
            self._line(self._buf)
        return False
