"""The plan interface between reduced-order planners and the whole-body controller, and the ALIP planner.

Interface (shared with the STL-MPC in ``stlc.loco``)
---------------------------------------------------
A planner is any object with ``plan(state: ReducedState, t: float) -> Plan`` (the :class:`Planner`
protocol).  The closed loop calls it at ``rate_hz`` (30 Hz by default; the paper's MPC rate) during
walking and right after every touchdown, and holds the last :class:`Plan` between calls; an optional
``reset()`` is called at the start of each run.  Everything is in world coordinates, SI units.

* :class:`ReducedState` is what a LIPM-style planner needs: CoM position and velocity, the stance foot
  position and side (+1 left, -1 right), the time since the last touchdown, the swing foot position,
  and the angular momentum about the stance contact point (ALIP's state; ``None`` if unknown).
* :class:`Plan` holds ``footholds`` (k, 2): ``footholds[0]`` is where the *current swing foot* lands,
  ``footholds[1]`` the step after, and so on; ``step_durations`` (k,): ``step_durations[0]`` is the
  total duration of the *current* step measured from its touchdown (so the planned touchdown time is
  ``t_plan - state.t_in_step + step_durations[0]``), the rest are the durations of the following steps;
  ``com_height`` is the CoM height reference and ``com_vel`` (2,) the horizontal CoM velocity the plan
  is aiming for.  Optional ``swing_path`` (n, 3) rows ``(t, x, y)``: where the swing foot should be
  horizontally at absolute time t until touchdown (the STL-MPC's knots: a path that keeps out of the
  stance foot's collision ellipse when legs cross); without it the controller uses a min-jerk straight
  line to ``footholds[0]``.  The controller uses footholds[0], step_durations[0], com_height and
  swing_path; later entries are information for logging and plotting.

ALIP foot placement (Gong & Grizzle; brief section 4)
----------------------------------------------------
State about the stance contact point: x_c, y_c (CoM relative to the contact), L_x, L_y (angular
momentum about the contact).  With l = sqrt(g/H) the ALIP flow over a time tau is
    x_c(tau) = cosh(l tau) x_c + sinh(l tau) L_y / (m H l),   L_y(tau) = m H l sinh(l tau) x_c + cosh(l tau) L_y
and the same for (y_c, -L_x).  Every replan, with T_r the time left in the step:
  1. predict the end-of-step state (x^_c, L^_y) with tau = T_r;
  2. choose the post-impact CoM offset  x_c+ = (L_y^des - cosh(l T) L^_y) / (m H l sinh(l T))  so that
     L_y reaches L_y^des = m H v_des at the end of the next step (L is continuous through impact);
  3. the foot goes to  p_stance + x^_c - x_c+  (the CoM at touchdown minus the wanted offset).
Lateral: the same on (y_c, -L_x) with  L_x^des = +/- (1/2) m H W l tanh(l T / 2) - m H v_y: the sign is that of
the desired angular momentum at the end of the next step: + when the next stance foot is the left one
(the CoM then moves right at the end of that step), - for a right stance.  W is the step width; the
brief's probe needed W >= 0.3 m to keep the feet apart.  Footholds are clipped to a kinematic box
relative to the stance foot.  Two slow outer loops (ALIP alone regulates only the step-switch
velocity, and does so with a steady error on the real robot): v_x = v_des + I with
I += k_i (v_des - v_x at each step switch) removes the drift that model error leaves (``switch_ki = 0``
gives pure ALIP); v_y = v_y,des - k (y_com - y_centre) (clipped) keeps the gait on the treadmill's
centre line.  The lateral clip keeps at least ``min_width`` between the feet, which is why ALIP never
crosses its legs (and what the STL-MPC can improve on).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from typing import Optional, Protocol, runtime_checkable

import numpy as np

__all__ = ["ReducedState", "Plan", "Planner", "ALIPPlanner", "GRAVITY"]

GRAVITY = 9.81


@dataclass(frozen=True)
class ReducedState:
    """Reduced-order state given to planners (world frame)."""

    t: float
    com_pos: np.ndarray  # (3,)
    com_vel: np.ndarray  # (3,)
    stance_foot: np.ndarray  # (2,) xy of the stance foot (centre of the line foot)
    stance_side: int  # +1 left, -1 right
    t_in_step: float  # time since the current stance foot touched down [s]
    swing_foot: np.ndarray = field(default_factory=lambda: np.zeros(2))  # (2,) xy of the swing foot
    ang_mom: Optional[np.ndarray] = None  # (2,) L_x, L_y about the stance contact point [kg m^2/s]
    mass: float = 33.31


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


@runtime_checkable
class Planner(Protocol):
    """What the closed loop needs from a planner."""

    rate_hz: float

    def plan(self, state: ReducedState, t: float) -> Plan:  # pragma: no cover - protocol
        ...


@dataclass
class ALIPPlanner:
    """Angular-momentum-based (ALIP) foot placement with a fixed step period (see module docstring).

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

    def _angular_momentum(self, s: ReducedState) -> np.ndarray:
        if s.ang_mom is not None:
            return np.asarray(s.ang_mom, dtype=float)
        # LIP approximation: L = m H (-yd, xd) about the contact
        m, H = s.mass, self.com_height
        return np.array([-m * H * s.com_vel[1], m * H * s.com_vel[0]])

    def plan(self, state: ReducedState, t: float) -> Plan:
        m, H, T, l = state.mass, self.com_height, self.period, self.omega
        mHl = m * H * l
        Tr = max(T - state.t_in_step, 0.0)
        ch, sh = np.cosh(l * Tr), np.sinh(l * Tr)
        cT, sT = np.cosh(l * T), np.sinh(l * T)
        rel = np.asarray(state.com_pos[:2]) - np.asarray(state.stance_foot)
        Lx, Ly = self._angular_momentum(state)
        # 1. end-of-step prediction; lateral pair is (y_c, -L_x)
        xe = ch * rel[0] + sh * Ly / mHl
        Lye = mHl * sh * rel[0] + ch * Ly
        ye = ch * rel[1] + sh * (-Lx) / mHl
        nLxe = mHl * sh * rel[1] + ch * (-Lx)
        # 2. desired end-of-next-step momenta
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
        Ly_des = m * H * (self.speed[0] + self._v_int)
        Lx_des = next_stance * 0.5 * m * H * self.width * l * np.tanh(l * T / 2.0) - m * H * vy
        xc_plus = (Ly_des - cT * Lye) / (mHl * sT)
        yc_plus = (-Lx_des - cT * nLxe) / (mHl * sT)
        # 3. foothold = CoM at touchdown - wanted offset, clipped to the kinematic box
        dx = np.clip(xe - xc_plus, -self.max_step, self.max_step)
        dy = ye - yc_plus
        if next_stance > 0:  # new stance foot is the left one: it must be left of the stance foot
            dy = np.clip(dy, self.min_width, self.max_width)
        else:
            dy = np.clip(dy, -self.max_width, -self.min_width)
        f0 = np.asarray(state.stance_foot) + np.array([dx, dy])
        # later footholds: the nominal periodic gait continued from f0 (for logging / plots)
        k = self.horizon_steps
        fh = [f0]
        side = next_stance
        for _ in range(1, k):
            side = -side
            prev = fh[-1]
            fh.append(prev + np.array([self.speed[0] * T, side * self.width + self.speed[1] * T]))
        footholds = np.array(fh)
        return Plan(footholds=footholds, step_durations=np.full(k, T), com_height=H,
                    com_vel=np.array(self.speed, dtype=float), stance_side=state.stance_side, t_plan=t)


