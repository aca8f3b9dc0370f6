"""Reduced-order closed-loop simulator: point-mass LIPM walking on planned steps, with a push.

The plant is the enhanced LIPM of :mod:`stlc.loco.lipm` in world coordinates: the CoM moves as a
pendulum about the stance foot at constant height H, the swing foot moves with the velocity the
controller commands (per-axis limit ``gait.u_max``), and touchdown happens at the time the
controller asked for (its ``t_remaining``): the swing foot becomes the stance foot (reset map).
A push is a constant horizontal force on the CoM over [t_push, t_push + duration), so the flow stays
exact (a constant force only shifts the pendulum's pivot by F / (m w^2)). Event times (touchdown,
push start and end) split the integration step, so they are exact too; only the controller's
zero-order hold is sampled.

Failure modes the plant itself detects (independently of the controllers' own models):
- fall: the CoM is further than ``gait.reach_max`` from the stance foot (the leg cannot reach);
- leg-leg contact: the feet come closer than ``collision_distance`` while one swings, or a
  foothold is crossed deeper than ``gait.cross_max`` past the stance foot.

The recorded trace has the signal names of ``specs/loco/signals.stl`` at a uniform dt, plus
``swing_z`` (``TRACE_EXTRA``: the swing foot's height, which ``no_leg_contact`` of
``specs/loco/collision.stl`` needs): the point mass plans its swing foot in the plane, so its height is
the swing profile the STL-MPC's collision model assumes, z = 16 h s^2 (1 - s)^2
(:func:`stlc.collision.swing.swing_height`, h = ``MpcConfig.swing_height``) at the step's progress
s = t_step / (t_step + t_remaining), t_remaining the time to the touchdown the held command asks for;
the same for every controller. :func:`evaluate_recovery` checks the trace with the numpy reference
monitor against the locomotion specs (``specs/loco/loco.stl``, or ``recovery.stl`` with the upright
clause of ``upright.stl``, whose ``pelvis_tilt`` -- ``POINT_MASS_SIGNALS`` -- is 0 for a point mass,
which has no attitude, and the learned leg clearance of ``collision.stl``).
"""

from __future__ import annotations

import csv
import math
import os
from dataclasses import dataclass, field
from typing import Callable, Optional

import numpy as np

from ..collision.swing import swing_height
from .limits import Recovery, judge_recovery
from .lipm import NUMPY, Gait, flow, orbital_energy, periodic_touchdown_state, reset
from .mpc_config import MpcConfig
from .push import Push
from .spec import default_spec_path, load_loco_spec, signal_names, spec_params
from .state import ReducedState

#: signals of the specs beyond signals.stl that the point mass has as constants (specs/loco/upright.stl)
POINT_MASS_SIGNALS = {"pelvis_tilt": 0.0}
#: signals recorded beyond signals.stl: the swing foot's height (specs/loco/collision.stl)
TRACE_EXTRA = ("swing_z",)
#: the swing apex of the recorded swing height [m]: the one the STL-MPC's swing model assumes
SWING_HEIGHT = MpcConfig.swing_height

__all__ = [
    "SIGNALS", "POINT_MASS_SIGNALS", "TRACE_EXTRA", "SWING_HEIGHT", "recorded_signals", "Push", "ReducedState",
    "Trace", "SimResult", "simulate", "default_spec_path",
    "load_loco_spec", "spec_params", "evaluate_recovery", "Recovery",
]


def __getattr__(name):
    # ``SIGNALS``: the names of specs/loco/signals.stl, read on first use (it loads the spec)
    if name == "SIGNALS":
        return signal_names()
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def recorded_signals() -> tuple:
    """The trace's columns: the signals of specs/loco/signals.stl, then ``TRACE_EXTRA``."""
    return signal_names() + TRACE_EXTRA


@dataclass
class Trace:
    """Uniformly sampled signals (``SIGNALS``) plus the time column; arrays of equal length."""

    dt: float
    time: np.ndarray
    signals: dict

    def __len__(self) -> int:
        return len(self.time)

    def keyframe_indices(self) -> np.ndarray:
        return np.flatnonzero(self.signals["keyframe"] > 0.5)

    def write_csv(self, path: str | os.PathLike) -> None:
        names = recorded_signals()
        cols = ["time", *names]
        with open(path, "w", newline="") as fh:
            wr = csv.writer(fh)
            wr.writerow(cols)
            data = np.column_stack([self.time] + [self.signals[n] for n in names])
            for row in data:
                wr.writerow([f"{v:.9g}" for v in row])


