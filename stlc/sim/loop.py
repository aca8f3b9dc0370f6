"""The closed loop: Cassie + whole-body controller (2 kHz) + a planner (30 Hz), pushes, falls, traces.

Timeline of a run (simulated time), one method of :class:`ClosedLoop` per phase (the double-support
start, ``settle`` / ``weight_shift`` / ``launch``, is :class:`stlc.sim.startup.StartupPhases`, whose
docstring gives its timeline):
  walking (``duration``) ``walk_tick``: the right foot lifts first; ``replan`` calls the planner at
                         ``rate_hz`` (a plan takes effect after ``cfg.planner_latency``); the swing foot
                         follows a min-jerk path to ``plan.footholds[0]`` with a clearance bump;
                         ``touchdown`` is declared from the swing foot's *normal contact force*
                         (> ``touchdown_force`` after half the planned step), never from the clock;
                         ``push`` applies the push force.
Falls (``check_fall``, :meth:`stlc.sim.plant.CassiePlant.fall_check`): pelvis below ``fall_height``, tilt
above ``fall_tilt``, or a non-foot geom on the floor; leg-leg contacts are counted. ``record`` samples the
trace every ``trace_dt`` from the start of walking (the signals of ``specs/loco/signals.stl``, then
:data:`stlc.sim.trace.EXTRA_SIGNALS`); ``finish`` builds the :class:`~stlc.sim.config.RunResult`.

Speed: with the compiled passivity controller, ``run`` hands the ticks that need no Python to the walking
kernel of :mod:`stlc.sim.fastloop` (the same operations in C, bit for bit), and runs the parts of a tick
that need Python (``_head`` before the controller, ``_tail`` after the physics step) here;
``STLC_SIM_KERNEL=0`` or ``loop.fast = False`` runs every tick in Python.
"""
from __future__ import annotations

import math
import os
import time as _time
from collections import deque
from typing import Optional

import numpy as np

from stlc.loco.planning import Plan
from stlc.loco.spec import signal_names

from .components import make_planner, make_wbc, planner_delay
from .config import RunResult, SimConfig, tracking_summary
from .planner import GRAVITY
from .planner_process import PlannerProcess, can_fork
from .plant import LEFT, RIGHT, CassiePlant, side_sign
from .startup import StartupPhases
from .fastloop import _D, _I, DONE, DX, IX, TAIL, Fields, walk_kernel
from .passivity import _WALK_MODES
from .swing import SwingRef
from .trace import EXTRA_SIGNALS, check_trace, online_watch

__all__ = ["ClosedLoop"]

#: the passivity controller's walking contact modes and their numbers in the kernel
_WALK_KEYS = tuple(_WALK_MODES)
_KEYS = {key: i for i, key in enumerate(_WALK_KEYS)}
_FALL_DONE, _N_ERR, _RESUME, _LEAN_C = IX["fall_done"], IX["n_err"], IX["resume"], IX["lean_c"]
_EVENT, _N_TIMES, _T_CMD = IX["event"], IX["n_times"], DX["t_cmd"]
# the kernel's inputs a run of ticks starts from, by name (stlc.sim.fastloop's _I and _D)
_CONTROLLER = Fields(_I, "tick", "last_ok")          # the controller's counters and modes
_WALK_INTS = Fields(_I, "tick", "n_settle")          # ... and the walk's flags and periods
_STARTUP_INTS = Fields(_I, "trace_every", "n_settle")
_WALK_DOUBLES = Fields(_D, "t_cmd", "shift_x")
_FALL = Fields(_D, "fall_height", "H")
_LEAN = Fields(_D, "c0", "shift_x")

#: the trace row's values as :meth:`ClosedLoop.record` computes them (the trace's columns are a subset)
_ROW = ("time", "com_x", "com_y", "com_z", "com_vx", "com_vy", "foot_x", "foot_y", "stance", "swing_x", "swing_y",
        "t_step", "keyframe", "sigma_x", "sigma_y", "pelvis_z", "contact_left", "contact_right", "target_x", "target_y",
        "push_fx", "push_fy", "pelvis_tilt", "swing_z")

