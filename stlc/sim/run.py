"""The closed loop: Cassie + whole-body controller (2 kHz) + a planner (30 Hz), pushes, falls, traces.

Timeline of a run (all simulated time):
  [0, settle)            double support; the home keyframe has unloaded springs, so the robot first
                         sinks (pelvis 1.006 m -> ~0.92 m) while the WBC holds the CoM over the feet.
  [settle, settle+shift) double support lean: a rest-to-rest quintic moves the CoM ~2 cm toward the
                         right foot.
  launch (<= 0.6 s)      double support: the CoM falls toward the midline as a LIP about a centre of
                         pressure on the right foot; the lean was chosen by orbital energy so that it
                         reaches the midline with the periodic orbit's lateral velocity
                         v1 = (W/2) l tanh(l T/2), i.e. the first left stance starts on the orbit ALIP expects.
  walking (``duration``) the right foot lifts first; the planner is called at ``rate_hz``;
                         the swing foot follows a min-jerk path to ``plan.footholds[0]`` with a
                         clearance bump, and touchdown is declared from the swing foot's *normal contact
                         force* (> ``touchdown_force`` after half the planned step), never from the clock:
                         if the foot is late it keeps descending.
Fall: pelvis below ``fall_height``, pelvis tilt above ``fall_tilt``, or any non-foot geom on the floor.
Leg-leg contacts are counted (the push protocol counts them as a failure).

The trace is sampled every ``trace_dt`` (uniform) from the start of walking; its column names are the
single source :data:`TRACE_SIGNALS` (documented in README_sim.md); :func:`check_trace` hands it to the
language core's numpy monitor when that is available.
"""
from __future__ import annotations

import csv
import math
import os
import time as _time
from dataclasses import dataclass, field
from typing import Optional

import numpy as np

from .planner import GRAVITY, ALIPPlanner, Plan, ReducedState

__all__ = ["TRACE_SIGNALS", "EXTRA_SIGNALS", "Push", "SimConfig", "RunResult", "simulate", "SimulationUnstable",
           "check_trace", "write_trace_csv", "make_planner", "DEFAULT_SPEC_FILE", "DEFAULT_SPEC_NAME"]

#: Signals the locomotion specs may name (one place; README_sim.md documents units and meaning).
TRACE_SIGNALS = ("com_x", "com_y", "com_vx", "com_vy", "foot_x", "foot_y", "stance", "swing_x", "swing_y",
                 "t_step", "keyframe", "sigma_x", "sigma_y", "pelvis_z")
#: Additional diagnostics written to the CSV.
EXTRA_SIGNALS = ("com_z", "contact_left", "contact_right", "target_x", "target_y", "push_fx", "push_fy")

DEFAULT_SPEC_FILE = os.path.join("specs", "loco", "loco.stl")
DEFAULT_SPEC_NAME = "phi_loco"

LEFT, RIGHT = 0, 1


class SimulationUnstable(RuntimeError):
    """MuJoCo reported bad accelerations or the state stopped being finite (never a silent NaN)."""


def _side_sign(side: int) -> int:
    return 1 if side == LEFT else -1


@dataclass(frozen=True)
class Push:
    """A force on the pelvis: ``force`` [N] in direction ``direction_deg`` (0 forward, 90 left), applied
    for ``duration`` [s] starting at stance phase ``phase`` in [0, 1) of the first *left-leg* stance that
    begins at least ``after`` seconds after walking started."""

    force: float
    direction_deg: float
    phase: float = 0.0
    duration: float = 0.1
    after: float = 3.0

    @property
    def impulse(self) -> float:
        return self.force * self.duration

    @staticmethod
    def parse(text: str, after: float = 3.0) -> "Push":
        """``FORCE,DIR_DEG[,PHASE[,DURATION]]``: the same form, meaning and defaults (phase 0, 0.1 s) as
        ``stlc walk --push`` (:func:`stlc.loco.options.parse_push`); raises
        :class:`~stlc.loco.options.OptionError`, a ``ValueError``."""
        from stlc.loco.options import parse_push

        return Push(*parse_push(text), after=after)


