"""A 2 kHz passivity-based whole-body controller for Cassie: closed form, no QP.

A drop-in alternative to :class:`stlc.sim.wbc.WholeBodyController` (same constructor shape, the same
``control(data, cmd: WbcCommand) -> tau``, ``reset_integrators()``, ``will_solve()``, and the
attributes ``idx``, ``n_fail``, ``last_vcom``, ``last_tau``, ``last_forces``, ``solve_times`` that
:func:`stlc.sim.run.simulate` reads).

The law
-------
It is the balancing controller of Ott, Roa and Hirzinger ("Posture and balance control for biped
robots based on contact force optimization", Humanoids 2011) in the multi-contact form of Henze, Ott
and Roa ("Passivity-based whole-body balancing for torque-controlled humanoid robots in multi-contact
scenarios", IJRR 35(12), 2016), with the QP of the force distribution replaced by a closed-form
weighted pseudo-inverse plus a projection on the friction cone, and with the swing leg as a
Cartesian impedance (the task-space compliance of the same papers).  The Cassie-specific pieces
(closed chains, springs, line feet) follow :mod:`stlc.sim.wbc`; the split of the outputs (CoM height
and pelvis orientation by the stance leg(s), horizontal CoM left to foot placement in single support,
swing foot as a task-space output) is the one of Gong et al., "Feedback control of a Cassie bipedal
robot: walking, standing, and riding a Segway" (ACC 2019), there realised by joint-level PD on
virtual constraints, here by forces.

Notation: m the total mass, c the CoM, p_i the stance contact points (the two ends of each stance
foot's line capsule, i = 1..n, n = 2 or 4), f_i in R^3 their ground reaction forces, R the pelvis
orientation, omega its angular velocity (world), g = (0, 0, -9.81).

1. Desired centroidal wrench (a PD, i.e. a spring-damper, on the centroidal outputs):

       f_d   = m (a_ff + K_p (c_d - c) + K_d (cdot_d - cdot) + k_i int e_z dt e_z - g)
       tau_d = I_c (K_R e_R - D_R omega + k_iR int e_R dt)

   e_R the rotation vector of R_d R^T (R_d: yaw only), I_c the centroidal inertia at the home pose
   (diagonal, computed once).  In single support (``cmd.com_xy_feedback`` False) the horizontal
   rows keep only the feed-forward a_ff,xy = w^2 (c - p_pivot) of the planner's LIP: horizontal
   balance is the planner's job, by foot placement; the height keeps its PD.

2. Force distribution.  The centroidal dynamics are exact:
       m cddot = sum_i f_i + m g,   Ldot = sum_i (p_i - c) x f_i,
   i.e. A f = (f_d, tau_d) with A = [[I ... I], [[p_1 - c]x ... [p_n - c]x]] (6 x 3n).  We take the
   regularised weighted least-squares solution (closed form, one 6x6 Cholesky solve)

       f* = W^-1 A^T (A W^-1 A^T + Lambda)^-1 (f_d, tau_d)

   (W: per-component weights, tangential components dearer than normal ones; Lambda: a small
   regulariser which makes the rank-5 single-support case, a line foot that cannot produce a moment
   about its own axis, well posed), then clamp every point's force onto the friction cone:
   f_z <- min(max(f_z, f_min), f_max,foot / 2), f_t <- f_t min(1, mu f_z / |f_t|).  The clamp is a
   projection on a convex set; the wrench it cannot deliver is lost (it is what the QP would also give
   up), never turned into a NaN.

3. Joint torques.  Cassie's loops and springs are eliminated as in :mod:`stlc.sim.wbc`:
   qdot = G v, v = (base 6, motors 10), springs rigid, dependent rod dofs from the loop Jacobian.
   With h = qfrc_bias - qfrc_passive and the reduced Jacobians J_c = J_c,raw G, J_s = J_s,raw G,

       tau = [G^T h]_act                              gravity / Coriolis compensation (all motors)
             - [J_c^T]_act f*                          the stance legs push the ground with f*
             - sum_stance H_s^-1 M_p / n_stance         the stance hips hold the pelvis (below)
             + [J_s^T]_swing (K_s (x_s,d - x_s) + D_s (xdot_s,d - xdot_s))   swing foot impedance
             + M_ss J_s,swing^+ xddot_s,d              feed-forward of the swing reference
             - D_m qdot_m                              motor-side damping (all motors)

   Pelvis term: M_p = K_h e_R - D_h omega is a rotational spring-damper between the world and the
   pelvis, exerted by the stance hip joints (H_s = [roll, yaw, pitch axes] of that hip in world
   coordinates; a hip torque tau_i acts with +a_i tau_i on the thigh and -a_i tau_i on the pelvis, so
   -H_s tau_hip = M_p).  It is the "stance hip regulates the torso" of Gong et al. (there a joint PD on
   the virtual constraints), and it is Ott et al.'s choice of the trunk orientation (not the
   whole-body angular momentum) as the rotational coordinate: without it the force-controlled stance
   leg leaves the pelvis attitude to the centroidal moment alone, and single support shook the pelvis
   (~9 deg rms tilt in the first trial, 0.5 deg with it).  M_ss = G_s^T M G_s is the swing leg's
   motor-space inertia (loops closed), J^+ a damped least-squares inverse (J^T J + 1e-4 I)^-1 J^T.

   then clipped to the motor torque limits (gear x ctrlrange).  In static equilibrium the joint rows
   of M vdot + h = S^T tau + J_c^T f give exactly f = f*, and the base rows are the wrench balance of
   step 2 (the base rows of a floating base's gravity vector are the total gravity wrench m g at c).

Why it is passive.  Take coordinates (c, R, q) as in Ott et al.; in them the gravity acts on c only
(potential m g^T c) and the closed loop with the desired wrench realised is

       M(q) nu_dot + C nu + D nu + dV/d(c, R) = f_ext-terms,
   V = 1/2 e_c^T m K_p e_c + 1/2 e_R^T (I_c K_R + K_h) e_R (rotational springs) + 1/2 e_s^T K_s e_s,
   storage S = 1/2 nu^T M nu + V.

With the skew symmetry of Mdot - 2C, Sdot = -nu^T D nu + nu^T tau_ext <= nu^T tau_ext: passive
w.r.t. the external port (a push), with the damping matrices D = (m K_d, I_c D_R + D_h, D_s, D_m) > 0
dissipating.  Three things are not covered by the argument and are stated, not hidden: the
feed-forward terms (a_ff, the swing acceleration) make the error system non-autonomous; the
friction-cone clamp, when active, leaves the wrench short (it is passive -- it removes energy
input -- but no longer tracks); and the integral terms (bounded, slow) are a bias estimator for
the model error of the rigid-spring projection, not part of the storage.

Rates.  The whole law runs at every ``control`` call (2 kHz, one per physics step), on the state of
that tick: CoM position and velocity, pelvis orientation and angular velocity, swing-foot positions
and velocities, bias forces, motor velocities.  ``run.py`` builds a new :class:`WbcCommand` only on
the ticks where ``will_solve()`` is True; this controller asks for one every ``cmd_every`` ticks
(default: the ``qp_every`` it is constructed with, i.e. ``SimConfig.qp_every`` = 4: references at
500 Hz) and extrapolates the references in between (c_d + cdot_d dt + 1/2 cddot_d dt^2, the same for
the swing points).  The configuration-dependent maps are refreshed every ``proj_every`` ticks
(default 8, 4 ms) and at every change of the contact set, and held in between: the loop projection G,
the point Jacobians of the stance and swing feet through G, the force-distribution map
B = W^-1 A^T (A W^-1 A^T + Lambda)^-1 (so f* = B w is one product per tick; the clamp is per tick),
the hip axes, and the swing feed-forward map M_ss J^+ (M_ss itself every ``mass_every`` = 4 refreshes).
They are stacked into one motor map, so that a tick is ``tau = M_big @ (h, qdot, f, M_p, F_s, xddot_s,d)``
with the damping terms (motor damping, swing-point damping) folded into its velocity block; the 3-vector
algebra of a tick is done in Python floats (on small vectors numpy's per-call cost dominates).
``proj_every`` 4 and 8 walk identically (0.3 and 1.0 m/s, 8 s: CoM height rms 1.6 / 1.6 mm, touchdown
error 8.8 / 8.6 mm at 0.3 m/s); 8 is ~15 % faster.

Call :meth:`PassivityController.control` between ``mj_step1`` and ``mj_step2`` (the loop in
run.py does): it needs the current kinematics, bias forces, mass matrix and the dense equality
rows of ``efc_J``.
"""
from __future__ import annotations