@dataclass
class SimResult:
    trace: Trace
    fallen: bool
    collided: bool
    reason: str
    touchdown_times: list
    push: Optional[Push]
    push_window: tuple            # (t_start, t_end) or (nan, nan)
    controller_stats: dict
    commands: list = field(default_factory=list)   # (t, FootCommand) per controller call, if kept


def _record(rec: dict, st: ReducedState, gait: Gait, keyframe: bool, t_remaining: float) -> None:
    w = gait.w
    com = st.foot + st.p
    sw = st.foot + st.s
    # the step's progress s = t_step / (t_step + t_remaining), as in the MPC's swing model
    d = st.t_step + max(t_remaining, 0.0)
    s = st.t_step / d if d > 0 else 0.0
    vals = {
        "com_x": com[0], "com_y": com[1], "com_vx": st.v[0], "com_vy": st.v[1], "foot_x": st.foot[0],
        "foot_y": st.foot[1], "stance": float(st.side), "swing_x": sw[0], "swing_y": sw[1], "t_step": st.t_step,
        "keyframe": 1.0 if keyframe else 0.0, "sigma_x": orbital_energy(st.p[0], st.v[0], w),
        "sigma_y": orbital_energy(st.p[1], st.v[1], w), "pelvis_z": gait.H + gait.pelvis_offset,
        "swing_z": swing_height(min(s, 1.0), SWING_HEIGHT),
    }
    for name in rec:
        rec[name].append(float(vals[name]))