@dataclass
class SimConfig:
    """Parameters of one closed-loop run."""

    planner: str = "alip"
    speed: float = 0.0
    duration: float = 10.0  # walking time [s] after settle + shift
    push: Optional[Push] = None
    settle: float = 1.5
    shift: float = 0.6
    com_height: float = 0.80
    period: float = 0.35
    width: float = 0.32
    swing_height: float = 0.09
    qp_every: int = 4  # QP at 500 Hz under the 2 kHz damping layer; 2 = 1 kHz, 1 = 2 kHz
    planner_rate: float = 30.0
    trace_dt: float = 0.01
    touchdown_force: float = 40.0  # [N] swing-foot normal force that declares touchdown
    touchdown_force_late: float = 5.0  # [N] the same once the planned step time has passed
    fall_height: float = 0.55
    fall_tilt: float = 0.7
    stop_on_fall: bool = True
    record_frames: Optional[object] = None  # callable(model, data) per frame time, for video
    frame_dt: float = 1.0 / 30.0
    progress: bool = False
    gains: Optional[object] = None  # stlc.sim.wbc.WbcGains; None: the defaults
    trace_from_start: bool = False  # also record settle + shift (the specs expect walking only)
    pivot: str = "ankle"  # stance-foot point for the planner and the trace: "ankle" or "center"
    record_timing: bool = False  # keep every QP solve time in RunResult.timing
    check_spec: bool = True  # run check_trace on the trace at the end (verdict + robustness)
    monitor: Optional[str] = None  # "online": watch the spec sample by sample while running (stlc.online)
    stop_on_violation: bool = True  # with monitor="online": end the run at the first sure violation
    steps_after: Optional[int] = None  # with a push: stop this many touchdowns after the push ends


@dataclass
class RunResult:
    fell: bool
    fall_time: Optional[float]
    fall_reason: str
    sim_time: float
    wall_time: float
    rtf: float
    steps: list
    trace: dict
    push_time: Optional[float]
    leg_contacts: int
    qp_failures: int
    tracking: dict
    check: dict = field(default_factory=dict)
    config: Optional[SimConfig] = None
    monitor: dict = field(default_factory=dict)  # the online watch's verdict (monitor="online")
    timing: dict = field(default_factory=dict)  # planner_s, qp_s: per-call wall times [s]
    planner_stats: dict = field(default_factory=dict)

    @property
    def recovered(self) -> bool:
        return not self.fell

    def summary(self) -> dict:
        return {
            "fell": self.fell, "fall_time": self.fall_time, "fall_reason": self.fall_reason,
            "sim_time": round(self.sim_time, 4), "wall_time": round(self.wall_time, 3), "rtf": round(self.rtf, 3),
            "rtf_cpu": round(float(self.timing.get("rtf_cpu", float("nan"))), 3),
            "n_steps": len(self.steps), "push_time": self.push_time, "leg_contacts": self.leg_contacts,
            "qp_failures": self.qp_failures, "tracking": self.tracking,
            "verdict": self.check.get("verdict"), "robustness": self.check.get("robustness"),
            "check_note": self.check.get("note"),
            "planner_ms": _stats_ms(self.timing.get("planner_s")),
            "planner_stats": self.planner_stats,
        }


def _stats_ms(a) -> Optional[dict]:
    if a is None or len(a) == 0:
        return None
    a = np.asarray(a) * 1e3
    return {"median": round(float(np.median(a)), 3), "p95": round(float(np.percentile(a, 95)), 3),
            "max": round(float(np.max(a)), 3), "n": int(len(a))}


def make_planner(name: str, speed: float, cfg: SimConfig):
    """Build a planner by name: ``alip`` here; ``stl-mpc`` from ``stlc.loco`` (same interface)."""
    if name == "alip":
        return ALIPPlanner(speed=(speed, 0.0), com_height=cfg.com_height, period=cfg.period, width=cfg.width,
                           rate_hz=cfg.planner_rate)
    if name in ("stl-mpc", "stl_mpc", "stlmpc"):
        from .planner import StlMpcPlanner

        try:
            return StlMpcPlanner(speed=speed, com_height=cfg.com_height, period=cfg.period, width=cfg.width,
                                 rate_hz=cfg.planner_rate)
        except ImportError as exc:
            raise RuntimeError(f"the STL-MPC planner is not available ({exc}); use --planner alip") from exc
    raise ValueError(f"unknown planner {name!r}: choose alip or stl-mpc")


def _quintic(p0, v0, a0, p1, v1, a1, T):
    """Coefficients of the quintic with the given boundary position/velocity/acceleration on [0, T]."""
    A = np.array([[1, 0, 0, 0, 0, 0], [0, 1, 0, 0, 0, 0], [0, 0, 2, 0, 0, 0],
                  [1, T, T**2, T**3, T**4, T**5], [0, 1, 2 * T, 3 * T**2, 4 * T**3, 5 * T**4],
                  [0, 0, 2, 6 * T, 12 * T**2, 20 * T**3]], dtype=float)
    return np.linalg.solve(A, np.array([p0, v0, a0, p1, v1, a1], dtype=float))


def _poly_eval(c, t):
    p = sum(c[i] * t**i for i in range(6))
    v = sum(i * c[i] * t ** (i - 1) for i in range(1, 6))
    a = sum(i * (i - 1) * c[i] * t ** (i - 2) for i in range(2, 6))
    return p, v, a


