"""The plant of the closed loop: Cassie in MuJoCo (model, data, index) and what the loop measures on
it: foot points and pivots, contact forces, the reduced state, falls and leg-leg contacts."""
from __future__ import annotations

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
        from .cassie import CassieIndex, foot_points

        self.mj, self._foot_points = mujoco, foot_points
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
        # foot end-point offsets relative to the pivot at heading 0 (from the home pose)
        self.rel_ends = [self.foot_points(s) - self.foot_pivot(s) for s in (LEFT, RIGHT)]
        self.r = self.idx.foot_radius
        self.bad_qacc = int(mujoco.mjtWarning.mjWARN_BADQACC)
        self._f6 = np.zeros(6)

    def foot_points(self, side) -> np.ndarray:
        return self._foot_points(self.m, self.d, self.idx, side)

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
            c[:2] = self.d.xpos[self.idx.foot_body[side], :2]
        return c

    def foot_normal_force(self, side) -> float:
        d = self.d
        if d.ncon == 0:
            return 0.0
        g = self.idx.foot_geom[side]
        tot = 0.0
        f6 = self._f6
        for i, (g1, g2) in enumerate(d.contact.geom[: d.ncon].tolist()):
            if g1 == g or g2 == g:
                self.mj.mj_contactForce(self.m, d, i, f6)
                tot += abs(float(f6[0]))
        return tot

    def com_vel(self) -> np.ndarray:
        self.mj.mj_subtreeVel(self.m, self.d)
        return self.d.subtree_linvel[self.idx.pelvis]

    def reduced_state(self, t, stance: int, stance_foot, t_td: float) -> ReducedState:
        """The planners' state: CoM, the stance foot, the swing foot, and the angular momentum about
        the stance contact point (the sole under the pivot)."""
        d, idx = self.d, self.idx
        com = d.subtree_com[idx.pelvis]
        vcom = self.com_vel().copy()
        rel = com - stance_foot
        rel[2] = com[2] - (stance_foot[2] - self.r)
        L = idx.mass * np.cross(rel, vcom) + d.subtree_angmom[idx.pelvis]
        return ReducedState.from_world(t=t, com_pos=com.copy(), com_vel=vcom, stance_foot=stance_foot[:2].copy(),
                                       stance_side=side_sign(stance), t_in_step=t - t_td,
                                       swing_foot=self.foot_pivot(1 - stance)[:2], ang_mom=L[:2].copy(),
                                       mass=idx.mass)

    def tilt(self) -> float:
        r22 = float(self.d.xmat[self.idx.pelvis, 8])
        return math.acos(max(-1.0, min(1.0, r22)))

    def fall_check(self, fall_height: float, fall_tilt: float, tilt: float) -> tuple:
        """(why it fell or "", leg-leg contacts now); raises :class:`SimulationUnstable`."""
        m, d = self.m, self.d
        if d.warning[self.bad_qacc].number > 0 or not (math.isfinite(d.qpos.sum()) and math.isfinite(d.qvel.sum())):
            raise SimulationUnstable(f"the simulation became numerically unstable at t = {d.time:.3f} s "
                                     "(MuJoCo: bad accelerations); was an input extreme?")
        if d.qpos[2] < fall_height:
            return f"pelvis height {d.qpos[2]:.2f} m < {fall_height}", 0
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
