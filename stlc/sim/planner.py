"""Planners for the Cassie closed loop: the ALIP baseline and the STL-MPC, behind the plan interface.

Interface (shared with ``stlc.loco``)
-------------------------------------
The plan interface is :mod:`stlc.loco.planning` (:class:`Plan`, the :class:`Planner` protocol) and the
state is :class:`stlc.loco.state.ReducedState` (built by the closed loop with
:meth:`~stlc.loco.state.ReducedState.from_world`, with the measured angular momentum about the stance
contact point and the robot's mass); both are re-exported here. The closed loop calls ``plan(state, t)``
at ``rate_hz`` (30 Hz by default; the paper's MPC rate) during walking and right after every touchdown,
holds the last :class:`Plan` between calls, and calls an optional ``reset()`` at the start of each run.
The controller uses footholds[0], step_durations[0], com_height and swing_path; later entries are
information for logging, plotting and a delayed plan's continuation.

ALIP foot placement (Gong & Grizzle; brief section 4)
----------------------------------------------------
The law is the one of :func:`stlc.loco.alip.alip_foothold` (predict the end-of-step state about the
stance contact, choose the post-impact CoM offset that reaches L^des at the end of the next step),
fed with the *measured* angular momentum about the stance contact point, and the foothold is clipped
by :func:`stlc.loco.alip.clip_foothold` without crossing (at least ``min_width`` between the feet,
which is why ALIP never crosses its legs, and what the STL-MPC can improve on). :class:`ALIPPlanner`
adds two slow outer loops (ALIP alone regulates only the step-switch velocity, and does so with a
steady error on the real robot): v_x = v_des + I with I += k_i (v_des - v_x at each step switch)
removes the drift that model error leaves (``switch_ki = 0`` gives pure ALIP); v_y = v_y,des -
k (y_com - y_centre) (clipped) keeps the gait on the treadmill's centre line. W is the step width;
the brief's probe needed W >= 0.3 m to keep the feet apart.
"""
from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Optional

import numpy as np

from stlc.loco.alip import alip_foothold, clip_foothold
from stlc.loco.lipm import G as GRAVITY
from stlc.loco.lipm import Gait
from stlc.loco.planning import LocoPlanner, Plan, Planner
from stlc.loco.state import ReducedState

__all__ = ["ReducedState", "Plan", "Planner", "ALIPPlanner", "StlMpcPlanner", "GRAVITY"]


@dataclass
class ALIPPlanner:
    """Angular-momentum-based (ALIP) foot placement with a fixed step period (see module docstring):
    the law is :func:`stlc.loco.alip.alip_foothold` (with the measured angular momentum), the clip
    :func:`stlc.loco.alip.clip_foothold` (no crossing); this class adds the two outer loops.

    Parameters: ``speed`` (vx, vy) desired walking velocity [m/s]; ``com_height`` H [m]; ``period`` T [s];
    ``width`` W [m]; kinematic clip of the foothold relative to the stance foot: ``max_step`` in x,
    ``min_width``/``max_width`` in |y|.
    """

    speed: tuple = (0.0, 0.0)
    com_height: float = 0.80
    period: float = 0.35
    width: float = 0.32
    max_step: float = 0.55
    min_width: float = 0.18
    max_width: float = 0.60
    rate_hz: float = 30.0
    horizon_steps: int = 3
    center_y: Optional[float] = 0.0  # lateral line to stay on (treadmill centre); None: no centring
    center_gain: float = 0.6  # [1/s]: lateral velocity command -k (y - center_y), clipped
    center_vmax: float = 0.15
    switch_ki: float = 0.3  # integral gain on the step-switch velocity error (0: pure ALIP)
    switch_imax: float = 0.25

    def __post_init__(self):
        self.reset()

    def reset(self) -> None:
        """Forget the outer-loop state (call before reusing the planner for a new run)."""
        self._last_side = None
        self._v_int = 0.0

    @property
    def omega(self) -> float:
        return float(np.sqrt(GRAVITY / self.com_height))

    @property
    def switch_integral(self) -> float:
        """The step-switch velocity integral I (v_x = v_des + I)."""
        return self._v_int

    def gait(self) -> Gait:
        """The :class:`~stlc.loco.lipm.Gait` the ALIP law and clip run with."""
        return Gait(H=self.com_height, T=self.period, width=self.width, v_des=self.speed[0],
                    step_max_x=self.max_step, width_min=self.min_width, width_max=self.max_width)

    def plan(self, state: ReducedState, t: float) -> Plan:
        T = self.period
        next_stance = -state.stance_side  # the swing foot becomes the stance foot
        vy = self.speed[1]
        if self.center_y is not None:
            # ALIP regulates velocity, not position: without this the gait drifts sideways off the
            # treadmill after a lateral push.  A slow proportional velocity command re-centres it.
            vy += float(np.clip(-self.center_gain * (state.com_pos[1] - self.center_y), -self.center_vmax, self.center_vmax))
        if self._last_side is not None and state.stance_side != self._last_side and self.switch_ki > 0:
            # first replan after a touchdown: the CoM velocity now is the step-switch velocity that
            # L_y^des = m H v_des asked for.  Model error (the real centre of pressure is not exactly the
            # pivot, swing-leg momentum, springs) leaves a steady offset (+-0.05-0.1 m/s stepping in
            # place); a slow integral on it removes the drift.
            self._v_int = float(np.clip(self._v_int + self.switch_ki * (self.speed[0] - state.com_vel[0]),
                                        -self.switch_imax, self.switch_imax))
        self._last_side = state.stance_side
        g = self.gait()
        f = alip_foothold(state.p, state.v, T - state.t_step, state.side, g, ang_mom=state.ang_mom,
                          v_des=self.speed[0] + self._v_int, vy_des=vy, mass=state.mass)
        f0 = np.asarray(state.stance_foot) + clip_foothold(f, state.side, g, allow_cross=False)
        # later footholds: the nominal periodic gait continued from f0 (for logging / plots)
        k = self.horizon_steps
        fh = [f0]
        side = next_stance
        for _ in range(1, k):
            side = -side
            prev = fh[-1]
            fh.append(prev + np.array([self.speed[0] * T, side * self.width + self.speed[1] * T]))
        footholds = np.array(fh)
        return Plan(footholds=footholds, step_durations=np.full(k, T), com_height=self.com_height,
                    com_vel=np.array(self.speed, dtype=float), stance_side=state.stance_side, t_plan=t)


