"""The baseline: Gong and Grizzle's angular-momentum (ALIP) one-step foot placement (brief section 4).

State about the contact point: x_c, y_c (CoM relative to the stance foot) and the angular momentum
L = (L_x, L_y) about it. For the point-mass pendulum L_y = m H xd_c and L_x = -m H yd_c, and::

    xd_c = L_y / (m H),  Ld_y = m g x_c          (and the same on (y_c, -L_x))

Every control tick, with l = sqrt(g / H), T the step period and T_r the time left in the step:

1. predict the end of the step:
       L^_y = m H l sinh(l T_r) x_c + cosh(l T_r) L_y,   x^_c = cosh(l T_r) x_c + sinh(l T_r) L_y / (m H l)
2. choose the CoM offset after touchdown so that L_y reaches L_y^des at the end of the *next* step:
       x_c+ = (L_y^des - cosh(l T) L^_y) / (m H l sinh(l T)),   L_y^des = m H v_des
   and put the foot at x^_c - x_c+ relative to the current stance foot.
3. laterally the same on (y_c, -L_x) with L_x^des = -sigma_next (1/2) m H W l tanh(l T / 2), the sign
   alternating with the stance leg (sigma = +1 on a left stance, so the next step is a right stance
   whose end velocity points left, towards the following left foot).

"ALIP + estimate" (``estimator``, a :class:`stlc.loco.observer.PushEstimator`): the STL-MPC's push
estimate (the model residual of the observed CoM velocity, same threshold and persistence) given to
ALIP: while a push is seen, step 1 predicts from the state the estimated push leaves after acting
``persist`` more seconds (exact LIPM flow with the constant acceleration) over the time then left.
This is the fairer comparison for the STL-MPC, which predicts with the same estimate.

The step period is fixed: ALIP only moves the foot. It never crosses its legs: the lateral target
is clipped to at least ``gait.width_min`` on the swing leg's own side (this is where the STL-MPC must
win: inward lateral pushes). The foothold is also clipped to the same kinematic box the MPC uses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from .lipm import G, Gait

__all__ = ["AlipFootPlacement", "alip_foothold", "clip_foothold", "FootCommand"]


@dataclass
class FootCommand:
    """What a controller asks of the swing leg on this tick (shared with the STL-MPC).

    ``foothold``: the target touchdown point relative to the stance foot; ``t_remaining``: time until
    touchdown [s]; ``u_knots`` (K, 2) swing-foot velocities, piecewise constant over ``knot_dt``
    seconds from now (the last one holds); ``plan`` an optional richer plan for logging.
    """

    foothold: np.ndarray
    t_remaining: float
    u_knots: np.ndarray
    knot_dt: float
    plan: object = None
    status: str = "ok"

    def u_at(self, tau: float) -> np.ndarray:
        k = min(int(tau / self.knot_dt + 1e-9), len(self.u_knots) - 1) if self.knot_dt > 0 else 0
        return self.u_knots[k]


def alip_foothold(p: np.ndarray, v: np.ndarray, t_remaining: float, side: int, gait: Gait, *,
                  ang_mom=None, v_des: float | None = None, vy_des: float = 0.0,
                  mass: float | None = None) -> np.ndarray:
    """Unclipped ALIP foothold (relative to the stance foot) for CoM offset ``p`` and velocity ``v``.

    The one ALIP law of the project (the reduced-order baseline and :class:`stlc.sim.planner.ALIPPlanner`
    on Cassie both call it). Written in the brief's (x_c, L) variables so that each line can be
    compared with section 4. ``ang_mom`` (L_x, L_y) about the contact when measured (else the
    point-mass m H (-yd, xd)); ``v_des`` the sagittal step-switch velocity (default ``gait.v_des``);
    ``vy_des`` a lateral velocity command added to the periodic gait's; ``mass`` (default ``gait.mass``).
    """
    m = gait.mass if mass is None else mass
    H = gait.H
    l = math.sqrt(G / H)
    T = gait.T
    Tr = max(t_remaining, 0.0)
    ch_r, sh_r = math.cosh(l * Tr), math.sinh(l * Tr)
    ch, sh = math.cosh(l * T), math.sinh(l * T)
    v_des = gait.v_des if v_des is None else v_des

    # sagittal, (x_c, L_y)
    x_c = p[0]
    L_y = m * H * v[0] if ang_mom is None else ang_mom[1]
    L_y_hat = m * H * l * sh_r * x_c + ch_r * L_y
    x_c_hat = ch_r * x_c + sh_r * L_y / (m * H * l)
    L_y_des = m * H * v_des
    x_c_plus = (L_y_des - ch * L_y_hat) / (m * H * l * sh)

    # lateral, (y_c, -L_x): the same equations with L' = -L_x = m H yd_c
    y_c = p[1]
    Lp = m * H * v[1] if ang_mom is None else -ang_mom[0]
    Lp_hat = m * H * l * sh_r * y_c + ch_r * Lp
    y_c_hat = ch_r * y_c + sh_r * Lp / (m * H * l)
    # next stance is -side; at its end the CoM moves towards the following (side) foot
    Lp_des = side * 0.5 * m * H * gait.width * l * math.tanh(l * T / 2)
    if vy_des:
        Lp_des = Lp_des + m * H * vy_des
    y_c_plus = (Lp_des - ch * Lp_hat) / (m * H * l * sh)

    return np.array([x_c_hat - x_c_plus, y_c_hat - y_c_plus])


def clip_foothold(f: np.ndarray, side: int, gait: Gait, allow_cross: bool) -> np.ndarray:
    """Clip a foothold (relative to the stance foot) to the kinematic box.

    Lateral coordinate on the swing leg's side: q = -side * f_y (q > 0: the swing foot is on its own
    side). Without crossing, q in [width_min, width_max]; with crossing, q in [-cross_max, width_max].
    """
    fx = float(np.clip(f[0], -gait.step_max_x, gait.step_max_x))
    q = -side * f[1]
    q_lo = -gait.cross_max if allow_cross else gait.width_min
    q = float(np.clip(q, q_lo, gait.width_max))
    return np.array([fx, -side * q])


class AlipFootPlacement:
    """ALIP foot placement, recomputed every tick; fixed step period ``gait.T``; with an
    ``estimator`` (:class:`stlc.loco.observer.PushEstimator`) "ALIP + estimate" (module docstring).

    ``__call__(state)`` takes a :class:`stlc.loco.state.ReducedState` (fields
    ``p, v, s`` relative to the stance foot, ``side``, ``t_step``) and returns a :class:`FootCommand`
    whose swing velocity drives the foot straight to the target, arriving at touchdown.
    """

    name = "alip"

    def __init__(self, gait: Gait | None = None, control_dt: float = 0.02, estimator=None):
        self.gait = gait or Gait()
        self.control_dt = control_dt
        self.estimator = estimator
        if estimator is not None:
            self.name = "alip-estimate"
        self.reset()

    def reset(self) -> None:
        self.stats = {"ticks": 0, "disturbed": 0}
        if self.estimator is not None:
            self.estimator.reset()

    def __call__(self, state) -> FootCommand:
        g = self.gait
        self.stats["ticks"] += 1
        t_rem = max(g.T - state.t_step, 0.0)
        p, v, t_pred = state.p, state.v, t_rem
        a = self.estimator.update(state) if self.estimator is not None else None
        if a is not None:
            self.stats["disturbed"] += 1
            p, v, t_pred = self.estimator.predict(p, v, a, t_rem)
        target = clip_foothold(alip_foothold(p, v, t_pred, state.side, g), state.side, g, allow_cross=False)
        # go straight to the target so as to arrive at touchdown; per-axis speed limit
        horizon = max(t_rem, 1e-3)
        u = np.clip((target - state.s) / horizon, -g.u_max, g.u_max)
        return FootCommand(foothold=target, t_remaining=t_rem, u_knots=u[None, :], knot_dt=horizon)
