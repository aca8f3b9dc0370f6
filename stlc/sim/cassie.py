"""Cassie's bookkeeping shared by the whole-body controllers and the closed loop: the model index
(:class:`CassieIndex`), the foot capsules' end points (:func:`foot_points`), the command a
whole-body controller tracks (:class:`WbcCommand`) and the pelvis orientation error."""
from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

__all__ = ["LEFT", "RIGHT", "SIDE_NAME", "CassieIndex", "foot_points", "WbcCommand", "orientation_error"]

LEFT, RIGHT = 0, 1
SIDE_NAME = ("left", "right")


class CassieIndex:
    """Index bookkeeping for the menagerie Cassie model (dof numbers, bodies, foot capsule ends)."""

    def __init__(self, model):
        import mujoco

        self.nv = model.nv
        jd = lambda name: int(model.jnt_dofadr[model.joint(name).id])  # noqa: E731
        self.act_dof = np.array([jd(f"{s}-{j}") for s in SIDE_NAME for j in ("hip-roll", "hip-yaw", "hip-pitch", "knee", "foot")])
        self.act_qpos = np.array([int(model.jnt_qposadr[model.joint(f"{s}-{j}").id]) for s in SIDE_NAME
                                  for j in ("hip-roll", "hip-yaw", "hip-pitch", "knee", "foot")])
        self.spring_dof = np.array([jd(f"{s}-{j}") for s in SIDE_NAME for j in ("shin", "heel-spring")])
        dep = []
        for s in SIDE_NAME:
            a = jd(f"{s}-achilles-rod")
            dep += [a, a + 1, a + 2, jd(f"{s}-tarsus"), jd(f"{s}-foot-crank"), jd(f"{s}-plantar-rod")]
        self.dep_dof = np.array(dep)
        self.ind_dof = np.concatenate([np.arange(6), self.act_dof])
        self.n_ind = len(self.ind_dof)
        # act_dof[i] -> column 6+i of G
        self.gear = model.actuator_gear[:, 0].copy()
        self.ctrl_max = model.actuator_ctrlrange[:, 1].copy()
        self.tau_max = self.gear * self.ctrl_max  # joint torque limits [N m]
        # the actuator order equals the act_dof order (checked)
        act_j = [int(model.jnt_dofadr[model.actuator_trnid[i, 0]]) for i in range(model.nu)]
        assert np.array_equal(act_j, self.act_dof), "unexpected actuator order"
        self.pelvis = model.body("cassie-pelvis").id
        self.foot_body = [model.body("left-foot").id, model.body("right-foot").id]
        self.foot_geom = []
        self.foot_ends_local = []  # (2, 3) capsule end points in the foot body frame, heel then toe
        for b in self.foot_body:
            g = [i for i in range(model.ngeom) if model.geom_bodyid[i] == b and model.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE][0]
            self.foot_geom.append(g)
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, model.geom_quat[g])
            axis = R.reshape(3, 3)[:, 2] * model.geom_size[g, 1]
            p = model.geom_pos[g]
            ends = np.array([p + axis, p - axis])
            ends = ends[np.argsort(ends[:, 0])]  # order by the foot's own x
            self.foot_ends_local.append(ends)
        self.foot_radius = float(model.geom_size[self.foot_geom[0], 0])
        self.home_q = model.key("home").qpos[self.act_qpos].copy()
        self.mass = float(model.body_subtreemass[self.pelvis])


def foot_points(model, data, idx: CassieIndex, side: int) -> np.ndarray:
    """World positions (2, 3) of the two ends of a foot capsule's axis (its two contact points + r z)."""
    b = idx.foot_body[side]
    R = data.xmat[b].reshape(3, 3)
    return data.xpos[b] + idx.foot_ends_local[side] @ R.T


@dataclass
class WbcCommand:
    """What the controller tracks at one tick (all in world coordinates).

    contact: which feet are stance feet, (left, right) booleans.
    com_pos/com_vel/com_acc: CoM reference (3,); the xy part is weak in single support.
    yaw: pelvis heading reference [rad] (roll and pitch references are zero).
    swing_side: -1 when no swing foot, else LEFT/RIGHT; swing_pos/vel/acc: (2, 3) capsule end points.
    """

    contact: tuple = (True, True)
    com_pos: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_vel: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com_acc: np.ndarray = field(default_factory=lambda: np.zeros(3))
    yaw: float = 0.0
    swing_side: int = -1
    swing_pos: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    swing_vel: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    swing_acc: np.ndarray = field(default_factory=lambda: np.zeros((2, 3)))
    max_normal: tuple = (np.inf, np.inf)  # per foot upper bound on the normal force (unloading)
    com_xy_feedback: bool = True  # False: horizontal CoM gets only the feed-forward com_acc (LIP)


def orientation_error(quat, yaw: float) -> np.ndarray:
    """World-frame rotation vector of q_des * q^-1, q_des = yaw about z (roll = pitch = 0)."""
    return np.array(rotvec_error(quat, math.cos(0.5 * yaw), math.sin(0.5 * yaw)))


def rotvec_error(quat, cw: float, sz: float) -> tuple[float, float, float]:
    """:func:`orientation_error` as three Python floats, with ``cw = cos(yaw / 2)`` and
    ``sz = sin(yaw / 2)`` given (the 2 kHz controller precomputes them). Pure-Python quaternion
    algebra: for one 3-vector this is ~10x cheaper than numpy on 3x3 matrices."""
    w, x, y, z = float(quat[0]), -float(quat[1]), -float(quat[2]), -float(quat[3])  # q^-1 (unit q)
    # (cw, 0, 0, sz) * (w, x, y, z)
    ew = cw * w - sz * z
    ex = cw * x - sz * y
    ey = cw * y + sz * x
    ez = cw * z + sz * w
    if ew < 0.0:
        ew, ex, ey, ez = -ew, -ex, -ey, -ez
    n = math.sqrt(ex * ex + ey * ey + ez * ez)
    if n < 1e-9:
        return 2.0 * ex, 2.0 * ey, 2.0 * ez
    k = 2.0 * math.atan2(n, ew) / n
    return k * ex, k * ey, k * ez