def _minjerk(s):
    """b(s) = 10 s^3 - 15 s^4 + 6 s^5 and its first two derivatives in s."""
    return (10 * s**3 - 15 * s**4 + 6 * s**5, 30 * s**2 - 60 * s**3 + 30 * s**4, 60 * s - 180 * s**2 + 120 * s**3)


class _SwingRef:
    """Swing-foot reference for both capsule end points.

    Horizontal: p(t) = p0 + (p1 - p0) b(t / (0.85 T)) (min-jerk, arrives a little early so the foot comes
    down vertically), or, when the plan has a ``swing_path``, that path (linear between its knots).  Vertical: z(t) = z0 + (z1 - z0) b(t/T) + h 16 s^2 (1 - s)^2, s = t/T; z1 is a few
    mm below the floor so the foot reaches it by T, and after T the reference keeps descending at
    ``v_down`` until the contact force declares touchdown.
    """

    def __init__(self, ends0: np.ndarray, height: float, z_end: float, v_down: float = 0.3):
        self.p0 = ends0.copy()
        self.h = height
        self.z_end = z_end
        self.v_down = v_down

    def __call__(self, t: float, T: float, target_ends: np.ndarray, path=None, t_abs: float = 0.0, rel=None):
        pos = np.empty((2, 3))
        vel = np.zeros((2, 3))
        acc = np.zeros((2, 3))
        if path is not None and len(path) >= 2 and t_abs < path[-1, 0]:
            # follow the plan's horizontal path (linear between its knots, as the planner's model moves)
            ts = path[:, 0]
            x = np.interp(t_abs, ts, path[:, 1])
            y = np.interp(t_abs, ts, path[:, 2])
            i = min(max(int(np.searchsorted(ts, t_abs)) - 1, 0), len(ts) - 2)
            dtk = max(ts[i + 1] - ts[i], 1e-6)
            vx = (path[i + 1, 1] - path[i, 1]) / dtk
            vy = (path[i + 1, 2] - path[i, 2]) / dtk
            pos[:, 0] = x + rel[:, 0]
            pos[:, 1] = y + rel[:, 1]
            vel[:, 0] = vx
            vel[:, 1] = vy
        else:
            Th = 0.85 * T
            sh = min(max(t / Th, 0.0), 1.0)
            b, db, ddb = _minjerk(sh)
            if sh >= 1.0:
                db = ddb = 0.0
            dxy = target_ends[:, :2] - self.p0[:, :2]
            pos[:, :2] = self.p0[:, :2] + dxy * b
            vel[:, :2] = dxy * db / Th
            acc[:, :2] = dxy * ddb / Th**2
        s = min(max(t / T, 0.0), 1.0)
        bz, dbz, ddbz = _minjerk(s)
        dz = self.z_end - self.p0[:, 2]
        bump = 16 * s**2 * (1 - s) ** 2
        dbump = 32 * s * (1 - s) ** 2 - 32 * s**2 * (1 - s)
        ddbump = 32 * (1 - s) ** 2 - 128 * s * (1 - s) + 32 * s**2
        if t < T:
            pos[:, 2] = self.p0[:, 2] + dz * bz + self.h * bump
            vel[:, 2] = (dz * dbz + self.h * dbump) / T
            acc[:, 2] = (dz * ddbz + self.h * ddbump) / T**2
        else:
            pos[:, 2] = self.z_end - self.v_down * (t - T)
            vel[:, 2] = -self.v_down
        return pos, vel, acc


