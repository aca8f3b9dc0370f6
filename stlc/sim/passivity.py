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

Rates.  The whole law runs at every ``control`` call (2 kHz, one per physics step).  ``run.py``
builds a new :class:`WbcCommand` only on the ticks where ``will_solve()`` is True; this controller
asks for one every ``cmd_every`` ticks (default: the ``qp_every`` it is constructed with, so that
the loop pays for the command building as often as with the QP) and extrapolates the references in
between (c_d + cdot_d dt + 1/2 cddot_d dt^2, and the same for the swing points); the feedback itself
always uses the current state.  ``cmd_every=1`` refreshes every tick.  Two slowly varying pieces are
refreshed every ``proj_every`` ticks (default 4, 2 ms) and held in between: the loop projection G
(the rods move little in 2 ms; it is the costliest piece, a 10 x 10 Cholesky solve on 12 x 32
Jacobian rows) with the hip axes, and the swing feed-forward map M_ss J^+; every Jacobian of the
feedback (contact points, swing points), the bias forces and the state are of the current tick.

Call :meth:`PassivityController.control` between ``mj_step1`` and ``mj_step2`` (the loop in
run.py does): it needs the current kinematics, bias forces, mass matrix and the dense equality
rows of ``efc_J``.
"""
from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter as _perf_counter

import numpy as np

from .wbc import LEFT, RIGHT, SIDE_NAME, CassieIndex, WbcCommand, _orientation_error, foot_points

__all__ = ["PbcGains", "PassivityController", "distribute_wrench"]


@dataclass
class PbcGains:
    """Gains of the passivity-based controller (see the module docstring for where each enters)."""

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
    reg_moment: float = 1e-4  # Lambda: regulariser of the moment rows
    damping: tuple = (4.0, 4.0, 4.0, 4.0, 1.0)  # motor-side damping [N m s/rad], per leg joint
    hip_ori_kp: tuple = (150.0, 150.0, 50.0)  # pelvis-on-stance-hip spring [N m/rad] (world roll, pitch, yaw)
    hip_ori_kd: tuple = (15.0, 15.0, 5.0)  # pelvis-on-stance-hip damper [N m s/rad]
    hip_yaw_kp: float = 0.0  # optional weak posture spring on the swing hip yaw [N m/rad]


def _skew_into(S: np.ndarray, r) -> None:
    """S (3, 3) <- [r]x, so that S @ f = r x f."""
    S[0, 1], S[0, 2] = -r[2], r[1]
    S[1, 0], S[1, 2] = r[2], -r[0]
    S[2, 0], S[2, 1] = -r[1], r[0]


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
                 proj_every: int = 4, **ignored):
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

    def will_solve(self) -> bool:
        """True on the ticks where the next :meth:`control` call wants a fresh :class:`WbcCommand`.

        There is nothing to solve; ``run.py`` uses this to decide whether to build the command, so it
        is True every ``cmd_every`` ticks (the references are extrapolated in between).
        """
        return self._tick % self.cmd_every == 0

    def _projection(self, data) -> np.ndarray:
        """G (nv, 16), qdot = G v: the loop-closed, rigid-spring model (identical to wbc's)."""
        Jeq = data.efc_J[: 12 * self.m.nv].reshape(12, self.m.nv)
        Ad = Jeq[:, self._dep_used]
        AtA = Ad.T @ Ad
        rhs = Ad.T @ Jeq[:, self.idx.ind_dof]
        _, X, info = self._dposv(AtA, rhs, overwrite_a=1, overwrite_b=1)
        if info != 0:
            X = np.linalg.pinv(Ad, rcond=1e-6) @ Jeq[:, self.idx.ind_dof]
        self._G[self._dep_used] = -X
        return self._G

    # ------------------------------------------------------------------ control
    def control(self, data, cmd: WbcCommand) -> np.ndarray:
        """Actuator torques (model.nu,) for this physics step; also writes ``data.ctrl``."""
        t0 = _perf_counter() if self.solve_times is not None else 0.0
        if self._tick % self.cmd_every == 0:
            self._t_cmd = data.time
        self._tick += 1
        try:
            tau = self._law(data, cmd, data.time - self._t_cmd)
            ok = bool(np.isfinite(tau).all())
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
        data.ctrl[:] = tau * self._inv_gear
        self.last_tau = tau
        if self.solve_times is not None:
            self.solve_times.append(_perf_counter() - t0)
        return tau

    def _foot_ends(self, data, side: int, out: np.ndarray) -> np.ndarray:
        """The two capsule end points of a foot (heel, toe), as :func:`stlc.sim.wbc.foot_points`,
        from the geom frame (fewer numpy calls)."""
        g = self.idx.foot_geom[side]
        x = data.geom_xpos[g]
        xm = data.geom_xmat[g]
        hl = self._half_len[side]
        ax0, ax1, ax2 = hl * xm[2], hl * xm[5], hl * xm[8]
        out[0, 0], out[0, 1], out[0, 2] = x[0] + ax0, x[1] + ax1, x[2] + ax2
        out[1, 0], out[1, 1], out[1, 2] = x[0] - ax0, x[1] - ax1, x[2] - ax2
        return out

    def _refresh_model(self, data, swing: int):
        """The slowly varying pieces, every ``proj_every`` ticks: G and the swing feed-forward map."""
        mj, m = self._mj, self.m
        G = self._projection(data)
        np.copyto(self._Ga, G[:, 6:])
        self._P_ff = None
        if swing >= 0 and self.g.swing_ff:
            mj.mj_fullM(m, data, self._M)
            Gs = self._Ga[:, 5 * swing:5 * swing + 5]
            Mss = Gs.T @ self._M @ Gs
            Jss = self._Js @ Gs  # the swing points' Jacobian of this tick (filled before the call)
            JtJ = Jss.T @ Jss
            JtJ.flat[::6] += 1e-4
            # P = M_ss (J^T J + eps)^-1 J^T: tau_ff = P xddot_d (least-squares inverse kinematics)
            _, X, info = self._dposv(JtJ, np.ascontiguousarray(Jss.T))
            if info == 0:
                self._P_ff = Mss @ X
        self._proj_side = swing
        # hip axes (world), for the pelvis moment delivered by the stance hips: -H tau_hip = M_p
        for s_ in (LEFT, RIGHT):
            H = data.xaxis[self._hip_jnt[s_]]  # rows: roll, yaw, pitch axes
            try:
                self._Hinv[s_] = np.linalg.inv(H.T)
            except np.linalg.LinAlgError:
                self._Hinv[s_] = np.zeros((3, 3))

    def _law(self, data, cmd: WbcCommand, tc: float) -> np.ndarray:
        mj, m, idx, g = self._mj, self.m, self.idx, self.g
        dt = m.opt.timestep
        qvel = data.qvel
        sw = cmd.swing_side
        stance = self._stance_lists[bool(cmd.contact[0])][bool(cmd.contact[1])]
        n = 2 * len(stance)
        # ---- all point Jacobians of this tick: stance contact points, then the swing points
        Jr = self._Jraw
        jp = self._jp
        pts = self._pts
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
        if self._tick_law % self.proj_every == 0 or sw != self._proj_side:
            self._refresh_model(data, sw)
        self._tick_law += 1
        Ga = self._Ga
        JG = Jr[:nrow] @ Ga  # (nrow, 10): point velocities per unit motor velocity
        h = data.qfrc_bias - data.qfrc_passive
        tau = h @ Ga  # gravity / Coriolis (/ rod) compensation on the motors
        tau -= self.damping * qvel[idx.act_dof]

        # ---- centroidal outputs
        pel = idx.pelvis
        com = data.subtree_com[pel]
        mj.mj_subtreeVel(m, data)
        vcom = data.subtree_linvel[pel].copy()
        self.last_vcom = vcom
        if tc > 0.0:
            e = cmd.com_pos + cmd.com_vel * tc + (0.5 * tc * tc) * cmd.com_acc - com
            v_d = cmd.com_vel + cmd.com_acc * tc
        else:
            e = cmd.com_pos - com
            v_d = cmd.com_vel
        self.int_z = min(max(self.int_z + e[2] * dt, -0.05), 0.05)
        acc = cmd.com_acc + self._com_kp * e + self._com_kd * (v_d - vcom)
        acc[2] += g.com_ki_z * self.int_z + self._grav_z
        if not cmd.com_xy_feedback:
            acc[0] = cmd.com_acc[0]
            acc[1] = cmd.com_acc[1]
        omega = data.xmat[pel].reshape(3, 3) @ qvel[3:6]
        e_R = _orientation_error(data.xquat[pel], cmd.yaw)
        ori = self.int_ori
        ori += e_R * dt
        np.minimum(np.maximum(ori, -0.1, out=ori), 0.1, out=ori)
        wrench = self._wrench
        wrench[:3] = acc
        wrench[:3] *= self.mass
        wrench[3:] = self._Ic * (self._ori_kp * e_R - self._ori_kd * omega + g.ori_ki * ori)

        # ---- force distribution over the stance points (closed form) and J^T
        if n:
            A = self._A[:, :3 * n]
            S = self._S
            for i in range(n):
                _skew_into(S, pts[i] - com)
                A[3:6, 3 * i:3 * i + 3] = S
            AW = A * self._winv[:3 * n]
            K = AW @ A.T
            K.flat[::7] += self._reg
            _, y, info = self._dposv(K, wrench)
            if info != 0:
                raise np.linalg.LinAlgError("force distribution: singular")
            f = (AW.T @ y).reshape(n, 3)
            mx = cmd.max_normal
            fmax = None
            if mx[0] != np.inf or mx[1] != np.inf:
                fmax = np.repeat([0.5 * mx[s] for s in stance], 2)
            _clamp_cone(f, g.mu, g.f_min, fmax)
            self.last_forces = f
            tau -= f.ravel() @ JG[:3 * n]
            # the stance hip(s) hold the pelvis: a rotational spring-damper between pelvis and world,
            # realised as the moment M_p the stance hips exert on the pelvis (-H tau_hip = M_p)
            Mp = (self._hip_kp * e_R - self._hip_kd * omega) * (1.0 / len(stance))
            for s in stance:
                tau[5 * s:5 * s + 3] -= self._Hinv[s] @ Mp

        # ---- swing foot impedance (+ feed-forward)
        if sw >= 0:
            p = pts[n:n + 2]
            r0 = 3 * n
            if tc > 0.0:
                xd = cmd.swing_pos + cmd.swing_vel * tc + (0.5 * tc * tc) * cmd.swing_acc
                vd = cmd.swing_vel + cmd.swing_acc * tc
            else:
                xd, vd = cmd.swing_pos, cmd.swing_vel
            F = g.swing_kp * (xd - p).ravel() + g.swing_kd * (vd.ravel() - self._Js @ qvel)
            cols = slice(5 * sw, 5 * sw + 5)
            tau[cols] += F @ JG[r0:r0 + 6, cols]
            if self._P_ff is not None:
                tau[cols] += self._P_ff @ cmd.swing_acc.ravel()
            if g.hip_yaw_kp > 0.0:
                j = 5 * sw + 1
                tau[j] -= g.hip_yaw_kp * data.qpos[idx.act_qpos[j]]
        return tau
