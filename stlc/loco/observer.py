"""Push observation: the external acceleration that explains an observed CoM velocity (used by the
STL-MPC, :meth:`stlc.loco.mpc.StlMpc._disturbance`, to tell its model about a push).

With a constant a over the interval h the LIPM gives v_meas - v_pred = a sinh(w h) / w
(:func:`stlc.loco.lipm.flow` with ``accel``), so a = (v_meas - v_pred) w / sinh(w h). The CoM flow
does not depend on the swing input.

Across a touchdown (the side changed) the prediction flows about the old stance foot up to the
touchdown (h1 = t - t_step - t_last), moves the pivot to the new foot (world CoM and velocity are
continuous), and flows h2 = t_step about it. The push's share of the velocity is still
a sinh(w (h1 + h2)) / w: the deviation from the unpushed orbit obeys the same linear equation
d'' = w^2 d + a whatever the pivot, so the formula holds with h = h1 + h2. Without this the first
tick of a stance that starts under a push planned as if the push were over.
"""

from __future__ import annotations

import math
from typing import NamedTuple, Optional

import numpy as np

from .lipm import NUMPY, flow

__all__ = ["Observation", "observed_acceleration"]


class Observation(NamedTuple):
    """What is kept of a reduced state to predict the next one."""

    t: float
    side: int
    p: np.ndarray
    v: np.ndarray
    foot: np.ndarray

    @classmethod
    def of(cls, state) -> "Observation":
        return cls(state.t, state.side, np.array(state.p, float), np.array(state.v, float), np.array(state.foot, float))


def observed_acceleration(last: Observation, state, w: float) -> Optional[np.ndarray]:
    """The constant external acceleration since ``last`` that explains ``state``'s CoM velocity, or
    None when there is no prediction (no time passed, or more than one touchdown since ``last``)."""
    if state.t - last.t <= 1e-9:
        return None
    x = np.concatenate([last.p, last.v, [0.0, 0.0]])
    if last.side == state.side:
        x = flow(x, (0.0, 0.0), w, state.t - last.t, ops=NUMPY)
    else:
        h1 = state.t - state.t_step - last.t
        if h1 < -1e-9:   # more than one touchdown since the last observation: no prediction
            return None
        x = np.array(flow(x, (0.0, 0.0), w, max(h1, 0.0), ops=NUMPY), dtype=float)
        x[0:2] += last.foot - np.asarray(state.foot, float)   # the pivot moves to the new foot
        x = flow(x, (0.0, 0.0), w, state.t_step, ops=NUMPY)
    h = state.t - last.t
    return (np.asarray(state.v, float) - x[2:4]) * w / math.sinh(w * h)