def simulate(cfg: SimConfig, planner=None, model=None) -> RunResult:
    """Run the closed loop described in the module docstring and return a :class:`RunResult`."""
    import mujoco

    from .scene import build_model
    from .wbc import WbcCommand, WholeBodyController, foot_points

    m = model if model is not None else build_model()
    d = mujoco.MjData(m)
    mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
    mujoco.mj_forward(m, d)
    wbc = WholeBodyController(m, gains=cfg.gains, qp_every=cfg.qp_every)
    idx = wbc.idx
    planner = planner if planner is not None else make_planner(cfg.planner, cfg.speed, cfg)
    if hasattr(planner, "reset"):
        planner.reset()
    dt = m.opt.timestep
    mass = idx.mass
    H = cfg.com_height
    w = math.sqrt(GRAVITY / H)
    floor_id = m.geom("floor").id
    foot_geoms = set(idx.foot_geom)
    # bodies of each leg, for leg-leg contact detection
    leg_of_body = np.full(m.nbody, -1)
    for b in range(m.nbody):
        name = m.body(b).name
        leg_of_body[b] = 0 if name.startswith("left") else (1 if name.startswith("right") else -1)
    geom_leg = leg_of_body[m.geom_bodyid]

    def foot_center(side):
        return foot_points(m, d, idx, side).mean(axis=0)

    def foot_pivot(side):
        """The stance-foot point the planner pivots about (and the trace's foot_x, foot_y).

        ``ankle``: the foot joint's axis projected on the sole, i.e. the centre of pressure when the
        ankle torque is zero; it lies ~2 cm from the capsule's midpoint.  With the midpoint as the
        pivot, the LIP model is off by that much and ALIP's velocity regulation drifts (0.1 m/s
        forward when stepping in place).  ``center``: the capsule midpoint.
        """
        c = foot_center(side)
        if cfg.pivot == "ankle":
            c[:2] = d.xpos[idx.foot_body[side], :2]
        return c

    # foot end-point offsets relative to the pivot at heading 0 (from the home pose)
    rel_ends = []
    for s in (LEFT, RIGHT):
        rel_ends.append(foot_points(m, d, idx, s) - foot_pivot(s))
    r = idx.foot_radius

    def foot_normal_force(side) -> float:
        g = idx.foot_geom[side]
        con = d.contact
        if d.ncon == 0:
            return 0.0
        geoms = con.geom[: d.ncon]
        hits = np.nonzero((geoms[:, 0] == g) | (geoms[:, 1] == g))[0]
        tot = 0.0
        f6 = np.zeros(6)
        for i in hits:
            mujoco.mj_contactForce(m, d, int(i), f6)
            tot += abs(f6[0])
        return tot

    n_settle = int(round(cfg.settle / dt))
    n_shift = int(round(cfg.shift / dt))
    n_walk = int(round(cfg.duration / dt))
    n_launch_max = int(round(0.6 / dt))
    n_total = n_settle + n_shift + n_launch_max + n_walk  # upper bound; walking time is exact
    trace_every = max(1, int(round(cfg.trace_dt / dt)))
    plan_every = max(1, int(round(1.0 / (planner.rate_hz * dt))))
    frame_every = max(1, int(round(cfg.frame_dt / dt)))

    cmd = WbcCommand()
    trace = {k: [] for k in ("time",) + TRACE_SIGNALS + EXTRA_SIGNALS}
    steps = []
    stance = LEFT
    t_td = 0.0
    swing_ref = None
    plan: Optional[Plan] = None
    stance_foot = foot_pivot(LEFT)  # until walking starts: the first stance foot
    keyframe_pending = False
    shift_coef = None
    shift_x = 0.0
    phase = "settle"  # settle -> lean -> launch -> walk
    walk_k = None
    launch_k = None
    launch_v = 0.0
    fell, fall_time, fall_reason = False, None, ""
    push_time = None
    push_vec = np.zeros(3)
    push_end = -1.0
    push_on = False
    leg_contacts = 0
    err_h, err_ori, td_err = [], [], []
    plan_times = []
    render_time = 0.0
    last_target = None  # the latest planned foothold of the swing foot (trace columns target_x, target_y)
    bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
    if cfg.record_timing:
        wbc.solve_times = []
    walk_start = None
    pbar = None
    if cfg.progress:
        try:
            from tqdm import tqdm

            pbar = tqdm(total=round(cfg.settle + cfg.shift + 0.3 + cfg.duration, 1), unit="sim s", leave=False)
        except ImportError:
            pbar = None

    watch = _online_watch(cfg, w) if cfg.monitor == "online" else None
    violation = None
    wall0 = _time.perf_counter()
    cpu0 = _time.process_time()
    for k in range(n_total):
        t = k * dt
        if walk_k is not None and k - walk_k >= n_walk:
            break
        mujoco.mj_step1(m, d)
        build = wbc.will_solve()  # the command is only read on QP ticks: skip building it otherwise
        if phase == "settle" and k >= n_settle:
            phase = "lean"
        elif phase == "lean" and k >= n_settle + n_shift:
            phase, launch_k = "launch", k
        if phase != "walk" and not build:
            pass
        elif phase != "walk":
            fl, fr = foot_center(LEFT), foot_center(RIGHT)
            mid = 0.5 * (fl + fr)
            half = 0.5 * abs(fl[1] - fr[1])
            cmd.contact = (True, True)
            cmd.swing_side = -1
            cmd.com_xy_feedback = True
            com = d.subtree_com[idx.pelvis]
            if phase == "settle":
                cmd.com_pos = np.array([mid[0], mid[1], H])
                cmd.com_vel = np.zeros(3)
                cmd.com_acc = np.zeros(3)
                shift_x = mid[0]
            elif phase == "lean":
                # rest-to-rest quintic to a small lean toward the right foot: from there, with the
                # centre of pressure on the right foot, the LIP reaches the midline with the periodic
                # orbit's lateral velocity v1 (orbital energy: (y_R - y_lean)^2 = (y_R - y_mid)^2 - v1^2/w^2)
                if shift_coef is None:
                    v1 = half * w * math.tanh(w * cfg.period / 2.0)
                    cop = fr[1] + 0.02  # centre of pressure a little inside the right foot
                    d0 = mid[1] - cop
                    lean = d0 - math.sqrt(max(d0 * d0 - (v1 / w) ** 2, 0.0))
                    shift_coef = _quintic(com[1], 0.0, 0.0, mid[1] - lean, 0.0, 0.0, cfg.shift)
                    launch_v = v1
                y, vy, ay = _poly_eval(shift_coef, t - n_settle * dt)
                cmd.com_pos = np.array([shift_x, y, H])
                cmd.com_vel = np.array([0.0, vy, 0.0])
                cmd.com_acc = np.array([0.0, ay, 0.0])
            else:  # launch: let the CoM fall toward the midline as a LIP about the right foot's CoP
                vcom = wbc.last_vcom
                cop = fr[1] + 0.02
                cmd.com_pos = np.array([shift_x, com[1], H])
                cmd.com_vel = np.array([0.0, vcom[1], 0.0])
                cmd.com_acc = np.array([0.0, w * w * (com[1] - cop), 0.0])
                if vcom[1] >= launch_v or com[1] >= mid[1] or k - launch_k >= n_launch_max:
                    phase, walk_k, walk_start = "walk", k, t
        if phase == "walk":
            if swing_ref is None:  # walking starts: left stance, the right foot lifts
                stance = LEFT
                t_td = t
                stance_foot = foot_pivot(LEFT)
                swing_ref = _SwingRef(foot_points(m, d, idx, RIGHT), cfg.swing_height, r - 0.006)
                keyframe_pending = False  # lift-off from double support is not a touchdown
                wbc.reset_integrators()
            swing = 1 - stance
            t_in = t - t_td
            if plan is None or (k % plan_every == 0):
                com = d.subtree_com[idx.pelvis]
                mujoco.mj_subtreeVel(m, d)
                vcom = d.subtree_linvel[idx.pelvis].copy()
                rel = com - stance_foot
                rel[2] = com[2] - (stance_foot[2] - r)
                L = mass * np.cross(rel, vcom) + d.subtree_angmom[idx.pelvis]
                state = ReducedState(t=t, com_pos=com.copy(), com_vel=vcom, stance_foot=stance_foot[:2].copy(),
                                     stance_side=_side_sign(stance), t_in_step=t_in,
                                     swing_foot=foot_pivot(swing)[:2], ang_mom=L[:2].copy(), mass=mass)
                tp = _time.perf_counter()
                plan = planner.plan(state, t)
                plan_times.append(_time.perf_counter() - tp)
            T = plan.step_durations[0]
            if build:
                com = d.subtree_com[idx.pelvis]
                target = np.asarray(plan.footholds[0], dtype=float)
                tgt_ends = rel_ends[swing].copy()
                tgt_ends[:, :2] += target
                tgt_ends[:, 2] = r
                sp, sv, sa = swing_ref(t_in, T, tgt_ends, getattr(plan, "swing_path", None), t, rel_ends[swing])
                cmd.contact = (stance == LEFT, stance == RIGHT)
                cmd.swing_side = swing
                cmd.swing_pos, cmd.swing_vel, cmd.swing_acc = sp, sv, sa
                # horizontal CoM: only the LIP feed-forward w^2 (c - p) (consistent with the planner's
                # model, weak weight): balance in single support is the planner's job, by foot placement
                cmd.com_pos = np.array([com[0], com[1], plan.com_height])
                cmd.com_acc = np.array([w * w * (com[0] - stance_foot[0]), w * w * (com[1] - stance_foot[1]), 0.0])
                cmd.com_vel = np.zeros(3)
                cmd.com_xy_feedback = False
            # push
            if cfg.push is not None and push_time is None and stance == LEFT and (t_td - walk_start) >= cfg.push.after \
                    and t_in >= cfg.push.phase * T:
                push_time = t
                ang = math.radians(cfg.push.direction_deg)
                push_vec = cfg.push.force * np.array([math.cos(ang), math.sin(ang), 0.0])
                push_end = t + cfg.push.duration
        pushing = push_time is not None and t < push_end
        if pushing != push_on:  # write the external force only when it changes
            d.xfrc_applied[idx.pelvis, :3] = push_vec if pushing else 0.0
            push_on = pushing

        wbc.control(d, cmd)
        mujoco.mj_step2(m, d)

        if swing_ref is not None:
            t_in = d.time - t_td
            swing = 1 - stance
            T_plan = float(plan.step_durations[0])
            # contact force above the threshold after half the step; past the planned touchdown time
            # any real contact counts (a foot landing on its toe alone can stay under the threshold
            # while the reference keeps pushing it down)
            if t_in > 0.5 * T_plan and foot_normal_force(swing) > (cfg.touchdown_force if t_in < T_plan
                                                                    else cfg.touchdown_force_late):
                new_c = foot_pivot(swing)
                steps.append({"time": d.time, "side": "left" if swing == LEFT else "right",
                              "x": float(new_c[0]), "y": float(new_c[1]),
                              "target_x": float(plan.footholds[0][0]), "target_y": float(plan.footholds[0][1]),
                              "duration": t_in})
                td_err.append(float(np.linalg.norm(new_c[:2] - plan.footholds[0])))
                swing_ref = _SwingRef(foot_points(m, d, idx, stance), cfg.swing_height, r - 0.006)
                stance = swing
                stance_foot = new_c
                t_td = d.time
                keyframe_pending = True
                plan = None
                if cfg.steps_after and push_time is not None and d.time >= push_end \
                        and sum(1 for s_ in steps if s_["time"] >= push_end) >= cfg.steps_after:
                    break
        if k % 10 == 0:
            if d.warning[bad_qacc].number > 0 or not (np.isfinite(d.qpos).all() and np.isfinite(d.qvel).all()):
                raise SimulationUnstable(f"the simulation became numerically unstable at t = {d.time:.3f} s "
                                         "(MuJoCo: bad accelerations); was an input extreme?")
            R = d.xmat[idx.pelvis].reshape(3, 3)
            tilt = math.acos(max(-1.0, min(1.0, R[2, 2])))
            if k >= n_settle:
                err_h.append(d.subtree_com[idx.pelvis][2] - H)
                err_ori.append(tilt)
            reason = ""
            if d.qpos[2] < cfg.fall_height:
                reason = f"pelvis height {d.qpos[2]:.2f} m < {cfg.fall_height}"
            elif tilt > cfg.fall_tilt:
                reason = f"pelvis tilt {math.degrees(tilt):.0f} deg"
            else:
                geoms = d.contact.geom[: d.ncon]
                for g1, g2 in geoms:
                    if (g1 == floor_id and g2 not in foot_geoms) or (g2 == floor_id and g1 not in foot_geoms):
                        other = g2 if g1 == floor_id else g1
                        reason = f"non-foot contact with the floor ({m.body(m.geom_bodyid[other]).name})"
                        break
                    if geom_leg[g1] >= 0 and geom_leg[g2] >= 0 and geom_leg[g1] != geom_leg[g2]:
                        leg_contacts += 1
            if reason and not fell:
                fell, fall_time, fall_reason = True, d.time, reason
                if cfg.stop_on_fall:
                    break
        # one uniform grid: from the start of walking, or (trace_from_start) from t = 0 throughout
        anchor = 0 if cfg.trace_from_start else (walk_k or 0)
        if (swing_ref is not None or cfg.trace_from_start) and (k - anchor) % trace_every == 0:
            com = d.subtree_com[idx.pelvis]
            mujoco.mj_subtreeVel(m, d)
            vcom = d.subtree_linvel[idx.pelvis]
            sw = foot_pivot(1 - stance)
            cl = foot_normal_force(LEFT) > 1.0
            cr = foot_normal_force(RIGHT) > 1.0
            trace["time"].append(d.time)
            trace["com_x"].append(com[0]); trace["com_y"].append(com[1]); trace["com_z"].append(com[2])
            trace["com_vx"].append(vcom[0]); trace["com_vy"].append(vcom[1])
            trace["foot_x"].append(stance_foot[0]); trace["foot_y"].append(stance_foot[1])
            trace["stance"].append(float(_side_sign(stance)))
            trace["swing_x"].append(sw[0]); trace["swing_y"].append(sw[1])
            trace["t_step"].append(d.time - t_td)
            trace["keyframe"].append(1.0 if keyframe_pending else 0.0)
            keyframe_pending = False
            trace["sigma_x"].append(vcom[0] ** 2 - w * w * (com[0] - stance_foot[0]) ** 2)
            trace["sigma_y"].append(vcom[1] ** 2 - w * w * (com[1] - stance_foot[1]) ** 2)
            trace["pelvis_z"].append(d.qpos[2])
            trace["contact_left"].append(float(cl)); trace["contact_right"].append(float(cr))
            if plan is not None and swing_ref is not None:
                last_target = (float(plan.footholds[0][0]), float(plan.footholds[0][1]))
            # no plan yet (standing) -> the swing foot itself; right after a touchdown, before the next
            # plan -> the foothold just planned (held): never NaN, so the CSV stays checkable
            tg = last_target if last_target is not None else (float(sw[0]), float(sw[1]))
            trace["target_x"].append(tg[0]); trace["target_y"].append(tg[1])
            trace["push_fx"].append(float(d.xfrc_applied[idx.pelvis, 0])); trace["push_fy"].append(float(d.xfrc_applied[idx.pelvis, 1]))
            if watch is not None and violation is None:
                # Times are re-based on the trace's first sample: the spec's t = 0 is the start of walking.
                if watch.update(d.time - trace["time"][0], {s: trace[s][-1] for s in watch.signals}):
                    violation = {"time": d.time, "reason": watch.reason}
                    if cfg.stop_on_violation:
                        break
        if cfg.record_frames is not None and k % frame_every == 0:
            tr0 = _time.perf_counter()
            cfg.record_frames(m, d)
            render_time += _time.perf_counter() - tr0  # excluded from the real-time factor
        if pbar is not None and k % 2000 == 0 and k:
            pbar.update(1.0)
    wall = _time.perf_counter() - wall0 - render_time
    cpu = _time.process_time() - cpu0 - render_time
    if pbar is not None:
        pbar.close()
    sim_time = d.time
    trace = {k2: np.asarray(v, dtype=float) for k2, v in trace.items()}
    tracking = {
        "com_height_rms_m": float(np.sqrt(np.mean(np.square(err_h)))) if err_h else None,
        "pelvis_tilt_rms_deg": float(np.degrees(np.sqrt(np.mean(np.square(err_ori))))) if err_ori else None,
        "touchdown_error_mean_m": float(np.mean(td_err)) if td_err else None,
        "touchdown_error_max_m": float(np.max(td_err)) if td_err else None,
        "step_duration_mean_s": float(np.mean([s["duration"] for s in steps])) if steps else None,
        "walk_speed_mps": float((trace["com_x"][-1] - trace["com_x"][0]) / (trace["time"][-1] - trace["time"][0]))
        if len(trace["time"]) > 10 else None,
    }
    res = RunResult(fell=fell, fall_time=fall_time, fall_reason=fall_reason, sim_time=sim_time, wall_time=wall,
                    rtf=sim_time / wall if wall > 0 else float("inf"), steps=steps, trace=trace, push_time=push_time,
                    leg_contacts=leg_contacts, qp_failures=wbc.n_fail, tracking=tracking, config=cfg)
    pst = getattr(planner, "stats", None)
    if isinstance(pst, dict):  # e.g. the STL-MPC's solve / fallback counters (scalars only)
        res.planner_stats = {k: v for k, v in pst.items() if isinstance(v, (int, float))}
    res.timing = {"planner_s": np.asarray(plan_times), "qp_s": np.asarray(wbc.solve_times or []),
                  "cpu_s": cpu, "rtf_cpu": sim_time / cpu if cpu > 0 else float("inf")}
    if watch is not None:
        watch.finish()
        res.monitor = {"violated": watch.violated, "robustness_bound": watch.bound, "reason": watch.reason,
                       "skipped": list(watch.skipped), "stopped_at": violation["time"] if violation else None}
    if cfg.check_spec:
        res.check = check_trace(trace, params={"w": w})
    return res