class StlMpcPlanner(LocoPlanner):
    """The STL-MPC of ``stlc.loco.mpc`` (``StlMpc``) behind the :class:`Planner` protocol: a
    :class:`~stlc.loco.planning.LocoPlanner` (the one adapter) around an MPC tuned for Cassie.
    ``speed`` is the gait's ``v_des`` (CoM velocity at the step switch), the same meaning as
    :class:`ALIPPlanner`'s ``speed``.
    """

    def __init__(self, speed: float = 0.6, com_height: float = 0.80, period: float = 0.35, width: float = 0.32,
                 rate_hz: float = 30.0, follow_swing_path: bool = True, swing_speed: float = 3.5, **mpc_options):
        from stlc.loco.mpc import MpcConfig, StlMpc

        # swing_speed: the model's swing-foot speed limit per axis (Gait.u_max, 2.5 m/s on the reduced
        # plant). Cassie's swing leg is faster than that: ALIP's min-jerk swing, which has no limit,
        # reaches 4.5 m/s unpushed and 6.6 m/s after a forward push, and with 2.5 m/s the MPC took
        # steps too short for forward pushes in mid-stance. Session 16, on tuning cells only (phases
        # 0.1 / 0.6 and the mid-stance 0.375 / 0.4, specs/loco/campaign.toml [tuning]): 3.5 m/s
        # recovered 68 of 114 trials against 60 with 2.5 (of the 108 distinct ones 16 forward and
        # outward gained; 7 lost, 3 of them inward), 4.5 and 6 m/s fewer.
        gait = replace(Gait(), H=com_height, T=period, width=width, v_des=speed, u_max=swing_speed)
        # The full robot differs from the reduced plant the MpcConfig defaults were tuned on (measured
        # with stlc.sim.limits.find_push_limit at 0.6 m/s, phase 0.25, 5 bisection steps, under the
        # earlier Cassie criterion: no fall, no leg contact):
        # - push detection (see "Pushes" in stlc/loco/mpc.py): skip the touchdown transient, and a
        #   threshold above the model mismatch (LIPM vs Cassie: up to 8 m/s^2 in the first 40 ms of a
        #   stance; after them, unpushed at 0.6 m/s over 10 s, median 0.29, p95 0.91, max 1.12 m/s^2).
        #   2 m/s^2 is 67 N. With 3 m/s^2 (100 N, sessions 12-18) a 75 N push went unseen, the plan
        #   kept every keyframe of its horizon due and recovered at the push's third step, one after
        #   the verdict's last (session 19, tuning cells: 39 of 48 recovered with 2 and 1.5, 37 with
        #   3, 35 with 2.5; the gained trials are the 75 N outward ones at phase 0.6);
        # - no touchdown commitment: the touchdown is detected from the contact force and lands some
        #   ms off the plan's time, so a commitment to the previous plan's time can be to a time already
        #   past (210 deg push limit 100 N with the 0.05 s window, 300-350 N without);
        # - duration regulariser w_T = 20 (session 13, on the tuning cells of specs/loco/campaign.toml,
        #   48 trials: 37 recovered, against 32 with the w_T = 1 of earlier sessions, 36 / 35 / 35 with
        #   2.5 / 5 / 10). Of those, 20 walks closest to ALIP's cadence unpushed (0.391 s steps against
        #   ALIP's 0.377 s; 5: 0.408 s, 1: 0.450 s): the robustness term stretches the steps of a
        #   weakly regularised plan on Cassie, and "the same gait" is the protocol's;
        # - KKT tolerance 1e-6 (the reduced model's 1e-4 is enough there): plans from measured states
        #   of the full robot gave push limits of 150 / 175 / 125 N at 30 / 210 / 270 deg with 1e-6
        #   (the same with 1e-8) against 175 / 137.5 / 75 N with 1e-4.
        # - the lateral keyframe reference on the signed touchdown velocity (lateral_ref "velocity";
        #   session 12, on the tuning cells of specs/loco/campaign.toml, phases 0.1 and 0.6, 48 trials
        #   at 75 / 100 / 150 N: 32 recovered against 18 with the orbital energy; ALIP 27): with the
        #   sign-blind energy the walk drifted sideways off the treadmill after 75 N pushes.
        mpc_options = {"disturbance_settle": 0.04, "disturbance_accel": 2.0, "commit_window": 0.0, "w_T": 20.0,
                       "tol": 1e-6, "lateral_ref": "velocity", **mpc_options}
        super().__init__(StlMpc(gait, MpcConfig(**mpc_options), control_dt=1.0 / rate_hz), gait, rate_hz,
                         follow_swing_path=follow_swing_path)
        self.speed = speed

    @property
    def mpc(self):
        return self.controller
