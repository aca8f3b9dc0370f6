"""The start of a closed-loop walk, in double support (:class:`StartupPhases`, a part of
:class:`stlc.sim.loop.ClosedLoop`): settle, weight shift, launch.

  [0, settle)            ``settle``: double support; the home keyframe has unloaded springs, so the
                         robot sinks (pelvis 1.006 m -> ~0.92 m) while the WBC holds the CoM over the feet.
  [settle, settle+shift) ``weight_shift``: a rest-to-rest quintic leans the CoM ~2 cm toward the right foot.
  launch (<= 0.6 s)      ``launch``: the CoM falls toward the midline as a LIP about a centre of pressure
                         on the right foot; the lean was chosen by orbital energy so that it reaches the
                         midline with the periodic orbit's lateral velocity v1 = (W/2) l tanh(l T/2).
Each method writes the whole-body command ``self.cmd`` of the loop.
"""
from __future__ import annotations

import math

import numpy as np

from .plant import LEFT, RIGHT
from .swing import poly_eval, quintic

__all__ = ["StartupPhases"]


class StartupPhases:
    """The double-support phases of :class:`stlc.sim.loop.ClosedLoop` (uses its ``plant``, ``cmd``, ``cfg``,
    ``w``, ``H``, ``d``, ``idx``, ``wbc`` and the phase bookkeeping)."""

    def _double_support(self):
        fl, fr = self.plant.foot_center(LEFT), self.plant.foot_center(RIGHT)
        cmd = self.cmd
        cmd.contact = (True, True)
        cmd.swing_side = -1
        cmd.com_xy_feedback = True
        return fl, fr, 0.5 * (fl + fr)

    def settle(self):
        _, _, mid = self._double_support()
        self.cmd.com_pos = np.array([mid[0], mid[1], self.H])
        self.cmd.com_vel = np.zeros(3)
        self.cmd.com_acc = np.zeros(3)
        self.shift_x = mid[0]

    def weight_shift(self, t):
        """Rest-to-rest quintic to a small lean toward the right foot: from there, with the centre of
        pressure on the right foot, the LIP reaches the midline with the periodic orbit's lateral
        velocity v1 (orbital energy: (y_R - y_lean)^2 = (y_R - y_mid)^2 - v1^2/w^2)."""
        fl, fr, mid = self._double_support()
        w = self.w
        if self.shift_coef is None:
            half = 0.5 * abs(fl[1] - fr[1])
            com = self.plant.com
            v1 = half * w * math.tanh(w * self.cfg.period / 2.0)
            cop = fr[1] + 0.02  # centre of pressure a little inside the right foot
            d0 = mid[1] - cop
            lean = d0 - math.sqrt(max(d0 * d0 - (v1 / w) ** 2, 0.0))
            self.shift_coef = quintic(com[1], 0.0, 0.0, mid[1] - lean, 0.0, 0.0, self.cfg.shift)
            self.launch_v = v1
        y, vy, ay = poly_eval(self.shift_coef, t - self.n_settle * self.dt)
        self.cmd.com_pos = np.array([self.shift_x, y, self.H])
        self.cmd.com_vel = np.array([0.0, vy, 0.0])
        self.cmd.com_acc = np.array([0.0, ay, 0.0])

    def launch(self, k, t):
        """Let the CoM fall toward the midline as a LIP about the right foot's CoP; walking starts when
        it reaches the orbit's lateral velocity or the midline."""
        _, fr, mid = self._double_support()
        com = self.plant.com
        vcom = self._last_vcom()
        cop = fr[1] + 0.02
        self.cmd.com_pos = np.array([self.shift_x, com[1], self.H])
        self.cmd.com_vel = np.array([0.0, vcom[1], 0.0])
        self.cmd.com_acc = np.array([0.0, self.w * self.w * (com[1] - cop), 0.0])
        if vcom[1] >= self.launch_v or com[1] >= mid[1] or k - self.launch_k >= self.n_launch_max:
            self.phase, self.walk_k, self.walk_start = "walk", k, t

    def _last_vcom(self):
        v = getattr(self.wbc, "last_vcom", None)  # the QP's CoM velocity of its last solve
        return self.plant.com_vel().copy() if v is None else v