def write_trace_csv(trace: dict, path: str) -> None:
    """Write a trace as CSV with a ``time`` column first; every value is finite (checked: a NaN would
    make the file unusable for ``stlc check``), so it can be checked against ``specs/loco/loco.stl``."""
    cols = ["time"] + [c for c in trace if c != "time"]
    n = len(trace["time"])
    bad = [c for c in cols if not np.isfinite(np.asarray(trace[c], dtype=float)).all()]
    if bad:
        raise ValueError(f"the trace has non-finite values in {', '.join(bad)}")
    with open(path, "w", newline="") as fh:
        wr = csv.writer(fh)
        wr.writerow(cols)
        for i in range(n):
            wr.writerow([f"{trace[c][i]:.6g}" for c in cols])


def _spec_path(spec_file: str) -> str:
    """A relative spec path is tried as given, then against the repository root."""
    if not os.path.isabs(spec_file) and not os.path.exists(spec_file):
        root = os.path.normpath(os.path.join(os.path.dirname(os.path.abspath(__file__)), "..", ".."))
        cand = os.path.join(root, spec_file)
        if os.path.exists(cand):
            return cand
    return spec_file


def _online_watch(cfg: SimConfig, w: float):
    """The online early-stop watch of the locomotion spec (``stlc.online.early_stop``): every final
    value of an ``always`` part bounds rho(0) from above, so the first negative one is a sure violation."""
    import stlc
    from stlc.online import early_stop

    spec_file = _spec_path(os.environ.get("STLC_SIM_SPEC", DEFAULT_SPEC_FILE))
    spec_name = os.environ.get("STLC_SIM_SPEC_NAME", DEFAULT_SPEC_NAME)
    return early_stop(stlc.load(spec_file, params={"w": w}), spec_name, dt=cfg.trace_dt)


