"""The STL-MPC (Gu et al.): three walking steps of the enhanced LIPM, step durations as decision
variables, cost = control effort - robustness of ``phi_loco``, constraint ``rho >= 0``.

Decision variables (single shooting: the LIPM flow is exact, so the knot states are closed-form
functions of the durations and the inputs and need not be variables)::

    z = [T_1, T_2, T_3, u_{1,0..N-1}, u_{2,0..N-1}, u_{3,0..N-1}]      (3 + 6N numbers)

``T_1`` is the time left in the current step (its bounds follow from the time already spent in
it: T_1 in [max(T_min - t_step, dt_min), T_max - t_step]), T_2, T_3 in [T_min, T_max]; u_{j,k} is the
swing-foot velocity, constant over the k-th of N equal knots of step j, |u| <= u_max per axis.
Parameters (set per tick, the problem is built once): the reduced state
x0 = [p, v, s] in the stance-foot frame, t_step, the stance side, the stance foot in world xy, the
keyframe references, and an observed push (acceleration, how long it is assumed to go on; see "Pushes").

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
self-collision. Crossed-leg steps are allowed (``allow_cross``) with a conservative analytic
stand-in for the learned collision network: the swing foot stays outside an ellipse around the
stance foot, (s_x / a)^2 + (q / b)^2 >= 1, at every knot; this keeps it at least min(a, b) from the
stance foot, which is more than the simulator's contact distance, and forces crossings to pass in
front of or behind the stance foot. With ``allow_cross=False`` q >= width_min at every knot.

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

Solver: FATROP (default) or IPOPT, both with the exact Hessian, warm-started from the shifted
previous solution (IPOPT also from the shifted multipliers, ``mu_init`` 1e-4; FATROP's multipliers
start cold, ``mu_init`` 0.1, see MpcConfig); the NLP's functions are
compiled to C (``codegen=True``, cached on disk). A solve that fails
(the solver's status, or a non-finite value) is retried (see below), then the shifted previous plan
is used, then the ALIP step.
Every outcome is counted in ``stats``; a command is never NaN.

Touchdown commitment (``commit_window``, 0.05 s): once the previous tick's plan lands the swing foot
within ``commit_window``, the new plan may keep or advance that touchdown but not postpone it
(ubx of T_1 = the previous plan's remaining time). A swing leg in its last tens of milliseconds is
committed anyway, and without it a push overlapping the nominal touchdown made every tick re-plan a
slightly later touchdown that slid past the end of the push.

Pushes (``disturbance_accel``, ``push_persist``): the model is exact for the reduced plant and close for
Cassie, so the CoM velocity observed at a tick against the one predicted from the previous tick reveals
an external acceleration (:meth:`StlMpc._disturbance`: a = (v_meas - v_pred) w / sinh(w h) for a
constant a over the interval h, also across a touchdown). Above ``disturbance_accel`` it is a push, and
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
a rule.

NaN evaluations: when IPOPT tries a point where a function is not finite (large pushes), casadi
prints "nlp_g failed: NaN detected ..." and IPOPT backtracks. Those lines are counted in
``stats["nan_evals"]`` instead of printed (``_CountEvalWarnings``); other output passes through.

The attempts of one tick, in order: FATROP with rho >= 0 ("solved"), IPOPT with rho >= 0
("solved_backup"; FATROP cannot warm-start multipliers and occasionally fails where IPOPT does not),
IPOPT with the robustness constraint released ("relaxed": the spec is infeasible from this state
within the horizon, e.g. right after a large push; the plan still maximises rho), the shifted previous
plan ("fallback_shift"), the ALIP step ("fallback_alip").
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from .alip import AlipFootPlacement, FootCommand
from .lipm import NUMPY, Gait, apex_of_gait, casadi_ops, flow, orbital_energy, reset

__all__ = ["MpcConfig", "StlMpc", "MpcPlan", "spec_robustness", "compile_nlp"]


def compile_nlp(solver, flags: tuple = ("-O1",)) -> Optional[str]:
    """Generate C for the solver's NLP functions and compile it to a shared library, cached by the
    hash of the source under ``$STLC_CACHE_DIR`` (default ``~/.cache/stlc``). Returns the library's
    path, or None when no C compiler works (the caller then keeps the SX virtual machine).

    Why: the exact Hessian of the robustness dominates a tick in the SX VM (~0.7 ms per evaluation in
    a probe, ~0.03 ms compiled); compiling costs minutes on a cold cache, hence the cache.
    A cold compile says so on stderr (what, where the cache is, a heartbeat every 30 s, the time it
    took): without that a first ``stlc walk --controller stl-mpc`` is silent for minutes.
    """
    import hashlib
    import os
    import shutil
    import subprocess
    import tempfile

    cc = shutil.which(os.environ.get("CC", "gcc")) or shutil.which("cc")
    if cc is None:
        return None
    cache = os.path.expanduser(os.environ.get("STLC_CACHE_DIR", "~/.cache/stlc"))
    with tempfile.TemporaryDirectory() as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)  # generate_dependencies writes into the working directory
            solver.generate_dependencies("stl_mpc_nlp.c")
        finally:
            os.chdir(cwd)
        src = os.path.join(tmp, "stl_mpc_nlp.c")
        digest = hashlib.sha256(open(src, "rb").read() + " ".join(flags).encode()).hexdigest()[:16]
        so = os.path.join(cache, f"stl_mpc_{digest}.so")
        if os.path.exists(so):
            return so
        try:
            os.makedirs(cache, exist_ok=True)
        except OSError as exc:
            _say(f"cannot create the STL-MPC cache {cache} ({exc.strerror}); set STLC_CACHE_DIR to a writable "
                 "directory. Using the slower casadi virtual machine instead")
            return None
        tmp_so = os.path.join(tmp, "out.so")
        size_mb = os.path.getsize(src) / 1e6
        _say(f"compiling the STL-MPC's NLP ({getattr(solver, 'name', lambda: 'nlp')()}, {size_mb:.0f} MB of C) "
             f"with {os.path.basename(cc)} {' '.join(flags)}: first run only, about 0.5-2 min per solver "
             f"(2 solvers) on one core; cached in {cache} (STLC_CACHE_DIR)")
        t0 = time.perf_counter()
        proc = None
        try:
            proc = subprocess.Popen([cc, *flags, "-fPIC", "-shared", src, "-o", tmp_so, "-lm"],
                                    stdout=subprocess.DEVNULL, stderr=subprocess.PIPE)
            while True:
                try:
                    _, err = proc.communicate(timeout=30.0)
                    break
                except subprocess.TimeoutExpired:
                    elapsed = time.perf_counter() - t0
                    if elapsed > 1200:
                        proc.kill()
                        proc.communicate()
                        raise subprocess.TimeoutExpired(cc, 1200) from None
                    _say(f"  ... still compiling ({elapsed:.0f} s)")
            if proc.returncode != 0:
                raise subprocess.CalledProcessError(proc.returncode, cc, stderr=err)
        except (OSError, subprocess.SubprocessError) as exc:
            _say(f"compiling the STL-MPC's NLP failed ({type(exc).__name__}); using the slower casadi "
                 "virtual machine instead")
            return None
        finally:
            if proc is not None and proc.poll() is None:  # interrupted: do not leave the compiler running
                proc.kill()
                proc.wait()
        _say(f"  compiled in {time.perf_counter() - t0:.0f} s: {so}")
        # atomic publish: concurrent workers may compile the same library
        part = so + f".{os.getpid()}.part"
        shutil.copyfile(tmp_so, part)
        os.replace(part, so)
        return so


def _say(message: str) -> None:
    """A progress line on stderr (never stdout: ``--json`` output stays clean)."""
    import sys

    print(f"stlc: {message}", file=sys.stderr, flush=True)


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
    # soft penalty on each predicted keyframe outside phi_step (early recovery). Off by default: with
    # w_step = 1 a probe fell on 230-250 N sagittal pushes that the default recovers.
    w_step: float = 0.0
    softplus_k: float = 20.0       # sharpness of that penalty [s/m]
    step_spec_name: str = "phi_step"
    allow_cross: bool = True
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
    semantics: str = "lse:50"      # or "standard"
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
    tol: float = 1e-4              # KKT tolerance; a 50 Hz plan gains nothing from more digits
    spec_name: str = "phi_loco"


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


def spec_robustness(doc, spec_name: str, semantics: str, signal: bool = False) -> Callable:
    """A builder signals -> casadi rho at the first sample (or, with ``signal``, at every sample),
    from the compiled ``.stl`` files."""
    import stlc

    if semantics == "standard":
        sem = stlc.Standard()
    elif semantics.startswith("lse:"):
        sem = stlc.LogSumExp(float(semantics.split(":", 1)[1]))
    else:
        raise ValueError(f"unknown semantics {semantics!r}: use 'standard' or 'lse:<k>'")

    def build(signals: dict):
        rho = doc.robustness(spec_name, signals, 1.0, semantics=sem, backend="casadi")
        return rho if signal else rho[0]

    return build


class _CountEvalWarnings:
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


class StlMpc:
    """The STL-MPC controller: ``__call__(state) -> FootCommand`` on a reduced state
    (:class:`stlc.loco.reduced_sim.ReducedState`)."""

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
                from .reduced_sim import load_loco_spec

                doc = load_loco_spec(self.gait)
            robustness = spec_robustness(doc, self.cfg.spec_name, self.cfg.semantics)
            if step_robustness is None and self.cfg.step_spec_name:
                step_robustness = spec_robustness(doc, self.cfg.step_spec_name, self.cfg.semantics, signal=True)
        self.doc = doc    # None with a caller's robustness: then no plan comparison under a push
        self._build(robustness, step_robustness)
        self.fallback = AlipFootPlacement(self.gait, control_dt)
        self.reset()

    # ------------------------------------------------------------------ problem construction
    def _build(self, robustness: Callable, step_robustness: Callable | None = None) -> None:
        import casadi as ca

        g, c = self.gait, self.cfg
        N, S = c.knots, c.steps
        w = g.w
        ops = casadi_ops()
        nz = S + S * N * 2
        self._nz_pending = nz
        z = ca.SX.sym("z", nz)
        P = ca.SX.sym("P", 15)
        x0, t_step0, side0, foot0, ref = P[0:6], P[6], P[7], P[8:10], P[10:12]
        # an observed push (_disturbance): acceleration a, assumed to act for tau more seconds
        push_a, push_tau = P[12:14], P[14]
        if c.push_persist > g.T_min / N:
            raise ValueError(f"push_persist {c.push_persist} s must not exceed T_min / knots = {g.T_min / N:g} s "
                             "(the model integrates the push over the current step and the next one's first knot)")
        T = [z[j] for j in range(S)]
        U = ca.reshape(z[S:], 2, S * N)  # column j*N+k is u_{j,k}

        sig = {n: [] for n in ("com_x", "com_y", "com_vx", "com_vy", "foot_x", "foot_y", "stance", "swing_x",
                               "swing_y", "t_step", "keyframe", "sigma_x", "sigma_y", "pelvis_z")}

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
                if c.allow_cross:
                    con((X[4] / c.keepout_a) ** 2 + (q / c.keepout_b) ** 2, 1.0, ca.inf, (j, "keepout", k))
                else:
                    con(q, g.width_min, ca.inf, (j, "nocross", k))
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
        self._rho_index = len(g_list)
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
        self._shift_g = np.array(shift, dtype=int)

        dur = [t_step0 + T[0]] + T[1:]
        J = (c.w_u * effort + c.w_T * sum((d - g.T) ** 2 for d in dur) + c.w_ref * tracking
             + c.w_step * early - c.w_rho * rho)

        nlp = {"x": z, "p": P, "f": J, "g": ca.vertcat(*g_list)}
        self.nlp = nlp
        self.solvers = {}
        self.codegen_paths = {}
        for name in dict.fromkeys([c.solver] + ([c.backup_solver] if c.backup_solver else [])):
            opts = self._solver_options(name, len(g_list))
            solver = ca.nlpsol("stl_mpc_" + name, name, nlp, opts)
            if c.codegen:
                so = compile_nlp(solver)
                if so is not None:
                    # the same NLP, its functions (exact gradients, Jacobian, Hessian) as compiled C
                    solver = ca.nlpsol("stl_mpc_" + name, name, so, opts)
                    self.codegen_paths[name] = so
            self.solvers[name] = solver
        self.solver = self.solvers[c.solver]
        self.codegen_path = self.codegen_paths.get(c.solver)
        self._lbg = np.array(lbg, dtype=float)
        self._ubg = np.array(ubg, dtype=float)
        self._nz, self._ng = nz, len(g_list)
        self._N, self._S = N, S
        self._plan_fn = ca.Function("plan", [z, P], [ca.horzcat(*footholds).T, ca.horzcat(*coms).T, rho])
        self._rho_fn = ca.Function("rho", [z, P], [rho])
        self._signals_fn = ca.Function("signals", [z, P], [ca.horzcat(*[signals[n] for n in sig])])
        self.signal_names = tuple(sig)

    def _solver_options(self, name: str, ng: int) -> dict:
        c = self.cfg
        if name == "fatrop":
            # FATROP on the NLP as one dense stage (no dynamics: single shooting): its Riccati
            # recursion degenerates to one dense KKT solve with BLASFEO, much cheaper per iteration
            # than IPOPT + MUMPS on a problem this small (0.3 vs 0.8 ms in a probe).
            return {
                "print_time": False,
                "structure_detection": "manual", "N": 1, "nx": [0, 0], "nu": [self._nz_pending, 0], "ng": [ng, 0],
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

    # ------------------------------------------------------------------ runtime
    def reset(self) -> None:
        self.stats = {"ticks": 0, "solved": 0, "solved_backup": 0, "relaxed": 0, "fallback_shift": 0, "fallback_alip": 0,
                      "nan_evals": 0, "disturbed": 0, "kept_touchdown": 0, "solve_times": [], "solve_cpu_times": [], "iterations": []}
        self._z = None
        self._lam_g = None
        self._lam_x = None
        self._last_plan: Optional[MpcPlan] = None
        self._last_side = None
        self._last_t = None
        self._last_obs = None

    def _params(self, state, push: Optional[np.ndarray] = None) -> np.ndarray:
        v_apex, d_apex = apex_of_gait(self.gait)
        ref = [self.gait.v_des, -(self.gait.w * d_apex) ** 2]
        a = np.zeros(2) if push is None else push
        tau = 0.0 if push is None else self.cfg.push_persist
        return np.concatenate([state.p, state.v, state.s, [state.t_step, float(state.side)], state.foot, ref, a, [tau]])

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
        g = self.gait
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
        model's prediction from the previous observation, or None when it is below
        ``disturbance_accel``. With a constant a over the interval h the LIPM gives
        v_meas - v_pred = a sinh(w h) / w (:func:`stlc.loco.lipm.flow` with ``accel``), so
        a = (v_meas - v_pred) w / sinh(w h). The CoM flow does not depend on the swing input.

        Across a touchdown (the side changed) the prediction flows about the old stance foot up to the
        touchdown (h1 = t - t_step - t_last), moves the pivot to the new foot (world CoM and velocity are
        continuous), and flows h2 = t_step about it. The push's share of the velocity is still
        a sinh(w (h1 + h2)) / w: the deviation from the unpushed orbit obeys the same linear equation
        d'' = w^2 d + a whatever the pivot, so the formula holds with h = h1 + h2. Without this the
        first tick of a stance that starts under a push planned as if the push were over."""
        last = self._last_obs
        self._last_obs = (state.t, state.side, np.array(state.p, float), np.array(state.v, float),
                          np.array(state.foot, float))
        thr = self.cfg.disturbance_accel
        if (thr <= 0 or last is None or state.t - last[0] <= 1e-9
                or state.t_step < self.cfg.disturbance_settle):
            return None
        t_last, side_last, p_last, v_last, foot_last = last
        w = self.gait.w
        x = np.concatenate([p_last, v_last, [0.0, 0.0]])
        if side_last == state.side:
            x = flow(x, (0.0, 0.0), w, state.t - t_last, ops=NUMPY)
        else:
            h1 = state.t - state.t_step - t_last
            if h1 < -1e-9:   # more than one touchdown since the last observation: no prediction
                return None
            x = np.array(flow(x, (0.0, 0.0), w, max(h1, 0.0), ops=NUMPY), dtype=float)
            x[0:2] += foot_last - np.asarray(state.foot, float)   # the pivot moves to the new foot
            x = flow(x, (0.0, 0.0), w, state.t_step, ops=NUMPY)
        h = state.t - t_last
        a = (np.asarray(state.v, float) - x[2:4]) * w / math.sinh(w * h)
        return a if float(np.hypot(*a)) > thr else None

    def solve(self, state) -> MpcPlan:
        """Solve once for ``state`` (see the module docstring for the fall-back chain and the
        touchdown commitment)."""
        c = self.cfg
        push = self._disturbance(state)
        pushed = push is not None
        P = self._params(state, push)
        lbx, ubx = self._bounds(state.t_step)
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
        found = self._solve_nlp(P, z0, lbx, ubx, committed)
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
        if found is None:
            return None
        plan, lam_g, lam_x = found
        self.stats[plan.status] += 1
        self.stats["iterations"].append(plan.iterations)
        self._z = plan.z
        self._lam_g, self._lam_x = lam_g, lam_x
        return plan

    def _solve_nlp(self, P, z0, lbx, ubx, committed: bool):
        """The attempts of one solve (module docstring); returns (plan, lam_g, lam_x) or None."""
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
        attempts = [("solved", c.solver, c.rho_min)]
        if c.backup_solver:
            attempts.append(("solved_backup", c.backup_solver, c.rho_min))
        attempts.append(("relaxed", c.backup_solver or c.solver, -np.inf))
        for attempt, name, rho_lo in attempts:
            solver = self.solvers[name]
            lbg = self._lbg.copy()
            lbg[self._rho_index] = rho_lo
            args = dict(x0=z0, p=P, lbx=lbx, ubx=ubx, lbg=lbg, ubg=self._ubg)
            if self._lam_g is not None:
                args["lam_g0"] = self._lam_g
                args["lam_x0"] = self._lam_x
            try:
                with _CountEvalWarnings(self.stats):
                    out = solver(**args)
            except RuntimeError:  # casadi raises on evaluation errors (e.g. NaN in a function)
                continue
            st = solver.stats()
            zs = np.asarray(out["x"]).ravel()
            ok = bool(st.get("success", False)) or st.get("return_status") in ("Solved_To_Acceptable_Level",)
            if ok and np.all(np.isfinite(zs)):
                status, sol = attempt, (zs, out, st)
                break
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
                       iterations=int(st.get("iter_count", 0)), params=P)
        return plan, lam_g, lam_x

    def _recovery_time(self, plan: MpcPlan, state) -> float:
        """Predicted time from now to the plan's first keyframe that satisfies ``phi_step``, by the
        exact numpy monitor on the plan's knots (+inf if none does)."""
        sig = self.plan_signals(plan, state)
        rho = np.asarray(self.doc.robustness(self.cfg.step_spec_name, sig, 1.0), dtype=float)
        touchdowns = np.cumsum(plan.durations)
        for i, k in enumerate(np.flatnonzero(sig["keyframe"] > 0.5)):
            if rho[k] >= 0:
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