class StlMpcPlanner:
    """Adapter: the STL-MPC of ``stlc.loco.mpc`` (``StlMpc``) behind the :class:`Planner` protocol.

    The loco package's controllers take a stance-foot-frame state ``(p, v, s, side, t_step, foot, t)``
    and return a ``FootCommand`` (foothold relative to the stance foot, time to touchdown, and the
    full ``MpcPlan``).  This class converts one into the other; the MPC itself, its gait and its spec
    are the loco engineer's.  ``speed`` is the gait's ``v_des`` (CoM velocity at the step switch),
    the same meaning as :class:`ALIPPlanner`'s ``speed``.
    """

    def __init__(self, speed: float = 0.6, com_height: float = 0.80, period: float = 0.35, width: float = 0.32,
                 rate_hz: float = 30.0, follow_swing_path: bool = True, **mpc_options):
        from dataclasses import replace

        from stlc.loco.lipm import Gait
        from stlc.loco.mpc import MpcConfig, StlMpc

        gait = replace(Gait(), H=com_height, T=period, width=width, v_des=speed)
        self.gait = gait
        # The full robot differs from the reduced plant the MpcConfig defaults were tuned on (measured
        # with stlc.sim.run.find_push_limit at 0.6 m/s, phase 0.25, 5 bisection steps):
        # - push detection (see "Pushes" in stlc/loco/mpc.py): skip the touchdown transient, and a
        #   threshold above the model mismatch (LIPM vs Cassie: < 1.8 m/s^2 40 ms after touchdown,
        #   up to 8 m/s^2 before; 3 m/s^2 is 100 N);
        # - no touchdown commitment: the touchdown is detected from the contact force and lands some
        #   ms off the plan's time, so a commitment to the previous plan's time can be to a time already
        #   past (210 deg push limit 100 N with the 0.05 s window, 300-350 N without);
        # - duration regulariser w_T = 1: with 5 the 210 deg limit fell to 112-137 N; the WBC tracks
        #   re-timed steps, and Cassie profits from the freedom;
        # - KKT tolerance 1e-6 (the reduced model's 1e-4 is enough there): plans from measured states
        #   of the full robot gave push limits of 150 / 175 / 125 N at 30 / 210 / 270 deg with 1e-6
        #   (the same with 1e-8) against 175 / 137.5 / 75 N with 1e-4.
        mpc_options = {"disturbance_settle": 0.04, "disturbance_accel": 3.0, "commit_window": 0.0, "w_T": 1.0,
                       "tol": 1e-6, **mpc_options}
        self.mpc = StlMpc(gait, MpcConfig(**mpc_options), control_dt=1.0 / rate_hz)
        self.rate_hz = rate_hz
        self.speed = speed
        self.follow_swing_path = follow_swing_path

    @property
    def stats(self) -> dict:
        return self.mpc.stats

    def reset(self) -> None:
        self.mpc.reset()

    def plan(self, state: ReducedState, t: float) -> Plan:
        from stlc.loco.reduced_sim import ReducedState as LocoState

        foot = np.asarray(state.stance_foot, dtype=float)
        ls = LocoState(p=np.asarray(state.com_pos[:2]) - foot, v=np.asarray(state.com_vel[:2], dtype=float),
                       s=np.asarray(state.swing_foot, dtype=float) - foot, side=int(state.stance_side),
                       t_step=float(state.t_in_step), foot=foot, t=float(t))
        cmd = self.mpc(ls)
        mp = cmd.plan
        if mp is not None and getattr(mp, "footholds", None) is not None:
            footholds = np.asarray(mp.footholds, dtype=float).reshape(-1, 2)
            durs = np.asarray(mp.durations, dtype=float).copy()
            footholds[0] = foot + np.asarray(cmd.foothold, dtype=float)
            durs[0] = state.t_in_step + float(cmd.t_remaining)
        else:
            footholds = (foot + np.asarray(cmd.foothold, dtype=float))[None, :]
            durs = np.array([state.t_in_step + float(cmd.t_remaining)])
        # the swing-foot path of the plan: piecewise-constant velocities u_k over knot_dt from now
        path = None
        u = np.asarray(cmd.u_knots, dtype=float).reshape(-1, 2)
        if self.follow_swing_path and len(u) > 1 and cmd.knot_dt > 0 and np.all(np.isfinite(u)):
            pts = np.asarray(state.swing_foot, dtype=float) + np.vstack([np.zeros(2), np.cumsum(u * cmd.knot_dt, axis=0)])
            pts[-1] = footholds[0]  # end exactly on the planned foothold
            times = t + cmd.knot_dt * np.arange(len(pts))
            path = np.column_stack([times, pts])
        return Plan(footholds=footholds, step_durations=durs, com_height=self.gait.H,
                    com_vel=np.array([self.speed, 0.0]), stance_side=state.stance_side, t_plan=t, swing_path=path)
