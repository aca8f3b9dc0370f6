"""Any :mod:`stlc.loco` controller behind the simulator's :class:`stlc.sim.planner.Planner` protocol.

The loco controllers (:class:`~stlc.loco.alip.AlipFootPlacement`, :class:`~stlc.loco.mpc.StlMpc`)
take the stance-foot-frame reduced state ``(p, v, s, side, t_step, foot, t)`` and answer a
:class:`~stlc.loco.alip.FootCommand` (foothold relative to the stance foot, time to touchdown and,
for the MPC, the whole plan). The whole-body simulator (issue 5) asks ``plan(state, t) -> Plan`` with
world-frame footholds and step durations measured from the current step's touchdown. This adapter is
the only translation between the two; it reads ``stlc/sim/planner.py`` and never changes it.
(``stlc.sim.planner.StlMpcPlanner`` is the simulator engineer's own adapter for the MPC alone.)
"""

from __future__ import annotations

import numpy as np

from .alip import AlipFootPlacement
from .lipm import Gait
from .reduced_sim import ReducedState as LocoState

__all__ = ["LocoPlanner", "to_loco_state"]


def to_loco_state(state, t: float) -> LocoState:
    """``stlc.sim.planner.ReducedState`` (world frame) -> the loco controllers' stance-foot frame."""
    foot = np.asarray(state.stance_foot, dtype=float)[:2]
    return LocoState(p=np.asarray(state.com_pos, dtype=float)[:2] - foot,
                     v=np.asarray(state.com_vel, dtype=float)[:2],
                     s=np.asarray(state.swing_foot, dtype=float)[:2] - foot,
                     side=int(state.stance_side), t_step=float(state.t_in_step), foot=foot, t=float(t))


class LocoPlanner:
    """``Planner`` adapter: ``LocoPlanner(controller, gait, rate_hz).plan(state, t) -> Plan``.

    ``footholds[0]`` and ``step_durations[0]`` come from the controller's command; when the command
    carries an MPC plan its later footholds and durations follow, otherwise (ALIP) the nominal gait
    continues from ``footholds[0]`` for logging. ``com_vel`` is the gait's step-switch velocity.
    """

    def __init__(self, controller=None, gait: Gait | None = None, rate_hz: float = 30.0):
        self.gait = gait or getattr(controller, "gait", None) or Gait()
        self.controller = controller if controller is not None else AlipFootPlacement(self.gait, 1.0 / rate_hz)
        self.rate_hz = rate_hz

    @property
    def stats(self) -> dict:
        return getattr(self.controller, "stats", {})

    def plan(self, state, t: float):
        from stlc.sim.planner import Plan

        ls = to_loco_state(state, t)
        cmd = self.controller(ls)
        first = ls.foot + np.asarray(cmd.foothold, dtype=float)
        d0 = ls.t_step + float(cmd.t_remaining)
        mp = cmd.plan
        if mp is not None and getattr(mp, "footholds", None) is not None:
            footholds = np.asarray(mp.footholds, dtype=float).reshape(-1, 2).copy()
            durations = np.asarray(mp.durations, dtype=float).copy()
            footholds[0], durations[0] = first, d0
        else:
            g = self.gait
            step = 2 * (g.v_des / np.cosh(g.w * g.T / 2)) * np.sinh(g.w * g.T / 2) / g.w
            fh, side = [first], -ls.side
            for _ in range(2):
                side = -side
                fh.append(fh[-1] + np.array([step, side * g.width]))
            footholds = np.array(fh)
            durations = np.array([d0, g.T, g.T])
        return Plan(footholds=footholds, step_durations=durations, com_height=self.gait.H,
                    com_vel=np.array([self.gait.v_des, 0.0]), stance_side=ls.side, t_plan=float(t))
