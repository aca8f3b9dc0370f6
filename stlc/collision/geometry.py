"""Cassie's own leg geometry: reduced-order query -> full configuration (leg IK) -> signed leg distance.

Query (the *input convention* of the whole package, see also :mod:`stlc.collision.model`), always in
the **left-stance frame**: origin on the floor under the stance (left) foot's capsule centre, x along
the heading (pelvis and both feet point along +x: the reduced-order MPC has no yaw, so "heading of the
pelvis relative to the feet" is fixed to 0 and not an input), y to the left, z up, metres:

    x = (dx, dy, dz, px, py, pz)
    dx, dy  swing foot - stance foot, horizontal      (right stance: mirror, dy = -(swing_y - foot_y))
    dz      swing foot height above the stance foot  (0 at touchdown, ~0.09 m at the swing apex)
    px, py  pelvis - stance foot, horizontal         (right stance: py mirrored likewise)
    pz      pelvis height above the floor            (the ``pelvis_z`` signal)

"Foot position" is the centre of the foot's collision capsule axis (the mean of the two points that
``stlc.sim.cassie.foot_points`` returns); a flat foot on the floor has it one capsule radius (0.02 m)
above the floor, so dz = 0 means both feet on the same level.

Right stance is the mirror image of left stance (Cassie's model is left/right symmetric: its right leg
is the left leg reflected in the sagittal plane, collision capsules included to within 1 mm), so one
model serves both stances: mirror y of every input.

Full configuration (:class:`LegIK`): pelvis upright at (px, py, pz) with yaw 0; both feet flat (the
capsule axis horizontal) and pointing along +x; each foot's capsule centre on its target. The
unknowns are the 11 dofs of each leg other than the two springs (hip roll / yaw / pitch, knee, the
achilles rod's ball joint (3), tarsus, foot crank, plantar rod, foot); the springs (shin, heel) sit at
their rest angle 0 (unloaded legs; a loaded stance shin deflects ~0.02 rad). The residual stacks the
5 task rows per foot (3 position, 2 axis direction) and the 3 rows of each of the model's 4 closed
chains (the achilles and plantar rods' ``connect`` equalities: anchor on body 1 minus anchor on body 2,
in world coordinates): 22 equations in 22 unknowns, solved by damped Gauss-Newton (Levenberg-
Marquardt) on MuJoCo's kinematic Jacobians (``mj_jac``), with ``mj_integratePos`` for the ball joint.
A solution is kept when every residual is below ``tol`` (1e-9 m by default) and every limited joint is
inside its range; otherwise the query is *unreachable* and gets no label (the MPC's kinematic box, not
this constraint, keeps footholds reachable).

Label (:func:`leg_distance`): the smallest ``mujoco.mj_geomDistance`` over all pairs (left geom,
right geom) of the model's collision capsules of classes ``collision-left`` / ``collision-right``
(contype 2 / 4: exactly the geoms that can touch each other in the simulator; 7 capsules per leg:
three on the shin, three on the tarsus, one on the foot). Negative = penetration depth.
"""
from __future__ import annotations

import math

import numpy as np

__all__ = ["INPUT_NAMES", "FOOT_RADIUS", "LegIK", "leg_distance", "mirror", "load_model"]

INPUT_NAMES = ("dx", "dy", "dz", "px", "py", "pz")
FOOT_RADIUS = 0.02
_LEG_JOINTS = ("hip-roll", "hip-yaw", "hip-pitch", "achilles-rod", "knee", "tarsus", "foot-crank",
               "plantar-rod", "foot")
_SPRINGS = ("shin", "heel-spring")


def mirror(x):
    """Right-stance query -> left-stance query (negate dy and py); an involution. Works on (..., 6)."""
    x = np.array(x, dtype=float, copy=True)
    x[..., 1] *= -1
    x[..., 4] *= -1
    return x


def load_model():
    """Menagerie's Cassie (``mujoco.MjModel``), contacts disabled (only kinematics and distances are used).

    Raises ``stlc.sim.scene.ModelUnavailable`` when the model cannot be loaded.
    """
    import mujoco

    from stlc.sim.scene import load_cassie_spec

    spec = load_cassie_spec()
    model = spec.compile()
    model.opt.disableflags |= int(mujoco.mjtDisableBit.mjDSBL_CONTACT)
    return model