def check_trace(trace: dict, spec_file: Optional[str] = None, spec_name: Optional[str] = None,
                dt: Optional[float] = None, params: Optional[dict] = None) -> dict:
    """Check a trace against the locomotion spec with the language core's numpy monitor.

    Returns ``{"verdict": bool | None, "robustness": float | None, "note": str}``; ``robustness`` is
    rho[0] of ``stlc.load(spec_file, params).robustness(spec_name, signals, dt)`` and ``verdict`` is
    rho >= 0.  ``params`` overrides spec parameters; :func:`simulate` passes ``w = sqrt(g / H)`` so
    that the Riemannian region uses the same LIPM frequency as the recorded ``sigma_x, sigma_y``.
    When the language core or the spec file is not available yet the verdict is ``None`` and ``note``
    says why; the simulation itself never depends on it.
    """
    spec_file = spec_file or os.environ.get("STLC_SIM_SPEC", DEFAULT_SPEC_FILE)
    spec_name = spec_name or os.environ.get("STLC_SIM_SPEC_NAME", DEFAULT_SPEC_NAME)
    if len(trace.get("time", ())) < 2:
        return {"verdict": None, "robustness": None, "note": "trace too short to check"}
    if dt is None:
        dt = float(np.median(np.diff(trace["time"])))
    try:
        import stlc

        load = getattr(stlc, "load")
    except (ImportError, AttributeError):
        return {"verdict": None, "robustness": None, "note": "stlc.load is not available (language core not installed yet)"}
    spec_file = _spec_path(spec_file)
    if not os.path.exists(spec_file):
        return {"verdict": None, "robustness": None, "note": f"spec file {spec_file} not found"}
    signals = {k: np.asarray(trace[k], dtype=float) for k in TRACE_SIGNALS}
    try:
        doc = load(spec_file, params=params) if params else load(spec_file)
        rho = np.asarray(doc.robustness(spec_name, signals, dt), dtype=float)
    except Exception as exc:  # report the language core's message, never crash the run
        return {"verdict": None, "robustness": None, "note": f"spec check failed: {type(exc).__name__}: {exc}"}
    r0 = float(np.ravel(rho)[0])
    return {"verdict": bool(r0 >= 0.0), "robustness": r0, "note": f"{os.path.basename(spec_file)}:{spec_name}"}


