"""The plant of the closed loop: Cassie in MuJoCo (model, data, index) and what the loop measures on
it: foot points and pivots, contact forces, the reduced state, falls and leg-leg contacts."""
from __future__ import annotations

import copy
import math

import numpy as np

from stlc.loco.state import ReducedState

__all__ = ["CassiePlant", "SimulationUnstable", "LEFT", "RIGHT", "side_sign"]

LEFT, RIGHT = 0, 1


def side_sign(side: int) -> int:
    """+1 for the left leg, -1 for the right (the trace's and the planners' ``stance``)."""
    return 1 if side == LEFT else -1


class SimulationUnstable(RuntimeError):
    """MuJoCo reported bad accelerations or the state stopped being finite (never a silent NaN)."""


class CassiePlant:
    """Cassie at its home keyframe; ``pivot`` is the stance-foot point ("ankle" or "center", see
    :meth:`foot_pivot`); ``idx`` the :class:`stlc.sim.wbc.CassieIndex` (the WBC's, if it has one)."""

    def __init__(self, model=None, pivot: str = "ankle"):
        import mujoco

        from .scene import build_model
        from .cassie import CassieIndex

        self.mj = mujoco
        m = self.m = model if model is not None else build_model()
        d = self.d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        mujoco.mj_forward(m, d)
        self.idx = CassieIndex(m)
        self.pivot = pivot
        self.floor_id = m.geom("floor").id
        self.foot_geoms = set(self.idx.foot_geom)
        # bodies of each leg, for leg-leg contact detection
        leg_of_body = np.full(m.nbody, -1)
        for b in range(m.nbody):
            name = m.body(b).name
            leg_of_body[b] = 0 if name.startswith("left") else (1 if name.startswith("right") else -1)
        self.geom_leg = leg_of_body[m.geom_bodyid]
        self.bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._bind_views()
        # foot end-point offsets relative to the pivot at heading 0 (from the home pose)
        self.rel_ends = [self.foot_points(s) - self.foot_pivot(s) for s in (LEFT, RIGHT)]
        self.r = self.idx.foot_radius
        self._f6 = np.zeros(6)

    _VIEWS = ("com", "_qpos", "_qvel", "_warn_qacc", "_pelvis_xmat", "_foot_xpos", "_foot_R")

    def _bind_views(self):
        """Views of the ``MjData`` fields the per-tick checks read (an ``MjData`` field access costs ~1 us;
        these arrays and the warning record live as long as ``d``)."""
        d = self.d
        self.com = d.subtree_com[self.idx.pelvis]  # the CoM (a view: current after every mj_step1 / mj_forward)
        self._qpos, self._qvel = d.qpos, d.qvel
        self._warn_qacc = d.warning[self.bad_qacc]
        self._pelvis_xmat = d.xmat[self.idx.pelvis]
        self._foot_xpos = [d.xpos[b] for b in self.idx.foot_body]
        self._foot_R = [d.xmat[b].reshape(3, 3) for b in self.idx.foot_body]

    def __deepcopy__(self, memo):
        """A copy on its own (copied) ``MjData``, its views bound to that (:class:`stlc.sim.fork.PushFork`)."""
        new = memo[id(self)] = object.__new__(type(self))
        for k, v in self.__dict__.items():
            if k not in self._VIEWS:
                setattr(new, k, copy.deepcopy(v, memo))
        new._bind_views()
        return new

    def foot_points(self, side) -> np.ndarray:
        """:func:`stlc.sim.cassie.foot_points` (the same operations) on the bound views."""
        return self._foot_xpos[side] + self.idx.foot_ends_local[side] @ self._foot_R[side].T

    def foot_center(self, side):
        p = self.foot_points(side)
        return 0.5 * (p[0] + p[1])  # the capsule's midpoint (np.mean costs ~5x more on two rows)

    def foot_pivot(self, side):
        """The stance-foot point the planner pivots about (and the trace's foot_x, foot_y).

        ``ankle``: the foot joint's axis projected on the sole, i.e. the centre of pressure when the
        ankle torque is zero; it lies ~2 cm from the capsule's midpoint.  With the midpoint as the
        pivot, the LIP model is off by that much and ALIP's velocity regulation drifts (0.1 m/s
        forward when stepping in place).  ``center``: the capsule midpoint.
        """
        c = self.foot_center(side)
        if self.pivot == "ankle":
            c[:2] = self._foot_xpos[side][:2]
        return c

    def foot_normal_force(self, side) -> float:
        d = self.d
        ncon = d.ncon
        if ncon == 0:
            return 0.0
        g = self.idx.foot_geom[side]
        tot = 0.0
        f6 = self._f6
        for i, (g1, g2) in enumerate(d.contact.geom[:ncon].tolist()):
            if g1 == g or g2 == g:
                self.mj.mj_contactForce(self.m, d, i, f6)
                tot += abs(float(f6[0]))
        return tot

    def foot_normal_forces(self) -> tuple:
        """(left, right) :meth:`foot_normal_force` in one scan of the contacts (the same sums, in the same order)."""
        d = self.d
        ncon = d.ncon
        if ncon == 0:
            return 0.0, 0.0
        gl, gr = self.idx.foot_geom
        left = right = 0.0
        f6 = self._f6
        for i, (g1, g2) in enumerate(d.contact.geom[:ncon].tolist()):
            on_l, on_r = g1 == gl or g2 == gl, g1 == gr or g2 == gr
            if on_l or on_r:
                self.mj.mj_contactForce(self.m, d, i, f6)
                fn = abs(float(f6[0]))
                if on_l:
                    left += fn
                if on_r:
                    right += fn
        return left, right

    def com_vel(self) -> np.ndarray:
        self.mj.mj_subtreeVel(self.m, self.d)
        return self.d.subtree_linvel[self.idx.pelvis]

    def reduced_state(self, t, stance: int, stance_foot, t_td: float) -> ReducedState:
        """The planners' state: CoM, the stance foot, the swing foot, and the angular momentum about
        the stance contact point (the sole under the pivot)."""
        d, idx = self.d, self.idx
        com = self.com
        vcom = self.com_vel().copy()
        rel = com - stance_foot
        rel[2] = com[2] - (stance_foot[2] - self.r)
        L = idx.mass * np.cross(rel, vcom) + d.subtree_angmom[idx.pelvis]
        return ReducedState.from_world(t=t, com_pos=com.copy(), com_vel=vcom, stance_foot=stance_foot[:2].copy(),
                                       stance_side=side_sign(stance), t_in_step=t - t_td,
                                       swing_foot=self.foot_pivot(1 - stance)[:2], ang_mom=L[:2].copy(),
                                       mass=idx.mass)

    def tilt(self) -> float:
        r22 = float(self._pelvis_xmat[8])
        return math.acos(max(-1.0, min(1.0, r22)))

    def fall_check(self, fall_height: float, fall_tilt: float, tilt: float) -> tuple:
        """(why it fell or "", leg-leg contacts now); raises :class:`SimulationUnstable`."""
        m, d, qpos = self.m, self.d, self._qpos
        if self._warn_qacc.number > 0 or not (math.isfinite(qpos.sum()) and math.isfinite(self._qvel.sum())):
            raise SimulationUnstable(f"the simulation became numerically unstable at t = {d.time:.3f} s "
                                     "(MuJoCo: bad accelerations); was an input extreme?")
        if qpos[2] < fall_height:
            return f"pelvis height {qpos[2]:.2f} m < {fall_height}", 0
        if tilt > fall_tilt:
            return f"pelvis tilt {math.degrees(tilt):.0f} deg", 0
        floor, feet, leg = self.floor_id, self.foot_geoms, self.geom_leg
        contacts = 0
        for g1, g2 in d.contact.geom[: d.ncon].tolist():
            if (g1 == floor and g2 not in feet) or (g2 == floor and g1 not in feet):
                other = g2 if g1 == floor else g1
                return f"non-foot contact with the floor ({m.body(m.geom_bodyid[other]).name})", contacts
            if leg[g1] >= 0 and leg[g2] >= 0 and leg[g1] != leg[g2]:
                contacts += 1
        return "", contacts