def simulate(
    controller: Callable,
    gait: Gait | None = None,
    push: Push | None = None,
    *,
    steps_after_push: int = 5,
    max_time: float = 6.0,
    dt: float = 0.005,
    control_dt: float = 0.02,
    collision_distance: float = 0.08,
    initial_side: int = 1,
    keep_commands: bool = False,
    on_tick: Callable | None = None,
) -> SimResult:
    """Walk the reduced model under ``controller`` and return the trace.

    The walk starts on the nominal periodic gait right after a touchdown onto foot ``initial_side``
    at the world origin, so the third stance (``push.step == 2``) is again a left stance.
    The controller is called every ``control_dt`` and right after each touchdown; between calls its
    command is held. The run stops after ``steps_after_push`` touchdowns following the end of the
    push (or ``max_time``, or a fall / leg contact).
    """
    gait = gait or Gait()
    w = gait.w
    x0 = periodic_touchdown_state(gait, initial_side)
    # centred on the treadmill: the feet at +-W/2
    st = ReducedState(p=x0[0:2].copy(), v=x0[2:4].copy(), s=x0[4:6].copy(), side=initial_side, t_step=0.0,
                      foot=np.array([0.0, initial_side * 0.5 * gait.width]), t=0.0)
    rec = {n: [] for n in recorded_signals()}
    times = []
    _record(rec, st, gait, True, 0.0)
    times.append(0.0)
    if hasattr(controller, "reset"):
        controller.reset()

    touchdowns: list = []
    push_t0 = push_t1 = math.nan
    accel_push = np.zeros(2)
    if push is not None:
        accel_push = push.force / gait.mass * np.array(push.unit())
        if push.step == 0:
            push_t0 = push.phase * gait.T
            push_t1 = push_t0 + push.duration

    commands = []
    cmd = controller(st)
    t_cmd = 0.0
    if keep_commands:
        commands.append((0.0, cmd))
    fallen = collided = False
    reason = "ok"
    n_steps = 0
    keyframe_pending = False
    eps = 1e-9

    def x6():
        return np.concatenate([st.p, st.v, st.s])

    def t_remaining():
        # to the touchdown the held command asks for; right after a touchdown, before the new step's
        # first command (the controller is called right after this sample), the nominal step time
        # stands in (t_step < dt there: the height is below 1 mm either way)
        return t_cmd + cmd.t_remaining - st.t if cmd is not None else gait.T - st.t_step

    n_ticks = int(round(max_time / dt))
    for tick in range(1, n_ticks + 1):
        t_end = tick * dt
        touched = False
        while st.t < t_end - eps:
            t_td = t_cmd + cmd.t_remaining if cmd is not None else math.inf
            events = [t_end]
            if t_td > st.t + eps:
                events.append(t_td)
            for te in (push_t0, push_t1):
                if math.isfinite(te) and te > st.t + eps:
                    events.append(te)
            t_next = min(events)
            if t_td <= st.t + eps:
                t_next = st.t          # touchdown is due now
            h = t_next - st.t
            if h > 0:
                mid = st.t + 0.5 * h
                a = accel_push if (push_t0 <= mid < push_t1) else np.zeros(2)
                u = cmd.u_at(st.t - t_cmd) if cmd is not None else np.zeros(2)
                u = np.clip(np.nan_to_num(u), -gait.u_max, gait.u_max)
                x = flow(x6(), u, w, h, accel=a, ops=NUMPY)
                st.p, st.v, st.s = x[0:2], x[2:4], x[4:6]
                st.t = t_next
                st.t_step += h
                # the plant's own checks, at every sub-step
                if math.hypot(*st.p) > gait.reach_max:
                    fallen, reason = True, f"fall: CoM {math.hypot(*st.p):.2f} m from the stance foot at t={st.t:.3f} s"
                    break
                if math.hypot(*st.s) < collision_distance:
                    collided, reason = True, f"leg contact: feet {math.hypot(*st.s):.3f} m apart at t={st.t:.3f} s"
                    break
            if cmd is not None and abs(st.t - t_td) <= eps:
                # touchdown: the swing foot becomes the stance foot
                q = -st.side * st.s[1]
                if q < -gait.cross_max - 1e-3:
                    collided, reason = True, f"leg contact: crossed {-q:.3f} m past the stance foot at t={st.t:.3f} s"
                    break
                foot_new = st.foot + st.s
                x = reset(x6(), ops=NUMPY)
                st.p, st.v, st.s = x[0:2], x[2:4], x[4:6]
                st.foot = foot_new
                st.side = -st.side
                st.t_step = 0.0
                touchdowns.append(st.t)
                n_steps += 1
                keyframe_pending = touched = True
                cmd = None    # the held command belonged to the finished step
                if push is not None and push.step == n_steps and not math.isfinite(push_t0):
                    push_t0 = st.t + push.phase * gait.T
                    push_t1 = push_t0 + push.duration
        if fallen or collided:
            _record(rec, st, gait, keyframe_pending, t_remaining())
            times.append(st.t)
            break
        _record(rec, st, gait, keyframe_pending, t_remaining())
        times.append(t_end)
        keyframe_pending = False
        st.t = t_end
        if push is not None and math.isfinite(push_t1):
            after = [td for td in touchdowns if td >= push_t1]
            if len(after) >= steps_after_push:
                break
        elif push is None and n_steps >= 2 + steps_after_push:
            break
        if touched or cmd is None or t_end - t_cmd >= control_dt - eps:
            cmd = controller(st)
            t_cmd = st.t
            if keep_commands:
                commands.append((st.t, cmd))
            if on_tick is not None:
                on_tick(st, cmd)

    trace = Trace(dt=dt, time=np.asarray(times), signals={n: np.asarray(v) for n, v in rec.items()})
    if fallen or collided:
        # the last sample may sit off the uniform grid: snap it so the trace stays uniform
        trace.time[-1] = trace.time[-2] + dt if len(trace.time) > 1 else 0.0
    stats = dict(getattr(controller, "stats", {}))
    return SimResult(trace, fallen, collided, reason, touchdowns, push, (push_t0, push_t1), stats, commands)


# --------------------------------------------------------------------------------------------
# Checking a trace against the specification (the criterion itself: stlc.loco.limits)


def evaluate_recovery(result: SimResult, doc, recovery_steps: int = 2, walk_on_keyframes: int = 2) -> Recovery:
    """:func:`stlc.loco.limits.judge_recovery` of a reduced-model walk (a fall or a leg contact fails it);
    the spec's signals that a point mass has as constants (``POINT_MASS_SIGNALS``) are added."""
    tr = result.trace
    signals = dict(tr.signals)
    for name, value in POINT_MASS_SIGNALS.items():
        if name in doc.signals and name not in signals:
            signals[name] = np.full(len(tr.time), value)
    return judge_recovery(tr.time, signals, tr.dt, doc, result.push_window,
                          failed=result.fallen or result.collided, reason=result.reason,
                          recovery_steps=recovery_steps, walk_on_keyframes=walk_on_keyframes)
