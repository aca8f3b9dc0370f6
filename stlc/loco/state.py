"""The reduced-order state every planner and controller sees, in both simulators.

Stored in the stance-foot frame the LIPM works in: ``p, v`` CoM position and velocity relative to
the stance foot (horizontal), ``s`` the swing foot relative to the stance foot, ``side`` +1 left
stance / -1 right, ``t_step`` time since the stance foot touched down, ``foot`` the stance foot in
world xy, ``t`` the time. The full robot also measures ``ang_mom`` (L_x, L_y about the stance
contact point, ALIP's state; None when unknown: the point-mass value m H (-yd, xd) is used),
``mass`` and the CoM height ``com_z``.

World-frame views for the whole-body side: ``com_pos``, ``com_vel``, ``stance_foot``,
``stance_side``, ``t_in_step``, ``swing_foot``; :meth:`ReducedState.from_world` builds one from them.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Optional

import numpy as np

__all__ = ["ReducedState", "DEFAULT_MASS"]

DEFAULT_MASS = 33.31   # Cassie [kg]; :class:`stlc.loco.lipm.Gait`'s default too


@dataclass
class ReducedState:
    p: np.ndarray
    v: np.ndarray
    s: np.ndarray
    side: int
    t_step: float
    foot: np.ndarray
    t: float = 0.0
    ang_mom: Optional[np.ndarray] = None
    mass: float = DEFAULT_MASS
    com_z: float = math.nan

    @classmethod
    def from_world(cls, t: float, com_pos, com_vel, stance_foot, stance_side: int, t_in_step: float,
                   swing_foot=None, ang_mom=None, mass: float = DEFAULT_MASS) -> "ReducedState":
        """From world-frame quantities (``com_pos``, ``com_vel`` of length 2 or 3; ``swing_foot``
        defaults to the stance foot's position)."""
        foot = np.array(stance_foot, dtype=float)[:2]
        com = np.asarray(com_pos, dtype=float)
        sw = foot if swing_foot is None else np.asarray(swing_foot, dtype=float)[:2]
        return cls(p=com[:2] - foot, v=np.array(com_vel, dtype=float)[:2], s=sw - foot, side=int(stance_side),
                   t_step=float(t_in_step), foot=foot, t=float(t),
                   ang_mom=None if ang_mom is None else np.array(ang_mom, dtype=float)[:2], mass=float(mass),
                   com_z=float(com[2]) if len(com) > 2 else math.nan)

    @property
    def x6(self) -> np.ndarray:
        return np.concatenate([self.p, self.v, self.s])

    @property
    def com(self) -> np.ndarray:
        """CoM in world xy."""
        return self.foot + self.p

    # world-frame views (the whole-body simulator's names)
    @property
    def com_pos(self) -> np.ndarray:
        return self.com

    @property
    def com_vel(self) -> np.ndarray:
        return np.asarray(self.v)

    @property
    def stance_foot(self) -> np.ndarray:
        return np.asarray(self.foot)

    @property
    def stance_side(self) -> int:
        return self.side

    @property
    def t_in_step(self) -> float:
        return self.t_step

    @property
    def swing_foot(self) -> np.ndarray:
        return self.foot + self.s