import math
from dataclasses import dataclass
from time import perf_counter as _perf_counter

import numpy as np

from .cassie import LEFT, RIGHT, SIDE_NAME, CassieIndex, WbcCommand, rotvec_error

__all__ = ["PbcGains", "PassivityController", "distribute_wrench"]


@dataclass
class PbcGains:
    """Gains of the passivity-based controller (see the module docstring for where each enters).

    ``reg_moment`` = 1e-2 (10x ``reg_force``): the regularised least squares penalises the wrench residual
    by Lambda^-1, so the force rows now take priority over the moment rows. In single support a line foot
    cannot make a moment about its own axis; with moments first (1e-4, the first version) the solution
    bought the roll moment of the orientation PD with lateral ground force, i.e. a lateral CoM
    acceleration that the planner's LIP does not expect: with the STL-MPC the robot drifted sideways and
    fell (0 m/s at 5.9 s, 0.6 m/s at 6.6 s); with 1e-2 both walk (10 s), and ALIP walking is unchanged
    within 0.2 mm (the pelvis attitude is held by the stance-hip spring, not by the ground force).
    """

    com_kp: tuple = (15.0, 20.0, 120.0)  # [1/s^2], times m
    com_kd: tuple = (8.0, 9.0, 22.0)  # [1/s], times m
    com_ki_z: float = 60.0  # [1/s^3], times m; |int e_z| <= 0.05 m s
    ori_kp: tuple = (150.0, 150.0, 60.0)  # [1/s^2], times the centroidal inertia
    ori_kd: tuple = (25.0, 25.0, 15.0)  # [1/s]
    ori_ki: float = 40.0  # [1/s^3]; |int e_R| <= 0.1 rad s
    swing_kp: float = 900.0  # [N/m] per swing-foot end point (1500 chattered at 2 kHz: light foot)
    swing_kd: float = 25.0  # [N s/m] per end point
    swing_ff: bool = True  # feed-forward M_ss J^+ xddot_d of the swing reference
    mu: float = 0.6  # friction coefficient of the clamp (the floor has mu = 1)
    f_min: float = 10.0  # minimum normal force per stance contact point [N]
    w_tangent: float = 4.0  # cost of a tangential force component relative to a normal one
    reg_force: float = 1e-3  # Lambda: regulariser of the force rows [N^2 / N^2]
    reg_moment: float = 1e-2  # Lambda: regulariser of the moment rows (see PbcGains docstring)
    damping: tuple = (4.0, 4.0, 4.0, 4.0, 1.0)  # motor-side damping [N m s/rad], per leg joint
    swing_damping: tuple | None = None  # the swing leg's motor damping (None: ``damping``)
    hip_ori_kp: tuple = (150.0, 150.0, 50.0)  # pelvis-on-stance-hip spring [N m/rad] (world roll, pitch, yaw)
    hip_ori_kd: tuple = (15.0, 15.0, 5.0)  # pelvis-on-stance-hip damper [N m s/rad]
    hip_yaw_kp: float = 0.0  # optional weak posture spring on the swing hip yaw [N m/rad]