class LegIK:
    """Leg inverse kinematics of the menagerie Cassie with its closed chains, and the leg distance."""

    def __init__(self, model=None):
        import mujoco

        self.mj = mujoco
        self.m = model if model is not None else load_model()
        m = self.m
        self.d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, self.d, m.key("home").id)
        self.q_home = self.d.qpos.copy()
        self.dofs = []
        self.limited = []  # (qpos address, lo, hi)
        for s in ("left", "right"):
            for j in _LEG_JOINTS:
                jid = m.joint(f"{s}-{j}").id
                adr, n = int(m.jnt_dofadr[jid]), (3 if m.jnt_type[jid] == mujoco.mjtJoint.mjJNT_BALL else 1)
                self.dofs += list(range(adr, adr + n))
                if m.jnt_limited[jid] and n == 1:
                    self.limited.append((int(m.jnt_qposadr[jid]), *m.jnt_range[jid]))
            for j in _SPRINGS:
                self.q_home[m.jnt_qposadr[m.joint(f"{s}-{j}").id]] = 0.0
        self.dofs = np.array(self.dofs)
        self.lim_adr = np.array([a for a, _, _ in self.limited])
        self.lim_lo = np.array([lo for _, lo, _ in self.limited])
        self.lim_hi = np.array([hi for _, _, hi in self.limited])
        # foot capsules: body, centre and unit axis in the body frame
        self.foot_body, self.foot_c, self.foot_a = [], [], []
        for s in ("left", "right"):
            b = m.body(f"{s}-foot").id
            g = [i for i in range(m.ngeom) if m.geom_bodyid[i] == b and m.geom_type[i] == mujoco.mjtGeom.mjGEOM_CAPSULE][0]
            R = np.zeros(9)
            mujoco.mju_quat2Mat(R, m.geom_quat[g])
            axis = R.reshape(3, 3)[:, 2]
            ends = np.array([m.geom_pos[g] + axis * m.geom_size[g, 1], m.geom_pos[g] - axis * m.geom_size[g, 1]])
            ends = ends[np.argsort(ends[:, 0])]
            a = ends[1] - ends[0]
            self.foot_body.append(b)
            self.foot_c.append(ends.mean(axis=0))
            self.foot_a.append(a / np.linalg.norm(a))
        # orient each axis heel -> toe: forward (+x) in the home pose
        mujoco.mj_kinematics(m, self.d)
        for side in range(2):
            if (self.d.xmat[self.foot_body[side]].reshape(3, 3) @ self.foot_a[side])[0] < 0:
                self.foot_a[side] = -self.foot_a[side]
        self.eqs = [(int(m.eq_obj1id[e]), int(m.eq_obj2id[e]), m.eq_data[e, :3].copy(), m.eq_data[e, 3:6].copy())
                    for e in range(m.neq)]
        self.left_geoms = [i for i in range(m.ngeom) if m.geom_contype[i] == 2 and m.geom_conaffinity[i] == 4]
        self.right_geoms = [i for i in range(m.ngeom) if m.geom_contype[i] == 4 and m.geom_conaffinity[i] == 2]
        self.pairs = [(a, b) for a in self.left_geoms for b in self.right_geoms]
        self._jp = np.zeros((3, m.nv))
        self._jr = np.zeros((3, m.nv))
        self._jp2 = np.zeros((3, m.nv))
        self.last_iters = 0

    # ---------------------------------------------------------------- residual and Jacobian
    def _point_jac(self, body, local):
        d = self.d
        R = d.xmat[body].reshape(3, 3)
        p = d.xpos[body] + R @ local
        self.mj.mj_jac(self.m, d, self._jp, None, p, body)
        return p, self._jp[:, self.dofs].copy()

    def residual(self, targets):
        """Residual (22,) and its Jacobian (22, 22) at the current ``self.d.qpos`` (kinematics must be fresh).

        ``targets``: (2, 3) world positions of the left and right foot capsule centres."""
        m, d = self.m, self.d
        rows, jac = [], []
        for side in range(2):
            b = self.foot_body[side]
            p, Jp = self._point_jac(b, self.foot_c[side])
            rows.append(p - targets[side])
            jac.append(Jp)
            self.mj.mj_jac(m, d, None, self._jr, d.xpos[b], b)
            a = d.xmat[b].reshape(3, 3) @ self.foot_a[side]
            Jr = self._jr[:, self.dofs]
            Ja = np.cross(Jr.T, a).T  # d a = w x a
            rows.append(a[1:])        # axis along +x: its y and z components vanish (a_x > 0 checked later)
            jac.append(Ja[1:])
        for b1, b2, l1, l2 in self.eqs:
            p1, J1 = self._point_jac(b1, l1)
            p2, J2 = self._point_jac(b2, l2)
            rows.append(p1 - p2)
            jac.append(J1 - J2)
        return np.concatenate(rows), np.vstack(jac)

    def chain_residual(self) -> float:
        """Largest closed-chain (connect equality) violation [m] at the current configuration."""
        self.mj.mj_kinematics(self.m, self.d)
        err = 0.0
        for b1, b2, l1, l2 in self.eqs:
            p1 = self.d.xpos[b1] + self.d.xmat[b1].reshape(3, 3) @ l1
            p2 = self.d.xpos[b2] + self.d.xmat[b2].reshape(3, 3) @ l2
            err = max(err, float(np.max(np.abs(p1 - p2))))
        return err

    # ---------------------------------------------------------------- IK
    def solve(self, x, tol: float = 1e-9, max_iter: int = 30, q0=None):
        """Full configuration for the left-stance query ``x`` (6,); returns (qpos or None, residual norm).

        None when the solver did not converge or a joint left its range (unreachable)."""
        mj, m, d = self.mj, self.m, self.d
        dx, dy, dz, px, py, pz = (float(v) for v in x)
        q = (self.q_home if q0 is None else q0).copy()
        q[0:3] = (px, py, pz)
        q[3:7] = (1.0, 0.0, 0.0, 0.0)
        targets = np.array([[0.0, 0.0, FOOT_RADIUS], [dx, dy, FOOT_RADIUS + dz]])
        d.qpos[:] = q
        lam = 1e-6
        dq = np.zeros(m.nv)
        rn = math.inf
        for it in range(max_iter):
            mj.mj_kinematics(m, d)
            mj.mj_comPos(m, d)   # mj_jac needs cdof
            r, J = self.residual(targets)
            rn = float(np.max(np.abs(r)))
            if rn < tol:
                break
            step = np.linalg.solve(J.T @ J + lam * np.eye(J.shape[1]), -J.T @ r)
            n = np.linalg.norm(step)
            if n > 0.3:            # trust region on the joint step [rad]
                step *= 0.3 / n
            dq[:] = 0.0
            dq[self.dofs] = step
            mj.mj_integratePos(m, d.qpos, dq, 1.0)
        self.last_iters = it
        mj.mj_kinematics(m, d)
        if rn >= tol:
            return None, rn
        qp = d.qpos
        ok = np.all(qp[self.lim_adr] >= self.lim_lo - 1e-9) and np.all(qp[self.lim_adr] <= self.lim_hi + 1e-9)
        # feet pointing forward (not the flipped solution with the axis along -x)
        for side in range(2):
            if (d.xmat[self.foot_body[side]].reshape(3, 3) @ self.foot_a[side])[0] < 0.5:
                ok = False
        return (qp.copy() if ok else None), rn

    def distance(self, distmax: float = 1.0) -> float:
        """Signed distance between the legs at the current ``self.d`` (kinematics fresh)."""
        m, d = self.m, self.d
        return min(self.mj.mj_geomDistance(m, d, a, b, distmax, None) for a, b in self.pairs)

    def label(self, x, distmax: float = 1.0):
        """(distance or nan, closed-chain residual) for one left-stance query: IK, then the distance."""
        q, rn = self.solve(x)
        if q is None:
            return math.nan, rn
        return self.distance(distmax), rn


def leg_distance(x, ik: LegIK | None = None) -> float:
    """The geometric check: signed leg distance [m] for one left-stance query (nan when unreachable)."""
    ik = ik or LegIK()
    return ik.label(x)[0]