class ClosedLoop(StartupPhases):
    """One closed-loop run (module docstring): ``ClosedLoop(cfg, planner, model).run() -> RunResult``.

    The state of the run lives in attributes; :meth:`tick` advances one 2 kHz step and returns False
    when the run ends (a fall, a violation, the ``steps_after`` count, the end of walking).
    """

    def __init__(self, cfg: SimConfig, planner=None, model=None):
        from .cassie import WbcCommand

        self.cfg = cfg
        plant = self.plant = CassiePlant(model, cfg.pivot)
        self.m, self.d = plant.m, plant.d
        options = {"qp_every": cfg.qp_every}  # passivity: the command (reference) refresh period
        self.wbc = make_wbc(cfg.wbc, self.m, gains=cfg.gains, **options)
        self.idx = plant.idx
        self.planner = planner if planner is not None else make_planner(cfg.planner, cfg.speed, cfg)
        if hasattr(self.planner, "reset"):
            self.planner.reset()
        # the planner in its own process (stlc.sim.planner_process): same plans, solved while the loop runs
        lat = cfg.planner_latency
        self.remote = PlannerProcess(self.planner) if cfg.planner_process and not isinstance(lat, str) and lat > 0 \
            and can_fork() else None
        self.dt = dt = self.m.opt.timestep
        self.H = cfg.com_height
        self.w = math.sqrt(GRAVITY / self.H)
        self.r = plant.r

        self.n_settle = int(round(cfg.settle / dt))
        self.n_shift = int(round(cfg.shift / dt))
        self.n_walk = int(round(cfg.duration / dt))
        self.n_launch_max = int(round(0.6 / dt))
        self.n_total = self.n_settle + self.n_shift + self.n_launch_max + self.n_walk  # walking time is exact
        self.trace_every = max(1, int(round(cfg.trace_dt / dt)))
        self.plan_every = max(1, int(round(1.0 / (self.planner.rate_hz * dt))))
        self.plan_budget = 1.0 / self.planner.rate_hz  # the planner's period: a solve longer than it overran
        self.plan_overruns = 0
        self.frame_every = max(1, int(round(cfg.frame_dt / dt)))
        planner_delay(cfg.planner_latency, 0.0)  # a bad value fails before the run

        self.cmd = WbcCommand()
        self.trace = {k: [] for k in ("time",) + signal_names() + EXTRA_SIGNALS}
        self._rec_cols = [(column, _ROW.index(name)) for name, column in self.trace.items()]  # record's columns
        self.steps = []
        self.stance = LEFT
        self.t_td = 0.0
        self.swing_ref = None
        self.plan: Optional[Plan] = None
        self.pending = deque()  # (apply_time, stance sign, plan or remote request id) not yet in effect
        self.replan_due = True  # right after a touchdown: plan at once
        self.stance_foot = plant.foot_pivot(LEFT)  # until walking starts: the first stance foot
        self.keyframe_pending = False
        self.shift_coef = None
        self.shift_x = 0.0
        self.phase = "settle"  # settle -> lean -> launch -> walk
        self.walk_k = self.launch_k = self.walk_start = None
        self.launch_v = 0.0
        self.fell, self.fall_time, self.fall_reason = False, None, ""
        self.push_time, self.push_vec, self.push_end, self.push_on = None, np.zeros(3), -1.0, False
        self.leg_contacts = 0
        self.err_h, self.err_ori, self.td_err, self.plan_times = [], [], [], []
        self.render_time = 0.0
        self.last_target = None  # the latest planned foothold of the swing foot (trace target_x, target_y)
        if cfg.record_timing:
            self.wbc.solve_times = []
        self.watch = online_watch(cfg.trace_dt, self.w) if cfg.monitor == "online" else None
        self.violation = None
        self.stopped_at = None   # RunResult.stopped_at
        # bound once: a tick runs 2000 times per simulated second
        self._step1, self._step2 = plant.mj.mj_step1, plant.mj.mj_step2
        self._control, self._will_solve = self.wbc.control, getattr(self.wbc, "will_solve", None)
        self._rel_ends = [e.tolist() for e in plant.rel_ends]
        self._td_plan, self._td_T, self._td_half = None, 0.0, 0.0  # touchdown: the plan whose step time _td_T holds
        # walking ticks in C where the controller allows (stlc.sim.fastloop; the same numbers; STLC_SIM_KERNEL=0: Python)
        self.fast = os.environ.get("STLC_SIM_KERNEL", "1") != "0"

    def _new_swing_ref(self, side) -> SwingRef:
        return SwingRef(self.plant.foot_points(side), self.cfg.swing_height, self.r - 0.006)

    # ------------------------------------------------------------------ walking
    def start_walking(self, t):
        """Left stance, the right foot lifts (lift-off from double support is not a touchdown)."""
        self.stance = LEFT
        self.t_td = t
        self.stance_foot = self.plant.foot_pivot(LEFT)
        self.swing_ref = self._new_swing_ref(RIGHT)
        self.keyframe_pending = False
        if hasattr(self.wbc, "reset_integrators"):
            self.wbc.reset_integrators()

    def replan(self, t):
        """Call the planner; its plan takes effect now or after ``cfg.planner_latency``."""
        state = self.plant.reduced_state(t, self.stance, self.stance_foot, self.t_td)
        ramp, speed = self.cfg.speed_ramp, None
        if ramp > 0 and isinstance(getattr(self.planner, "speed", None), tuple) and self.walk_start is not None:
            # accelerate the speed command from rest at `ramp` m/s^2 (ALIP: 1.0 m/s from a standstill
            # at once vaults over the stance leg within 3 s; with 0.5 m/s^2 it walks)
            v = self.cfg.speed
            vc = math.copysign(min(abs(v), ramp * max(t - self.walk_start, 0.0)), v)
            self.planner.speed = speed = (vc, self.planner.speed[1])
        self.replan_due = False
        side = side_sign(self.stance)
        if self.remote is not None:
            rid = self.remote.submit(state, t, speed)
            if self.plan is None:  # nothing to hold meanwhile (the first plan of the walk): wait for it
                self.plan = self.remote.result(rid)[0]
            else:
                self.pending.append((t + self.cfg.planner_latency, side, rid))
            return
        tp = _time.perf_counter()
        plan = self.planner.plan(state, t)
        took = _time.perf_counter() - tp
        self.plan_times.append(took)
        if took > self.plan_budget:
            self.plan_overruns += 1
        delay = planner_delay(self.cfg.planner_latency, took)
        if delay <= 0 or self.plan is None:
            # nothing to hold meanwhile (the first plan of the walk, or a one-step plan): use it now
            self.plan = plan
        else:
            self.pending.append((t + delay, side, plan))

    def _apply_pending(self, t):
        while self.pending and self.pending[0][0] <= t + 1e-12:
            _, _, plan = self.pending.popleft()
            if isinstance(plan, int):  # a request to the planner process: its plan is due now
                plan = self.remote.result(plan)[0]
            if plan.stance_side == side_sign(self.stance):  # planned for this stance, else stale
                self.plan = plan

    def walk_tick(self, k, t, build: bool):
        if self.swing_ref is None:
            self.start_walking(t)
        pending = self.pending
        if pending and pending[0][0] <= t + 1e-12:  # _apply_pending's test, checked here: this runs every tick
            self._apply_pending(t)
        if self.replan_due or self.plan is None or (k % self.plan_every == 0 and not self.pending):
            self.replan(t)
        if build:
            plan, swing, t_in = self.plan, 1 - self.stance, t - self.t_td
            T = plan.step_durations[0]
            cmd = self.cmd
            com = self.plant.com
            fx, fy = float(plan.footholds[0][0]), float(plan.footholds[0][1])
            tgt_ends = [[rx + fx, ry + fy, self.r] for rx, ry, _ in self._rel_ends[swing]]  # lists: SwingRef reads floats
            sp, sv, sa = self.swing_ref(t_in, T, tgt_ends, getattr(plan, "swing_path", None), t, self.plant.rel_ends[swing])
            cmd.contact = (self.stance == LEFT, self.stance == RIGHT)
            cmd.swing_side = swing
            cmd.swing_pos, cmd.swing_vel, cmd.swing_acc = sp, sv, sa
            # horizontal CoM: only the LIP feed-forward w^2 (c - p) (consistent with the planner's
            # model, weak weight): balance in single support is the planner's job, by foot placement
            w2, sf = self.w * self.w, self.stance_foot
            cmd.com_pos = np.array([com[0], com[1], plan.com_height])
            cmd.com_acc = np.array([w2 * (com[0] - sf[0]), w2 * (com[1] - sf[1]), 0.0])
            cmd.com_vel = np.zeros(3)
            cmd.com_xy_feedback = False
        if self.push_time is None and self.cfg.push is not None:
            self.push_start(t, t - self.t_td, self.plan.step_durations[0])

    def push_start(self, t, t_in, T):
        p = self.cfg.push
        if p is not None and self.push_time is None and self.stance == LEFT and (self.t_td - self.walk_start) >= p.after \
                and t_in >= p.phase * T:
            self.push_time = t
            ang = math.radians(p.direction_deg)
            self.push_vec = p.force * np.array([math.cos(ang), math.sin(ang), 0.0])
            self.push_end = t + p.duration

    def push(self, t):
        """The push force on the pelvis, written only when it changes."""
        pushing = self.push_time is not None and t < self.push_end
        if pushing != self.push_on:
            self.d.xfrc_applied[self.idx.pelvis, :3] = self.push_vec if pushing else 0.0
            self.push_on = pushing

    def touchdown(self) -> bool:
        """Declare a touchdown from the swing foot's contact force; returns False to end the run
        (``steps_after`` touchdowns after the push)."""
        d, cfg, plan = self.d, self.cfg, self.plan
        t_in = d.time - self.t_td
        if plan is not self._td_plan:  # the planned step time, converted once per plan (this runs every tick)
            T_plan = float(plan.step_durations[0])
            self._td_plan, self._td_T, self._td_half = plan, T_plan, 0.5 * T_plan
        T_plan = self._td_T
        # contact force above the threshold after half the step; past the planned touchdown time
        # any real contact counts (a foot landing on its toe alone can stay under the threshold
        # while the reference keeps pushing it down)
        if not t_in > self._td_half:  # (tick makes the same test before calling)
            return True
        swing = 1 - self.stance
        if not self.plant.foot_normal_force(swing) > (cfg.touchdown_force if t_in < T_plan else cfg.touchdown_force_late):
            return True
        new_c = self.plant.foot_pivot(swing)
        self.steps.append({"time": d.time, "side": "left" if swing == LEFT else "right",
                           "x": float(new_c[0]), "y": float(new_c[1]),
                           "target_x": float(plan.footholds[0][0]), "target_y": float(plan.footholds[0][1]),
                           "duration": t_in})
        self.td_err.append(float(np.linalg.norm(new_c[:2] - plan.footholds[0])))
        self.swing_ref = self._new_swing_ref(self.stance)
        self.stance = swing
        self.stance_foot = new_c
        self.t_td = d.time
        self.keyframe_pending = True
        # the plan belonged to the finished step: replan now; until a delayed plan arrives, hold this
        # plan's next step (with no delay the new plan is in effect at once)
        self.plan = plan.next_step() if cfg.planner_latency != 0 else None
        keep, side = deque(), side_sign(self.stance)
        for p in self.pending:  # plans made for the finished stance are stale
            if p[1] == side:
                keep.append(p)
            elif isinstance(p[2], int):
                self.remote.discard(p[2])
        self.pending = keep
        self.replan_due = True
        if cfg.steps_after and self.push_time is not None and d.time >= self.push_end \
                and sum(1 for s_ in self.steps if s_["time"] >= self.push_end) >= cfg.steps_after:
            return False
        return True

    # ------------------------------------------------------------------ every tick
    def check_fall(self, k) -> bool:
        """Instability (raises), fall and leg-contact checks; returns False to end the run on a fall."""
        cfg = self.cfg
        tilt = self.plant.tilt()
        if k >= self.n_settle:
            self.err_h.append(self.plant.com[2] - self.H)
            self.err_ori.append(tilt)
        reason, contacts = self.plant.fall_check(cfg.fall_height, cfg.fall_tilt, tilt)
        self.leg_contacts += contacts
        if reason and not self.fell:
            self.fell, self.fall_time, self.fall_reason = True, self.d.time, reason
            if cfg.stop_on_fall:
                return False
        return True

    def record(self) -> bool:
        """One trace sample; returns False to end the run at a sure violation of the online watch."""
        d, idx, tr = self.d, self.idx, self.trace
        com = self.plant.com
        vcom = self.plant.com_vel()
        sw = self.plant.foot_pivot(1 - self.stance)
        sf, w = self.stance_foot, self.w
        if self.plan is not None and self.swing_ref is not None:
            self.last_target = (float(self.plan.footholds[0][0]), float(self.plan.footholds[0][1]))
        # no plan yet (standing) -> the swing foot itself; right after a touchdown, before the next
        # plan -> the foothold just planned (held): never NaN, so the CSV stays checkable
        tg = self.last_target if self.last_target is not None else (float(sw[0]), float(sw[1]))
        f_left, f_right = self.plant.foot_normal_forces()
        push = d.xfrc_applied[idx.pelvis]
        t = d.time
        # the values in the order of _ROW (one tuple, no dict: this runs at 100 Hz)
        row = (t, com[0], com[1], com[2], vcom[0], vcom[1], sf[0], sf[1], float(side_sign(self.stance)), sw[0], sw[1],
               t - self.t_td, 1.0 if self.keyframe_pending else 0.0,
               vcom[0] ** 2 - w * w * (com[0] - sf[0]) ** 2, vcom[1] ** 2 - w * w * (com[1] - sf[1]) ** 2,
               d.qpos[2], float(f_left > 1.0), float(f_right > 1.0), tg[0], tg[1], float(push[0]), float(push[1]),
               self.plant.tilt(), sw[2] - sf[2])
        for column, i in self._rec_cols:
            column.append(row[i])
        self.keyframe_pending = False
        if self.watch is not None and self.violation is None:
            # Times are re-based on the trace's first sample: the spec's t = 0 is the start of walking.
            if self.watch.update(d.time - tr["time"][0], {s: tr[s][-1] for s in self.watch.signals}):
                self.violation = {"time": d.time, "reason": self.watch.reason}
                if self.cfg.stop_on_violation:
                    return False
        return True

    def tick(self, k) -> bool:
        """One 2 kHz step; False when the run ends."""
        if not self._head(k):
            return False
        self._control(self.d, self.cmd)
        self._step2(self.m, self.d)
        return self._tail(k)

    def _head(self, k) -> bool:
        """The part of tick ``k`` before the controller: the end of walking (False), ``mj_step1``, the phases,
        the planner and the command, the push."""
        t = k * self.dt
        if self.walk_k is not None and k - self.walk_k >= self.n_walk:
            return False
        self._step1(self.m, self.d)
        build = self._will_solve() if self._will_solve is not None else True  # the command is only read on QP ticks
        if self.phase != "walk":  # the start-up phases (walking is the common case: one test)
            if self.phase == "settle" and k >= self.n_settle:
                self.phase = "lean"
            elif self.phase == "lean" and k >= self.n_settle + self.n_shift:
                self.phase, self.launch_k = "launch", k
            if build:
                if self.phase == "settle":
                    self.settle()
                elif self.phase == "lean":
                    self.weight_shift(t)
                else:
                    self.launch(k, t)  # may start walking: then this tick walks already
        if self.phase == "walk":
            self.walk_tick(k, t, build)
        if self.push_time is not None:
            self.push(t)
        return True

    def _tail(self, k, fall_done=False) -> bool:
        """The part of tick ``k`` after the physics step: touchdown, fall check (unless ``fall_done``: the
        walking kernel's found nothing), trace, frames."""
        # touchdown's first test (the first half of a step cannot end it) made here: it runs every tick
        if self.swing_ref is not None and (self.plan is not self._td_plan or self.d.time - self.t_td > self._td_half) \
                and not self.touchdown():
            return False
        if k % 10 == 0 and not fall_done and not self.check_fall(k):
            return False
        # one uniform grid: from the start of walking, or (trace_from_start) from t = 0 throughout
        cfg = self.cfg
        anchor = 0 if cfg.trace_from_start else (self.walk_k or 0)
        if (self.swing_ref is not None or cfg.trace_from_start) and (k - anchor) % self.trace_every == 0:
            if not self.record():
                return False
        if cfg.record_frames is not None and k % self.frame_every == 0:
            tr0 = _time.perf_counter()
            cfg.record_frames(self.m, self.d)
            self.render_time += _time.perf_counter() - tr0  # excluded from the real-time factor
        return True

    def _kernel_ready(self) -> bool:
        """Whether the walking kernel can take the next tick: walking, a plan, no replan due, the controller
        bound to this ``MjData`` in a walking contact mode."""
        wbc = self.wbc
        if self.phase == "walk" and (self.swing_ref is None or self.plan is None or self.replan_due):
            return False
        return wbc._data is self.d and wbc._key in _KEYS and (wbc._proj_key is None or wbc._proj_key in _KEYS)

    def _kernel_run(self, kernel, k, k1, stop_every, pbar_every, resume=False):
        """Ticks ``k`` .. in the kernel; returns (next tick, event) (:mod:`stlc.sim.fastloop`)."""
        wbc, plan, cfg = self.wbc, self.plan, self.cfg
        I, D = kernel.I, kernel.D
        proj = -1 if wbc._proj_key is None else _KEYS[wbc._proj_key]
        if self.phase != "walk":  # settle, lean, launch: the kernel takes the ticks between command builds
            end = self.n_settle if self.phase == "settle" else (
                self.n_settle + self.n_shift if self.phase == "lean" else 1 << 62)
            _CONTROLLER.put(I, tick=wbc._tick, tick_law=wbc._tick_law, key=_KEYS[wbc._key], proj_key=proj,
                            n_fail=wbc.n_fail, last_ok=1)
            lean_c = self.phase == "lean" and self.shift_coef is not None  # the lean's builds in C too
            _STARTUP_INTS.put(I, trace_every=self.trace_every, anchor=0, stop_every=stop_every, pbar_every=pbar_every,
                              timing=wbc.solve_times is not None, n_times=0, startup=1, phase_end=end,
                              trace=cfg.trace_from_start, fall_done=0, n_err=0, leg_contacts=0, n_settle=self.n_settle)
            I[_LEAN_C] = lean_c
            D[_T_CMD] = wbc._t_cmd
            _FALL.put(D, fall_height=cfg.fall_height, fall_tilt=cfg.fall_tilt, H=self.H)
            if lean_c:
                c = self.shift_coef.tolist()
                _LEAN.put(D, c0=c[0], c1=c[1], c2=c[2], c3=c[3], c4=c[4], c5=c[5], shift_x=self.shift_x)
                cmd = self.cmd
                mx = cmd.max_normal
                kernel.sw_block[:] = (math.cos(0.5 * cmd.yaw), math.sin(0.5 * cmd.yaw), mx[0], mx[1], 1.0,
                                      False, False, True, True, True, True)
        else:
            if plan is not self._td_plan:  # touchdown()'s conversion of the planned step time, made here
                T_plan = float(plan.step_durations[0])
                self._td_plan, self._td_T, self._td_half = plan, T_plan, 0.5 * T_plan
            stance = self.stance
            swing = 1 - stance
            push = cfg.push
            push_armed = push is not None and self.push_time is None
            ref = self.swing_ref
            rel = self._rel_ends[swing]
            f0 = plan.footholds[0]
            sf = self.stance_foot
            pend = self.pending
            I[_LEAN_C] = 0
            _WALK_INTS.put(
                I, tick=wbc._tick, tick_law=wbc._tick_law, key=_KEYS[wbc._key], proj_key=proj, n_fail=wbc.n_fail,
                last_ok=1, stance=stance, has_pending=1 if pend else 0, replan_due=0,
                path=getattr(plan, "swing_path", None) is not None, push_armed=push_armed,
                push_after_ok=push_armed and (self.t_td - self.walk_start) >= push.after,
                push_started=self.push_time is not None, push_on=self.push_on, walk_k=self.walk_k,
                n_walk=self.n_walk, plan_every=self.plan_every, trace_every=self.trace_every,
                anchor=0 if cfg.trace_from_start else self.walk_k, stop_every=stop_every, pbar_every=pbar_every,
                timing=wbc.solve_times is not None, n_times=0, startup=0, phase_end=0, trace=1, fall_done=0,
                n_err=0, leg_contacts=0, n_settle=self.n_settle)
            (x0, y0, z0), (x1, y1, z1) = ref._p0[0], ref._p0[1]
            _WALK_DOUBLES.put(
                D, t_cmd=wbc._t_cmd, t_td=self.t_td, next_pending=pend[0][0] if pend else 0.0, T=self._td_T,
                td_half=self._td_half, fx=float(f0[0]), fy=float(f0[1]), com_height=plan.com_height, sf0=sf[0],
                sf1=sf[1], w2=self.w * self.w, push_phaseT=push.phase * plan.step_durations[0] if push_armed else 0.0,
                push_end=self.push_end, x0=x0, y0=y0, z0=z0, x1=x1, y1=y1, z1=z1, h=ref.h, z_end=ref.z_end,
                v_down=ref.v_down, rx00=rel[0][0], ry00=rel[0][1], rx01=rel[1][0], ry01=rel[1][1], r=self.r,
                td_force=cfg.touchdown_force, td_force_late=cfg.touchdown_force_late, fall_height=cfg.fall_height,
                fall_tilt=cfg.fall_tilt, H=self.H, c0=0.0, c1=0.0, c2=0.0, c3=0.0, c4=0.0, c5=0.0, shift_x=0.0)
            cmd = self.cmd
            mx = cmd.max_normal
            kernel.sw_block[:] = (math.cos(0.5 * cmd.yaw), math.sin(0.5 * cmd.yaw), mx[0], mx[1], 0.0,
                                  swing == LEFT, swing == RIGHT, stance == LEFT, stance == LEFT, stance == RIGHT,
                                  stance == RIGHT)
        I[_RESUME] = resume
        k_next = kernel._run(*kernel._args, k, k1)
        tick, tick_law, key, proj_key, n_fail, last_ok = _CONTROLLER.get(I)
        wbc._tick, wbc._tick_law = tick, tick_law
        wbc._key = _WALK_KEYS[key]
        wbc._proj_key = None if proj_key < 0 else _WALK_KEYS[proj_key]
        wbc.n_fail = n_fail
        wbc.last_status = "ok" if last_ok else "non-finite torque"
        wbc._t_cmd = float(D[_T_CMD])
        n_times = int(I[_N_TIMES])
        if n_times:
            wbc.solve_times.extend(kernel.times[:n_times].tolist())
        n_err = int(I[_N_ERR])
        if n_err:  # the fall checks the kernel made
            self.err_h.extend(kernel.err_h[:n_err].tolist())
            self.err_ori.extend(kernel.err_ori[:n_err].tolist())
        self.leg_contacts += int(I[_N_ERR + 1])
        return k_next, int(I[_EVENT])

    def run(self, start: int = 0, stop=None, stop_every: int = 500) -> RunResult:
        """Ticks ``start`` .. the end (``start`` > 0: a loop copied after tick ``start - 1``, see
        :class:`stlc.sim.fork.PushFork`; wall and CPU time, and so the real-time factor, cover only
        the simulated time from there). ``stop``: called with this loop every ``stop_every`` ticks,
        True ends the run there (e.g. a verdict already decided, :class:`stlc.loco.limits.FailureWatch`);
        it may read the loop, never change it."""
        cfg = self.cfg
        pbar = None
        if cfg.progress:
            try:
                from tqdm import tqdm

                pbar = tqdm(total=round(cfg.settle + cfg.shift + 0.3 + cfg.duration, 1), unit="sim s", leave=False)
            except ImportError:
                pbar = None
        wall0, cpu0, sim0 = _time.perf_counter(), _time.process_time(), self.d.time
        n_total, kernel = self.n_total, walk_kernel(self) if self.fast else None
        try:
            k, resume = start, False
            while k < n_total:
                if kernel is not None and (resume or self._kernel_ready()):
                    # ticks in C (stlc.sim.fastloop) until one needs Python: its head (here; the kernel then
                    # resumes the tick after the latch) or its tail (after the kernel's physics step)
                    k_next, event = self._kernel_run(kernel, k, n_total, stop_every if stop is not None else 0,
                                                     2000 if pbar is not None else 0, resume)
                    resume = False
                    if event == DONE:
                        k = k_next
                        continue
                    if event == TAIL:
                        k = k_next - 1
                        more = self._tail(k, kernel.I[_FALL_DONE])
                    else:
                        k = k_next
                        more = self._head(k)
                        if more:
                            self.wbc.latch(self.d, self.cmd)
                            if self._kernel_ready():
                                resume = True
                                continue
                            self.wbc.control_latched(self.d)
                            self._step2(self.m, self.d)
                            more = self._tail(k)
                else:
                    more = self.tick(k)
                if not more:
                    break
                if stop is not None and k % stop_every == 0 and stop(self):
                    self.stopped_at = self.d.time
                    break
                if pbar is not None and k % 2000 == 0 and k:
                    pbar.update(1.0)
                k += 1
            wall = _time.perf_counter() - wall0 - self.render_time
            cpu = _time.process_time() - cpu0 - self.render_time
            if self.remote is not None:  # the child's solve times and stats, and its CPU time
                self.remote.drain()
                self.plan_times = list(self.remote.times)
                self.plan_overruns = sum(1 for x in self.plan_times if x > self.plan_budget)
                cpu += self.remote.cpu_time
            return self.finish(wall, cpu, self.d.time - sim0)
        finally:  # also on an error: no progress bar or planner process left behind
            if pbar is not None:
                pbar.close()
            if self.remote is not None:
                self.remote.close()

    def finish(self, wall: float, cpu: float, span: float | None = None) -> RunResult:
        """The run's result; ``span``: the simulated time that ``wall`` and ``cpu`` cover (all of it by
        default)."""
        sim_time = self.d.time
        span = sim_time if span is None else span
        trace = {k: np.asarray(v, dtype=float) for k, v in self.trace.items()}
        steps = self.steps
        tracking = tracking_summary(trace, steps, self.td_err, self.err_h, self.err_ori)
        res = RunResult(fell=self.fell, fall_time=self.fall_time, fall_reason=self.fall_reason, sim_time=sim_time,
                        wall_time=wall, rtf=span / wall if wall > 0 else float("inf"), steps=steps, trace=trace,
                        push_time=self.push_time, leg_contacts=self.leg_contacts,
                        qp_failures=getattr(self.wbc, "n_fail", 0), tracking=tracking, config=self.cfg,
                        planner_overruns=self.plan_overruns, planner_budget_s=self.plan_budget,
                        stopped_at=self.stopped_at)
        pst = self.remote.stats() if self.remote is not None else getattr(self.planner, "stats", None)
        if isinstance(pst, dict):  # e.g. the STL-MPC's solve / fallback counters (scalars only)
            res.planner_stats = {k: v for k, v in pst.items() if isinstance(v, (int, float))}
        res.timing = {"planner_s": np.asarray(self.plan_times), "qp_s": np.asarray(getattr(self.wbc, "solve_times", None) or []),
                      "cpu_s": cpu, "rtf_cpu": span / cpu if cpu > 0 else float("inf")}
        if self.watch is not None:
            self.watch.finish()
            v = self.violation
            res.monitor = {"violated": self.watch.violated, "robustness_bound": self.watch.bound,
                           "reason": self.watch.reason, "skipped": list(self.watch.skipped),
                           "stopped_at": v["time"] if v else None}
        if self.cfg.check_spec:
            res.check = check_trace(trace, params={"w": self.w})
        return res