def _skew_into(S: np.ndarray, r) -> None:
    """S (3, 3) <- [r]x, so that S @ f = r x f."""
    S[0, 1], S[0, 2] = -r[2], r[1]
    S[1, 0], S[1, 2] = r[2], -r[0]
    S[2, 0], S[2, 1] = -r[1], r[0]


def _inv_transpose3(H):
    """(H^T)^-1 of a 3x3 nested list (rows a_0, a_1, a_2): rows (a_1 x a_2, a_2 x a_0, a_0 x a_1) / det;
    None when singular."""
    (a, b, c), (d, e, f), (g, h, i) = H
    c0 = (e * i - f * h, f * g - d * i, d * h - e * g)  # a_1 x a_2
    c1 = (h * c - i * b, i * a - g * c, g * b - h * a)  # a_2 x a_0
    c2 = (b * f - c * e, c * d - a * f, a * e - b * d)  # a_0 x a_1
    det = a * c0[0] + b * c0[1] + c * c0[2]
    if abs(det) < 1e-9:
        return None
    k = 1.0 / det
    return [[k * x for x in c0], [k * x for x in c1], [k * x for x in c2]]


def distribute_wrench(points, com, wrench, mu: float = 0.6, f_min: float = 10.0, f_max=None,
                      w_tangent: float = 4.0, reg_force: float = 1e-3, reg_moment: float = 1e-4,
                      out: np.ndarray | None = None) -> np.ndarray:
    """Contact forces (n, 3) for the desired centroidal wrench (6,) = (force, moment about ``com``).

    The closed form of step 2 of the module docstring: f* = W^-1 A^T (A W^-1 A^T + Lambda)^-1 w,
    then each point's force is clamped onto {f_min <= f_z <= f_max, |f_t| <= mu f_z} (``f_max``:
    None, or one upper bound per point).  ``points`` (n, 3) are world positions; the floor normal
    is +z.  Returns the clamped forces (a new array, or ``out``).
    """
    P = np.asarray(points, dtype=float)
    n = P.shape[0]
    A = np.zeros((6, 3 * n))
    S = np.zeros((3, 3))
    for i in range(n):
        A[0, 3 * i] = A[1, 3 * i + 1] = A[2, 3 * i + 2] = 1.0
        _skew_into(S, P[i] - com)
        A[3:6, 3 * i:3 * i + 3] = S
    winv = np.tile([1.0 / w_tangent, 1.0 / w_tangent, 1.0], n)
    AW = A * winv
    K = AW @ A.T
    K[[0, 1, 2], [0, 1, 2]] += reg_force
    K[[3, 4, 5], [3, 4, 5]] += reg_moment
    y = np.linalg.solve(K, np.asarray(wrench, dtype=float))
    f = (AW.T @ y).reshape(n, 3)
    return _clamp_cone(f, mu, f_min, f_max, out)


