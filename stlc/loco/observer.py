"""Push observation: the external acceleration that explains an observed CoM velocity (used by the
STL-MPC, :meth:`stlc.loco.mpc.StlMpc._disturbance`, to tell its model about a push, and by the
"ALIP + estimate" baseline through :class:`PushEstimator`, with the same threshold and persistence).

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

__all__ = ["Observation", "observed_acceleration", "PushEstimator"]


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


class PushEstimator:
    """The push estimate as a controller sees it, tick by tick: :func:`observed_acceleration` from the
    previous tick's observation, reported only when its norm exceeds ``threshold`` [m/s^2] and not in
    the first ``settle`` seconds of a stance (a real robot's touchdown transient is no push); the
    estimate is assumed to act ``persist`` more seconds. These are the STL-MPC's rules
    (``MpcConfig.disturbance_accel``, ``disturbance_settle``, ``push_persist``).

    :meth:`predict` is what a one-step law needs: the CoM (p, v) after the push has acted for
    min(persist, t_left) more seconds (the exact LIPM flow with the constant acceleration, the swing
    foot does not matter), and the time that is then left in the step.
    """

    def __init__(self, w: float, threshold: float = 2.0, settle: float = 0.0, persist: float = 0.05):
        self.w, self.threshold, self.settle, self.persist = float(w), float(threshold), float(settle), float(persist)
        self.reset()

    def reset(self) -> None:
        self._last: Observation | None = None

    def update(self, state) -> np.ndarray | None:
        """The estimated push acceleration now, or None (no push seen)."""
        last, self._last = self._last, Observation.of(state)
        if self.threshold <= 0 or last is None or state.t_step < self.settle:
            return None
        a = observed_acceleration(last, state, self.w)
        return a if a is not None and float(np.hypot(*a)) > self.threshold else None

    def predict(self, p, v, a: np.ndarray, t_left: float) -> tuple:
        """(p, v, t_left) after the estimated push acts for min(persist, t_left) more seconds."""
        tau = min(self.persist, max(t_left, 0.0))
        x = flow(np.concatenate([np.asarray(p, float), np.asarray(v, float), [0.0, 0.0]]), (0.0, 0.0), self.w, tau,
                 accel=a, ops=NUMPY)
        return np.asarray(x[0:2], float), np.asarray(x[2:4], float), t_left - tau