def find_push_limit(direction_deg: float, phase: float = 0.25, speed: float = 0.3, push_duration: float = 0.1,
                    f_hi: float = 400.0, iterations: int = 6, after: float = 2.0, walk_after: float = 4.0,
                    model=None, planner_name: str = "alip") -> dict:
    """Largest recoverable push force by bisection on [0, f_hi] (brief section 6).

    Success = no fall and no leg-leg contact during ``walk_after`` seconds of walking after the push
    (the spec-based "keyframe back in R within two steps" criterion can be applied to the traces with
    :func:`check_trace`).  Returns the bracket ``max_force_N`` (recovered) / ``first_fail_N`` and the
    impulse.  Cost: ``iterations`` closed-loop runs of about 2.2 + after + walk_after simulated seconds.
    """
    from .scene import build_model

    m = model if model is not None else build_model()
    lo, hi = 0.0, float(f_hi)
    for _ in range(iterations):
        f = 0.5 * (lo + hi)
        cfg = SimConfig(planner=planner_name, speed=speed, duration=after + walk_after,
                        push=Push(f, direction_deg, phase, push_duration, after=after), check_spec=False)
        r = simulate(cfg, model=m)
        if (not r.fell) and r.leg_contacts == 0:
            lo = f
        else:
            hi = f
    return {"direction_deg": direction_deg, "phase": phase, "speed": speed, "max_force_N": lo,
            "first_fail_N": hi, "impulse_Ns": lo * push_duration}


def push_sweep(directions=tuple(range(0, 360, 30)), phases=(0.25,), planners=("alip",), speed: float = 0.3,
               push_duration: float = 0.1, f_hi: float = 400.0, iterations: int = 5, model=None,
               progress=None) -> list:
    """The push-recovery protocol of brief section 6: :func:`find_push_limit` for every
    (planner, phase, direction); returns a list of its result dicts with ``planner`` added.
    ``progress``: optional callable(dict) called after each limit (e.g. to print it)."""
    from .scene import build_model

    m = model if model is not None else build_model()
    out = []
    for pl in planners:
        for ph in phases:
            for dr in directions:
                res = find_push_limit(float(dr), phase=float(ph), speed=speed, push_duration=push_duration,
                                      f_hi=f_hi, iterations=iterations, model=m, planner_name=pl)
                res["planner"] = pl
                out.append(res)
                if progress is not None:
                    progress(res)
    return out