def _clamp_cone(f: np.ndarray, mu: float, f_min: float, f_max=None, out=None) -> np.ndarray:
    """Project each row (fx, fy, fz) onto f_min <= fz <= f_max, |(fx, fy)| <= mu fz (radial in f_t)."""
    o = f if out is None else out
    if o is not f:
        o[:] = f
    fz = np.maximum(o[:, 2], f_min)
    if f_max is not None:
        fz = np.minimum(fz, np.maximum(np.asarray(f_max, dtype=float), f_min))
    o[:, 2] = fz
    ft = np.sqrt(o[:, 0] ** 2 + o[:, 1] ** 2)
    lim = mu * fz
    over = ft > lim
    if over.any():
        s = lim[over] / ft[over]
        o[over, 0] *= s
        o[over, 1] *= s
    return o


class PassivityController:
    """The passivity-based whole-body controller of the module docstring (closed form, 2 kHz).

    ``PassivityController(model, gains=None, qp_every=1, cmd_every=None, proj_every=4, **ignored)``: ``gains`` a
    :class:`PbcGains` (anything else, e.g. a :class:`~stlc.sim.wbc.WbcGains` meant for the QP, is
    ignored and the defaults are used); ``qp_every`` is accepted for drop-in compatibility and sets
    the default command-refresh period ``cmd_every``.
    """

    def __init__(self, model, gains=None, qp_every: int = 1, cmd_every: int | None = None,
                 proj_every: int = 8, **ignored):
        import mujoco
        from scipy.linalg.lapack import dposv

        if model.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE:
            raise ValueError("the passivity controller reads dense constraint Jacobians: build the model "
                             "with stlc.sim.scene.build_model() (option jacobian = dense)")
        self._mj = mujoco
        self._dposv = dposv
        self.m = model
        self.idx = idx = CassieIndex(model)
        self.g = gains if isinstance(gains, PbcGains) else PbcGains()
        g = self.g
        self.qp_every = max(1, int(qp_every))
        self.cmd_every = max(1, int(cmd_every if cmd_every is not None else self.qp_every))
        nv, ni = model.nv, idx.n_ind
        self.mass = idx.mass
        self._grav = -np.asarray(model.opt.gravity, dtype=float)  # (0, 0, 9.81)
        # reduced-model projection (as in wbc._projection), preallocated
        self._G = np.zeros((nv, ni))
        self._G[idx.ind_dof, np.arange(ni)] = 1.0
        spin = [int(model.jnt_dofadr[model.joint(f"{s}-achilles-rod").id]) for s in SIDE_NAME]
        self._dep_used = np.array([d_ for d_ in idx.dep_dof if d_ not in spin])
        self._M = np.zeros((nv, nv))
        self._jp = np.zeros((3, nv))
        self._Jc = np.zeros((12, nv))
        self._Js = np.zeros((6, nv))
        self._A = np.zeros((6, 12))
        for i in range(4):
            self._A[0, 3 * i] = self._A[1, 3 * i + 1] = self._A[2, 3 * i + 2] = 1.0
        self._S = np.zeros((3, 3))
        self._winv = np.tile([1.0 / g.w_tangent, 1.0 / g.w_tangent, 1.0], 4)
        self._reg = np.array([g.reg_force] * 3 + [g.reg_moment] * 3)
        self._com_kp = np.asarray(g.com_kp, dtype=float)
        self._com_kd = np.asarray(g.com_kd, dtype=float)
        self._ori_kp = np.asarray(g.ori_kp, dtype=float)
        self._ori_kd = np.asarray(g.ori_kd, dtype=float)
        self.damping = np.tile(np.asarray(g.damping, dtype=float), 2)
        self._tau_max = idx.tau_max.copy()
        # motor limits: ctrlrange x gear, and forcerange where the model limits force
        if np.any(model.actuator_forcelimited):
            fr = np.abs(model.actuator_forcerange).min(axis=1)
            lim = model.actuator_forcelimited.astype(bool)
            self._tau_max[lim] = np.minimum(self._tau_max[lim], fr[lim] * idx.gear[lim])
        self._neg_tau_max = -self._tau_max
        self._inv_gear = 1.0 / idx.gear
        self._Ic = self._centroidal_inertia(model)
        self.proj_every = max(1, int(proj_every))
        self._Ga = np.zeros((nv, 10))
        self._Jraw = np.zeros((18, nv))
        self._Js = self._Jraw[12:18]
        self._pts = np.zeros((6, 3))
        self._wrench = np.zeros(6)
        self._grav_z = float(self._grav[2])
        self._P_ff = None
        self._proj_side = -2
        self._tick_law = 0
        self._stance_lists = ((( ), (RIGHT,)), ((LEFT,), (LEFT, RIGHT)))
        # capsule half length and the sign that makes end 0 the heel (the order of wbc.foot_points)
        self._half_len = []
        self._hip_jnt = [np.array([model.joint(f"{sn}-hip-{j}").id for j in ("roll", "yaw", "pitch")]) for sn in SIDE_NAME]
        self._Hinv = [np.zeros((3, 3)), np.zeros((3, 3))]
        self._hip_kp = np.asarray(g.hip_ori_kp, dtype=float)
        self._hip_kd = np.asarray(g.hip_ori_kd, dtype=float)
        import mujoco as _m
        for s_ in (LEFT, RIGHT):
            gid = idx.foot_geom[s_]
            Rg = np.zeros(9)
            _m.mju_quat2Mat(Rg, model.geom_quat[gid])
            axis = Rg.reshape(3, 3)[:, 2] * model.geom_size[gid, 1]
            heel_is_plus = np.allclose(model.geom_pos[gid] + axis, idx.foot_ends_local[s_][0])
            self._half_len.append(float(model.geom_size[gid, 1]) * (1.0 if heel_is_plus else -1.0))
        self._perm = np.concatenate([self._dep_used, idx.act_dof])
        self._Ga[idx.act_dof, np.arange(10)] = 1.0
        self._Dblk = np.zeros((10, nv))
        self._Dblk[np.arange(10), idx.act_dof] = -self.damping
        self.mass_every = 4  # mass matrix of the swing feed-forward: every 4th refresh (8 ms)
        self._dt = float(model.opt.timestep)
        self._h = np.zeros(nv)
        self._qm = np.zeros(10)
        self._ft, self._lim, self._fxy = np.zeros(4), np.zeros(4), np.zeros(4)
        self._psw = np.zeros((2, 3))
        self._Mss = None
        self._n_refresh = 0
        self._proj_key = None
        self._kp_l, self._kd_l = self._com_kp.tolist(), self._com_kd.tolist()
        self._okp_l, self._okd_l, self._Ic_l = self._ori_kp.tolist(), self._ori_kd.tolist(), self._Ic.tolist()
        self._hkp_l, self._hkd_l = self._hip_kp.tolist(), self._hip_kd.tolist()
        self._int_ori_l = (0.0, 0.0, 0.0)
        self._take_cmd(WbcCommand())
        # state
        self._tick = 0
        self._t_cmd = 0.0
        self.int_z = 0.0
        self.int_ori = np.zeros(3)
        self.n_fail = 0
        self.last_status = "ok"
        self.last_tau = np.zeros(model.nu)
        self.last_forces = np.zeros(0)
        self.last_wrench = np.zeros(6)
        self.last_vcom = np.zeros(3)
        self.solve_times = None  # set to [] to record the wall time of every control tick [s]

    @staticmethod
    def _centroidal_inertia(model) -> np.ndarray:
        """Diagonal of the composite rigid-body inertia about the CoM at the home pose (world axes)."""
        import mujoco

        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
        mujoco.mj_forward(model, d)
        c = d.subtree_com[1]
        I = np.zeros((3, 3))
        for b in range(1, model.nbody):
            mb = model.body_mass[b]
            R = d.ximat[b].reshape(3, 3)
            I += R @ np.diag(model.body_inertia[b]) @ R.T
            r = d.xipos[b] - c
            I += mb * (r @ r * np.eye(3) - np.outer(r, r))
        return np.diag(I).copy()

    # ------------------------------------------------------------------ API used by run.py
    def reset_integrators(self):
        self.int_z = 0.0
        self.int_ori[:] = 0.0
        self._int_ori_l = (0.0, 0.0, 0.0)

    def _take_cmd(self, cmd: WbcCommand):
        """Latch the references of a fresh command (extrapolated until the next one)."""
        self._cp, self._cv, self._ca = (np.asarray(cmd.com_pos, float).tolist(), np.asarray(cmd.com_vel, float).tolist(),
                                        np.asarray(cmd.com_acc, float).tolist())
        self._sp = np.array(cmd.swing_pos, dtype=float)
        self._sv = np.array(cmd.swing_vel, dtype=float)
        self._sa = np.array(cmd.swing_acc, dtype=float)
        self._cyaw_c, self._cyaw_s = math.cos(0.5 * cmd.yaw), math.sin(0.5 * cmd.yaw)
        self._sp_l, self._sv_l, self._sa_l = self._sp.ravel().tolist(), self._sv.ravel().tolist(), self._sa.ravel().tolist()

    def will_solve(self) -> bool:
        """True on the ticks where the next :meth:`control` call wants a fresh :class:`WbcCommand`.

        There is nothing to solve; ``run.py`` uses this to decide whether to build the command, so it
        is True every ``cmd_every`` ticks (the references are extrapolated in between).
        """
        return self._tick % self.cmd_every == 0

    def _projection(self, data) -> np.ndarray:
        """Ga (nv, 10): the motor columns of G, qdot = G v (the loop-closed, rigid-spring model of
        :mod:`stlc.sim.wbc`); the dependent rows solve the 12 loop rows in the least-squares sense
        (one permuted copy of the rows, one product, one Cholesky solve)."""
        nv, nd = self.m.nv, len(self._dep_used)
        Jeq = data.efc_J[: 12 * nv].reshape(12, nv)
        Jp = np.take(Jeq, self._perm, axis=1)  # (12, nd + 10): dependent dofs, then the motors
        MM = Jp[:, :nd].T @ Jp
        _, X, info = self._dposv(MM[:, :nd], MM[:, nd:], overwrite_a=1, overwrite_b=1)
        if info != 0:
            X = np.linalg.pinv(Jp[:, :nd], rcond=1e-6) @ Jp[:, nd:]
        self._Ga[self._dep_used] = -X
        return self._Ga

    # ------------------------------------------------------------------ control
    def control(self, data, cmd: WbcCommand) -> np.ndarray:
        """Actuator torques (model.nu,) for this physics step; also writes ``data.ctrl``."""
        t0 = _perf_counter() if self.solve_times is not None else 0.0
        if self._tick % self.cmd_every == 0:
            self._t_cmd = data.time
            self._take_cmd(cmd)
        self._tick += 1
        try:
            tau = self._law(data, cmd, data.time - self._t_cmd)
            ok = math.isfinite(tau.sum())  # a NaN or an infinity anywhere makes the sum non-finite
        except (FloatingPointError, np.linalg.LinAlgError, ValueError) as exc:
            tau, ok = None, False
            self.last_status = f"{type(exc).__name__}: {exc}"
        if not ok:  # safe fallback: motor damping only, counted like the QP's failures
            self.n_fail += 1
            if self.last_status == "ok":
                self.last_status = "non-finite torque"
            qd = data.qvel[self.idx.act_dof]
            tau = -self.damping * np.where(np.isfinite(qd), qd, 0.0)
        else:
            self.last_status = "ok"
        np.minimum(np.maximum(tau, self._neg_tau_max, out=tau), self._tau_max, out=tau)
        np.multiply(tau, self._inv_gear, out=data.ctrl)
        self.last_tau = tau
        if self.solve_times is not None:
            self.solve_times.append(_perf_counter() - t0)
        return tau

    def _foot_ends(self, data, side: int, out: np.ndarray) -> np.ndarray:
        """The two capsule end points of a foot (heel, toe), as :func:`stlc.sim.cassie.foot_points`,
        from the geom frame (fewer numpy calls)."""
        out.flat[:] = self._foot_ends_list(data, side)
        return out

    def _foot_ends_list(self, data, side: int) -> list:
        """The same as a flat list of 6 Python floats (heel xyz, toe xyz)."""
        g = self.idx.foot_geom[side]
        x0, x1, x2 = data.geom_xpos[g].tolist()
        xm = data.geom_xmat[g].tolist()
        hl = self._half_len[side]
        ax0, ax1, ax2 = hl * xm[2], hl * xm[5], hl * xm[8]
        return [x0 + ax0, x1 + ax1, x2 + ax2, x0 - ax0, x1 - ax1, x2 - ax2]

    def _refresh(self, data, stance, sw: int):
        """The slowly varying pieces, every ``proj_every`` ticks (and at every change of the contact
        set): the loop projection G, the point Jacobians of the stance and swing feet (through G), the
        force-distribution map B (f = B w), the hip axes, the swing feed-forward map, all stacked into
        one motor map ``_Mall`` (10 x (3n + 15)) so that a tick is one matrix-vector product:

            tau += _Mall @ (f (3n), M_p (3), F_swing (6), xddot_swing,d (6)).
        """
        mj, m, idx, g = self._mj, self.m, self.idx, self.g
        n = 2 * len(stance)
        Jr, jp, pts = self._Jraw, self._jp, self._pts
        r = 0
        for s in stance:
            self._foot_ends(data, s, pts[r:r + 2])
            b = idx.foot_body[s]
            for i in (r, r + 1):
                mj.mj_jac(m, data, jp, None, pts[i], b)
                Jr[3 * i:3 * i + 3] = jp
            r += 2
        if sw >= 0:
            self._foot_ends(data, sw, pts[r:r + 2])
            b = idx.foot_body[sw]
            for i in (r, r + 1):
                mj.mj_jac(m, data, jp, None, pts[i], b)
                Jr[3 * i:3 * i + 3] = jp
            self._Js = Jr[3 * r:3 * r + 6]
        nrow = 3 * (r + (2 if sw >= 0 else 0))
        Ga = self._projection(data)
        JG = Jr[:nrow] @ Ga  # (nrow, 10): point velocities per unit motor velocity
        ncol = 3 * n + 15
        Mall = np.zeros((10, ncol))
        self._f_nom = None
        if n:
            com = data.subtree_com[idx.pelvis]
            A = self._A[:, :3 * n]
            c0, c1, c2 = com.tolist()
            P = pts[:n].tolist()
            for i in range(n):
                r0, r1, r2 = P[i][0] - c0, P[i][1] - c1, P[i][2] - c2
                A[3:6, 3 * i:3 * i + 3] = ((0.0, -r2, r1), (r2, 0.0, -r0), (-r1, r0, 0.0))
            AW = A * self._winv[:3 * n]
            K = AW @ A.T
            K.flat[::7] += self._reg
            _, X, info = self._dposv(K, AW)  # X = K^-1 A W^-1 (6, 3n); B = X^T
            if info != 0:
                raise np.linalg.LinAlgError("force distribution: singular")
            self._B = np.ascontiguousarray(X.T)
            Mall[:, :3 * n] = -JG[:3 * n].T
            for s in stance:  # -H_s tau_hip = M_p / n_stance
                Hinv = _inv_transpose3(data.xaxis[self._hip_jnt[s]].tolist())  # rows: roll, yaw, pitch axes
                if Hinv is not None:
                    Mall[5 * s:5 * s + 3, 3 * n:3 * n + 3] = Hinv
                    Mall[5 * s:5 * s + 3, 3 * n:3 * n + 3] *= -1.0 / len(stance)
        if sw >= 0:
            cols = slice(5 * sw, 5 * sw + 5)
            r0 = 3 * n
            Mall[cols, 3 * n + 3:3 * n + 9] = JG[r0:r0 + 6, cols].T
            if g.swing_ff:
                # the swing leg's motor-space inertia (loops closed) changes slowly: refreshed every
                # ``mass_every`` refreshes and at every new swing leg
                if self._Mss is None or self._proj_side != sw or self._n_refresh % self.mass_every == 0:
                    mj.mj_fullM(m, data, self._M)
                    Gs = Ga[:, cols]
                    self._Mss = Gs.T @ self._M @ Gs
                Jss = JG[r0:r0 + 6, cols]
                JtJ = Jss.T @ Jss
                JtJ.flat[::6] += 1e-4
                # P = M_ss (J^T J + eps)^-1 J^T: tau_ff = P xddot_d (least-squares inverse kinematics)
                _, X, info = self._dposv(JtJ, np.ascontiguousarray(Jss.T))
                if info == 0:
                    Mall[cols, 3 * n + 9:3 * n + 15] = self._Mss @ X
        self._Mall = Mall
        # one map for the whole tick: tau = Mbig @ (h (nv), qvel (nv), f, M_p, F_pos, xddot_d); the
        # velocity block holds the motor damping and the swing damping -k_d J_s^T J_s qvel
        nv = m.nv
        Mbig = np.zeros((10, 2 * nv + ncol))
        Mbig[:, :nv] = Ga.T
        Mbig[:, nv:2 * nv] = self._Dblk
        if sw >= 0 and g.swing_damping is not None:
            for j in range(5):
                Mbig[5 * sw + j, nv + idx.act_dof[5 * sw + j]] = -g.swing_damping[j]
        if sw >= 0:
            Mbig[:, nv:2 * nv] -= g.swing_kd * (Mall[:, 3 * n + 3:3 * n + 9] @ self._Js)
        Mbig[:, 2 * nv:] = Mall
        self._Mbig = Mbig
        self._v = np.zeros(2 * nv + ncol)
        self._z = np.zeros(ncol)
        self._n = n
        self._proj_side = sw
        self._proj_key = (stance, sw)
        self._n_refresh += 1

    def _law(self, data, cmd: WbcCommand, tc: float) -> np.ndarray:
        """One tick of the law (module docstring) on the current state, with the maps of the last
        :meth:`_refresh`: the small vectors are Python floats (cheaper than numpy at this size), and
        the torques are one matrix-vector product ``_Mbig @ v``."""
        mj, m, idx, g = self._mj, self.m, self.idx, self.g
        dt = self._dt
        qvel = data.qvel
        sw = cmd.swing_side
        stance = self._stance_lists[bool(cmd.contact[0])][bool(cmd.contact[1])]
        if self._tick_law % self.proj_every == 0 or self._proj_key != (stance, sw):
            self._refresh(data, stance, sw)
        self._tick_law += 1
        n = self._n
        nv = m.nv
        v = self._v
        np.subtract(data.qfrc_bias, data.qfrc_passive, out=v[:nv])
        v[nv:2 * nv] = qvel

        # ---- centroidal outputs (Python floats)
        pel = idx.pelvis
        cx, cy, cz = data.subtree_com[pel].tolist()
        mj.mj_subtreeVel(m, data)
        vcom = data.subtree_linvel[pel]
        self.last_vcom = vcom.copy()
        vx, vy, vz = vcom.tolist()
        px, py, pz = self._cp
        ux, uy, uz = self._cv
        ax, ay, az = self._ca
        if tc > 0.0:
            hh = 0.5 * tc * tc
            px, py, pz = px + ux * tc + hh * ax, py + uy * tc + hh * ay, pz + uz * tc + hh * az
            ux, uy, uz = ux + ax * tc, uy + ay * tc, uz + az * tc
        ez = pz - cz
        self.int_z = iz = min(max(self.int_z + ez * dt, -0.05), 0.05)
        kp, kd = self._kp_l, self._kd_l
        mass = self.mass
        fz_d = mass * (az + kp[2] * ez + kd[2] * (uz - vz) + g.com_ki_z * iz + self._grav_z)
        if cmd.com_xy_feedback:
            fx_d = mass * (ax + kp[0] * (px - cx) + kd[0] * (ux - vx))
            fy_d = mass * (ay + kp[1] * (py - cy) + kd[1] * (uy - vy))
        else:
            fx_d, fy_d = mass * ax, mass * ay
        R = data.xmat[pel].tolist()
        w0, w1, w2 = qvel[3:6].tolist()
        o0 = R[0] * w0 + R[1] * w1 + R[2] * w2
        o1 = R[3] * w0 + R[4] * w1 + R[5] * w2
        o2 = R[6] * w0 + R[7] * w1 + R[8] * w2
        e0, e1, e2 = rotvec_error(data.xquat[pel].tolist(), self._cyaw_c, self._cyaw_s)
        i0, i1, i2 = self._int_ori_l
        i0 = min(max(i0 + e0 * dt, -0.1), 0.1)
        i1 = min(max(i1 + e1 * dt, -0.1), 0.1)
        i2 = min(max(i2 + e2 * dt, -0.1), 0.1)
        self._int_ori_l = (i0, i1, i2)
        okp, okd, Ic, ki = self._okp_l, self._okd_l, self._Ic_l, g.ori_ki
        z = []

        # ---- force distribution over the stance points (closed form), clamped onto the cone
        if n:
            f = (self._B @ [fx_d, fy_d, fz_d, Ic[0] * (okp[0] * e0 - okd[0] * o0 + ki * i0),
                            Ic[1] * (okp[1] * e1 - okd[1] * o1 + ki * i1),
                            Ic[2] * (okp[2] * e2 - okd[2] * o2 + ki * i2)]).tolist()
            mx = cmd.max_normal
            fmin, mu = g.f_min, g.mu
            for i in range(n):
                fx, fy, fz = f[3 * i], f[3 * i + 1], f[3 * i + 2]
                if fz < fmin:
                    fz = fmin
                top = 0.5 * mx[stance[i >> 1]]
                if fz > top:
                    fz = max(top, fmin)
                lim = mu * fz
                ft2 = fx * fx + fy * fy
                if ft2 > lim * lim:
                    s = lim / math.sqrt(ft2)
                    fx, fy = fx * s, fy * s
                z += (fx, fy, fz)
            hk, hd = self._hkp_l, self._hkd_l
            z += (hk[0] * e0 - hd[0] * o0, hk[1] * e1 - hd[1] * o1, hk[2] * e2 - hd[2] * o2)
            self.last_forces = z[:3 * n]

        # ---- swing foot impedance (position part; its damping is in _Mbig) + feed-forward
        if sw >= 0:
            p = self._foot_ends_list(data, sw)
            sp, sv, sa = self._sp_l, self._sv_l, self._sa_l
            kps, kds = g.swing_kp, g.swing_kd
            if tc > 0.0:
                hh = 0.5 * tc * tc
                z += [kps * (sp[j] + sv[j] * tc + hh * sa[j] - p[j]) + kds * (sv[j] + sa[j] * tc) for j in range(6)]
            else:
                z += [kps * (sp[j] - p[j]) + kds * sv[j] for j in range(6)]
            z += sa
        v[2 * nv:2 * nv + len(z)] = z
        tau = self._Mbig @ v
        if sw >= 0 and g.hip_yaw_kp > 0.0:
            j = 5 * sw + 1
            tau[j] -= g.hip_yaw_kp * data.qpos[idx.act_qpos[j]]
        return tau
