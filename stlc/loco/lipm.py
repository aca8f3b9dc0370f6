"""The enhanced linear inverted pendulum (LIPM) and its touchdown reset map, from one definition.

State in the stance-foot frame (brief section 3)::

    x = [p_x, p_y, v_x, v_y, s_x, s_y]     CoM position and velocity, swing-foot position,
                                           all relative to the stance foot
    u = [u_x, u_y]                         swing-foot velocity

Dynamics, with w = sqrt(g / H) and an optional constant external acceleration a = F / m::

    pdd = w^2 p + a,   sd = u

The flow over dt is exact. Writing p' = p + a / w^2 (the pendulum about a shifted pivot)::

    [p'; v]+ = [[cosh(w dt), sinh(w dt) / w], [w sinh(w dt), cosh(w dt)]] [p'; v],   s+ = s + u dt

At touchdown the swing foot becomes the stance foot (reset map)::

    p+ = p- - s-,   v+ = v-,   s+ = -s-          (the old stance foot is now the swing foot)

Every function here is written against a two-function namespace (``cosh``, ``sinh``) and plain
indexing, so the *same* code takes floats / numpy arrays (the simulator, the tests) and casadi
``SX``/``MX`` expressions (the MPC): there is only one model to get right.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from types import SimpleNamespace
from typing import Any, Sequence

import numpy as np

__all__ = [
    "G", "Gait", "NUMPY", "casadi_ops", "ops_for", "flow", "reset", "orbital_energy",
    "flow_matrix", "periodic_touchdown_state", "apex_of_gait",
]

G = 9.81

NUMPY = SimpleNamespace(cosh=np.cosh, sinh=np.sinh, stack=lambda xs: np.array(xs, dtype=float), name="numpy")


def casadi_ops() -> SimpleNamespace:
    """The casadi instance of the namespace (imported lazily: casadi costs ~0.5 s to import)."""
    import casadi

    return SimpleNamespace(cosh=casadi.cosh, sinh=casadi.sinh, stack=lambda xs: casadi.vertcat(*xs), name="casadi")


def ops_for(*values: Any) -> SimpleNamespace:
    """numpy ops unless one of ``values`` is a casadi symbol/matrix (checked by module name so that
    numpy-only callers never import casadi)."""
    for v in values:
        if type(v).__module__.startswith("casadi"):
            return casadi_ops()
    return NUMPY


@dataclass(frozen=True)
class Gait:
    """Gait and robot constants shared by the baseline and the STL-MPC (same gait for both).

    The defaults are Cassie-like (brief sections 3, 5, 8): CoM height 0.877 m, mass 33.31 kg,
    0.35 s steps in [0.25, 0.5] s, 0.3 m step width (narrower brought the feet within 0.07 m on the
    full model), 0.6 m/s sagittal velocity at the step switch.
    """

    H: float = 0.877            # CoM height [m]
    mass: float = 33.31         # total mass [kg]
    T: float = 0.35             # nominal step duration [s]
    T_min: float = 0.25
    T_max: float = 0.5
    width: float = 0.3          # nominal step width W [m]
    v_des: float = 0.6          # desired sagittal velocity at the end of a step [m/s]
    u_max: float = 2.5          # swing-foot speed limit per axis [m/s]
    step_max_x: float = 0.6     # |s_x| of a foothold relative to the stance foot [m]
    width_max: float = 0.6      # largest lateral foothold offset on the swing leg's own side [m]
    width_min: float = 0.1      # smallest lateral offset when legs may not cross [m]
    cross_max: float = 0.2      # deepest crossing: foothold this far past the stance foot [m]
    reach_max: float = 0.6      # CoM-to-stance-foot horizontal distance at which the robot falls [m]
    pelvis_offset: float = 0.129  # pelvis z minus CoM z in Cassie's home pose (1.006 - 0.877) [m]

    @property
    def w(self) -> float:
        """LIPM natural frequency sqrt(g / H) [1/s]."""
        return math.sqrt(G / self.H)


def flow(x: Sequence, u: Sequence, w: float, dt, accel: Sequence = (0.0, 0.0), ops: SimpleNamespace | None = None):
    """Exact enhanced-LIPM flow over ``dt`` (see the module docstring); returns the new 6-state.

    ``dt`` may itself be symbolic (the MPC's step durations are decision variables).
    """
    ops = ops or ops_for(x, u, dt)
    c = ops.cosh(w * dt)
    s = ops.sinh(w * dt)
    ax, ay = accel
    # shift the pivot so that the constant force is absorbed: p' = p + a / w^2
    px = x[0] + ax / w**2
    py = x[1] + ay / w**2
    return ops.stack([
        c * px + s / w * x[2] - ax / w**2,
        c * py + s / w * x[3] - ay / w**2,
        w * s * px + c * x[2],
        w * s * py + c * x[3],
        x[4] + u[0] * dt,
        x[5] + u[1] * dt,
    ])


def reset(x: Sequence, ops: SimpleNamespace | None = None):
    """Touchdown reset: p+ = p- - s-, v+ = v-, s+ = -s- (frame moves to the new stance foot)."""
    ops = ops or ops_for(x)
    return ops.stack([x[0] - x[4], x[1] - x[5], x[2], x[3], -x[4], -x[5]])


def orbital_energy(p, v, w: float):
    """sigma = v^2 - w^2 p^2 (p relative to the stance foot): constant along an unforced LIPM orbit."""
    return v * v - w * w * p * p


def flow_matrix(w: float, dt: float) -> np.ndarray:
    """The 2x2 transition matrix of one LIPM axis over dt (numpy; used by the tests)."""
    c, s = math.cosh(w * dt), math.sinh(w * dt)
    return np.array([[c, s / w], [w * s, c]])


def apex_of_gait(gait: Gait) -> tuple[float, float]:
    """Apex speed and apex lateral offset of the nominal periodic gait.

    Sagittal: the symmetric orbit p(t) = (v_apex / w) sinh(w (t - T/2)) has v = v_apex cosh(w T/2)
    at the switch, so v_apex = v_des / cosh(w T / 2). Lateral: p_y(t) = d cosh(w (t - T/2)) reaches
    W/2 at the switch, so d = (W / 2) / cosh(w T / 2).
    """
    ch = math.cosh(gait.w * gait.T / 2)
    return gait.v_des / ch, 0.5 * gait.width / ch


def periodic_touchdown_state(gait: Gait, side: int) -> np.ndarray:
    """The nominal periodic gait's state right after a touchdown onto foot ``side`` (+1 left).

    Sagittal: p = -x_sw, v = v_des with x_sw = v_apex sinh(w T/2) / w. Lateral: the CoM is W/2 to
    the inner side of the new stance foot and moves towards it at (W/2) w tanh(w T/2). The swing foot
    (the previous stance foot) is one step length behind and W to the other side.
    """
    w, T = gait.w, gait.T
    v_apex, _ = apex_of_gait(gait)
    x_sw = v_apex * math.sinh(w * T / 2) / w
    vy = side * 0.5 * gait.width * w * math.tanh(w * T / 2)
    return np.array([-x_sw, -side * 0.5 * gait.width, gait.v_des, vy, -2 * x_sw, -side * gait.width])
