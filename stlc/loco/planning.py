"""The plan interface between reduced-order planners and the whole-body controller, and the one
adapter that puts any :mod:`stlc.loco` controller behind it.

Interface
---------
A planner is any object with ``plan(state: ReducedState, t: float) -> Plan`` (the :class:`Planner`
protocol; :class:`stlc.loco.state.ReducedState`). The closed loop (:mod:`stlc.sim.loop`) calls it at
``rate_hz`` during walking and right after every touchdown, and holds the last :class:`Plan`
between calls; an optional ``reset()`` is called at the start of each run. World coordinates, SI.

:class:`Plan` holds ``footholds`` (k, 2): ``footholds[0]`` is where the *current swing foot* lands,
``footholds[1]`` the step after, and so on; ``step_durations`` (k,): ``step_durations[0]`` is the
total duration of the *current* step measured from its touchdown (so the planned touchdown time is
``t_plan - state.t_in_step + step_durations[0]``), the rest are the durations of the following
steps; ``com_height`` is the CoM height reference and ``com_vel`` (2,) the horizontal CoM velocity
the plan is aiming for. Optional ``swing_path`` (n, 3) rows ``(t, x, y)``: where the swing foot
should be horizontally at absolute time t until touchdown (the STL-MPC's knots: a path that keeps out
of the stance foot's collision ellipse when legs cross); without it the controller uses a min-jerk
straight line to ``footholds[0]``.

Adapter
-------
The loco controllers (:class:`~stlc.loco.alip.AlipFootPlacement`, :class:`~stlc.loco.mpc.StlMpc`)
answer a :class:`~stlc.loco.alip.FootCommand` (foothold relative to the stance foot, time to
touchdown, swing velocities over knots and, for the MPC, the whole plan). :class:`LocoPlanner` is
the only translation from one to the other (the Cassie STL-MPC planner,
:class:`stlc.sim.planner.StlMpcPlanner`, is a :class:`LocoPlanner` around a tuned
:class:`~stlc.loco.mpc.StlMpc`).
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Optional, Protocol, runtime_checkable

import numpy as np

from .alip import AlipFootPlacement
from .lipm import Gait
from .state import ReducedState

__all__ = ["Plan", "Planner", "LocoPlanner", "nominal_step_length"]


@dataclass(frozen=True)
class Plan:
    """A plan from a reduced-order planner; see the module docstring for the conventions."""

    footholds: np.ndarray  # (k, 2) world xy; [0] = where the current swing foot lands
    step_durations: np.ndarray  # (k,) [0] = total duration of the current step
    com_height: float
    com_vel: np.ndarray  # (2,) horizontal CoM velocity aimed for
    stance_side: int  # stance side the plan was made for (+1 left, -1 right)
    t_plan: float  # time the plan was made
    swing_path: Optional[np.ndarray] = None  # optional (n, 3): absolute time, world x, y of the swing foot

    def touchdown_time(self, t_in_step_at_plan: float) -> float:
        return self.t_plan - t_in_step_at_plan + float(self.step_durations[0])

    def next_step(self) -> Optional["Plan"]:
        """The plan's continuation after its first touchdown (the step after, for the new stance),
        or None when it plans one step only."""
        if len(self.footholds) < 2:
            return None
        return Plan(footholds=np.asarray(self.footholds)[1:], step_durations=np.asarray(self.step_durations)[1:],
                    com_height=self.com_height, com_vel=self.com_vel, stance_side=-self.stance_side,
                    t_plan=self.t_plan)


@runtime_checkable
class Planner(Protocol):
    """What the closed loop needs from a planner."""

    rate_hz: float

    def plan(self, state: ReducedState, t: float) -> Plan:  # pragma: no cover - protocol
        ...


def nominal_step_length(gait: Gait, v_des: float | None = None) -> float:
    """Step length of the periodic gait with step-switch velocity ``v_des`` (default the gait's)."""
    v = gait.v_des if v_des is None else v_des
    return float(2 * (v / np.cosh(gait.w * gait.T / 2)) * np.sinh(gait.w * gait.T / 2) / gait.w)


class LocoPlanner:
    """``Planner`` adapter: ``LocoPlanner(controller, gait, rate_hz).plan(state, t) -> Plan``.

    ``footholds[0]`` and ``step_durations[0]`` come from the controller's command; when the command
    carries an MPC plan its later footholds and durations follow, otherwise (ALIP) the nominal gait
    continues from ``footholds[0]`` for logging. ``com_vel`` is the gait's step-switch velocity.
    With ``follow_swing_path`` a command with several swing-velocity knots becomes the plan's
    ``swing_path`` (the knots integrated from the swing foot, ending exactly on ``footholds[0]``).
    """

    def __init__(self, controller=None, gait: Gait | None = None, rate_hz: float = 30.0,
                 follow_swing_path: bool = True):
        self.gait = gait or getattr(controller, "gait", None) or Gait()
        self.controller = controller if controller is not None else AlipFootPlacement(self.gait, 1.0 / rate_hz)
        self.rate_hz = rate_hz
        self.follow_swing_path = follow_swing_path

    @property
    def stats(self) -> dict:
        return getattr(self.controller, "stats", {})

    def reset(self) -> None:
        if hasattr(self.controller, "reset"):
            self.controller.reset()

    def plan(self, state: ReducedState, t: float) -> Plan:
        ls = state if state.t == t else dataclasses.replace(state, t=float(t))
        cmd = self.controller(ls)
        foot = np.asarray(ls.foot, dtype=float)
        first = foot + np.asarray(cmd.foothold, dtype=float)
        d0 = ls.t_step + float(cmd.t_remaining)
        mp = cmd.plan
        if mp is not None and getattr(mp, "footholds", None) is not None:
            footholds = np.asarray(mp.footholds, dtype=float).reshape(-1, 2).copy()
            durations = np.asarray(mp.durations, dtype=float).copy()
            footholds[0], durations[0] = first, d0
        else:
            g = self.gait
            step = nominal_step_length(g)
            fh, side = [first], -ls.side
            for _ in range(2):
                side = -side
                fh.append(fh[-1] + np.array([step, side * g.width]))
            footholds = np.array(fh)
            durations = np.array([d0, g.T, g.T])
        return Plan(footholds=footholds, step_durations=durations, com_height=self.gait.H,
                    com_vel=np.array([self.gait.v_des, 0.0]), stance_side=ls.side, t_plan=float(t),
                    swing_path=self._swing_path(cmd, ls, footholds[0], t))

    def _swing_path(self, cmd, state: ReducedState, target: np.ndarray, t: float):
        """The command's swing velocities u_k, piecewise constant over ``knot_dt`` from now, as a path."""
        u = np.asarray(cmd.u_knots, dtype=float).reshape(-1, 2)
        if not (self.follow_swing_path and len(u) > 1 and cmd.knot_dt > 0 and np.all(np.isfinite(u))):
            return None
        pts = np.asarray(state.swing_foot, dtype=float) + np.vstack([np.zeros(2), np.cumsum(u * cmd.knot_dt, axis=0)])
        pts[-1] = target  # end exactly on the planned foothold
        times = t + cmd.knot_dt * np.arange(len(pts))
        return np.column_stack([times, pts])
