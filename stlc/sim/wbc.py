"""Whole-body controller for Cassie: an inverse-dynamics QP on a loop-free reduced model.

Choice and justification
------------------------
The paper uses a passivity-based controller; the issue allows an inverse-dynamics QP with contact and
closed-chain constraints if it tracks as well.  We chose the QP because it enforces, in one place and by
construction, the things a passivity controller on Cassie must handle by hand: unilateral contact with
friction (line feet, no ankle roll), torque limits, and the two closed chains per leg.  The probe in the
brief (section 8) found what makes it work; we follow it, with one change it recommended: instead of
loop forces as decision variables, the controller's model has *no loops*.

Reduced (loop-free, rigid-spring) model.  Cassie has nv = 32 velocity coordinates.  Split them into
  independent  v    : the floating base (6) and the 10 motor joints (hip roll/yaw/pitch, knee, foot),
  rigid        -    : the knee-shin and heel springs, taken rigid inside the QP (qdot = 0),
  dependent    qd_d : achilles ball (3), tarsus, foot crank, plantar rod per leg.
The 4 ``connect`` equalities give J_eq qdot = 0 (12 rows), so
    qdot = G v,   G = [I on independent rows; 0 on spring rows; -pinv(J_eq,d) J_eq,i on dependent rows].
pinv is needed because the loops are redundant: the achilles rod's spin about its own axis is free
(an exact null column) and each plantar rod is a planar four-bar with three constraint rows but only
two independent ones (the third singular direction is degenerate).  Projecting the equations of motion
    M qdd + h = S^T tau + J_c^T f + J_eq^T lambda
onto G (G^T J_eq^T = 0, and the spring torques act on rows where G is zero) gives a 16-dof model
    M_r vdot + h_r = B tau + J_cr^T f,   M_r = G^T M G,  h_r = G^T h,  J_cr = J_c G,  B = [0; I_10],
without the loop forces, which is smaller and better conditioned than keeping them (the probe's
plantar-loop singular values were 0.5 / 0.07 / 0.003).  The dG/dt v term is neglected (second order
in the small rod velocities).  The real plant keeps its springs and loops; the QP's model error is what
the feedback terms absorb.

The QP (solved with quadprog, Goldfarb-Idnani dual active set, dense):
    min_{vdot, f}  sum_k w_k |A_k vdot - b_k|^2 + w_c |J_cr vdot + K_c v_c|^2 + w_f |f|^2 + w_tau |tau|^2
    s.t.           M_r[:6] vdot + h_r[:6] = J_cr[:, :6]^T f              (floating base: no actuation)
                   f_z >= f_min, |f_x|, |f_y| <= mu f_z                  (per stance contact point)
                   -tau_max <= M_r[6:] vdot + h_r[6:] - J_cr[:, 6:]^T f <= tau_max
Tasks k: CoM acceleration (PD + integral on height), pelvis angular acceleration (PD + integral on
the rotation-vector error), swing-foot end-point accelerations (trajectory feed-forward + PD), and a
weak joint posture term (keeps hip yaw and the null space of the line feet tame).  The contact
constraint is soft (large weight w_c, with velocity damping K_c) so that a touchdown that is a little
off never makes the QP infeasible.  In single support the stance ankle torque carries an extra weight:
a nearly passive ankle keeps the centre of pressure under the ankle axis, which is the pivot of the
planner's LIP/ALIP model.  tau is then evaluated from the affine map above; the torque-limit rows are
added only when the solution without them violates a limit (they rarely bind, and 20 rows cost time).

Rates.  The QP is solved every ``qp_every`` physics steps (1: 2 kHz, 2: 1 kHz; the closed loop's
default is 4, i.e. 500 Hz, because one solve costs ~0.4 ms in Python).  Between solves, and on top of every solve, a 2 kHz motor-side damping layer adds
    tau += -D (qdot_m - qdot_m^pred),   qdot_m^pred = qdot_m(t_qp) + vdot_m (t - t_qp),
i.e. damping of the deviation from the QP's own predicted motor velocity.  The brief's probe found the
feet flapping at 7-10 Hz without such a layer; damping toward the predicted velocity (not toward zero)
leaves the planned motion alone.
"""
from __future__ import annotations

from dataclasses import dataclass
from time import perf_counter as _perf_counter

import numpy as np

from .cassie import LEFT, RIGHT, SIDE_NAME, CassieIndex, WbcCommand, foot_points, orientation_error  # noqa: F401

__all__ = ["CassieIndex", "WbcGains", "WbcCommand", "WholeBodyController", "foot_points"]

#: The old private name, kept for callers that still import it (stlc/sim/passivity.py).
_orientation_error = orientation_error

@dataclass
class WbcGains:
    """Task gains (PD in 1/s^2 and 1/s) and QP weights.  Chosen for critically damped-ish tasks."""

    # double support only (single support leaves x, y to the planner).  The horizontal gains are
    # bounded by the support polygon: a LIP needs its centre of pressure at x + kp e / w^2, and with a
    # 0.16 m line foot kp = 60 pushed it past the toe and rocked the feet heel-to-toe; kp = 15 does not
    com_kp: tuple = (15.0, 20.0, 120.0)
    com_kd: tuple = (8.0, 9.0, 22.0)
    com_ki_z: float = 60.0
    ori_kp: float = 150.0
    ori_kd: float = 25.0
    ori_ki: float = 40.0
    swing_kp: float = 500.0
    swing_kd: float = 45.0
    post_kp: float = 60.0
    post_kd: float = 10.0
    w_com: tuple = (8.0, 8.0, 20.0)
    w_com_ss: tuple = (0.2, 0.2, 20.0)  # single support: xy left to the foot placement (ALIP)
    w_ori: float = 10.0
    w_swing: float = 20.0
    w_post: float = 0.05
    w_contact: float = 2000.0
    contact_kd: float = 40.0
    w_force: float = 1e-6
    w_tau: float = 1e-4
    w_ankle_ss: float = 1e-2  # extra weight on the stance ankle torque in single support
    w_reg: float = 1e-4
    f_min: float = 10.0  # minimum normal force per stance contact point [N]
    mu: float = 0.6  # friction used inside the QP (the floor has mu = 1)
    damping: tuple = (4.0, 4.0, 4.0, 4.0, 1.0)  # motor-side damping layer [N m s/rad], per leg joint


class WholeBodyController:
    """Inverse-dynamics QP (see the module docstring) plus a 2 kHz motor damping layer.

    Call :meth:`control` once per physics step *between* ``mj_step1`` and ``mj_step2`` (so that the
    kinematics, mass matrix, bias forces and constraint Jacobians are those of the current state);
    it writes ``data.ctrl`` and returns the joint torques.
    """

    def __init__(self, model, gains: WbcGains | None = None, qp_every: int = 1):
        import quadprog  # noqa: F401  (fail early with a clear ImportError)

        import mujoco

        if model.opt.jacobian == mujoco.mjtJacobian.mjJAC_SPARSE:
            raise ValueError("the whole-body controller reads dense constraint Jacobians: build the model "
                             "with stlc.sim.scene.build_model() (option jacobian = dense)")
        self.m = model
        self.idx = CassieIndex(model)
        self.g = gains or WbcGains()
        self.qp_every = max(1, int(qp_every))
        nv, ni = model.nv, self.idx.n_ind
        self._M = np.zeros((nv, nv))
        self._G = np.zeros((nv, ni))
        self._G[self.idx.ind_dof, np.arange(ni)] = 1.0
        self._jp = np.zeros((3, nv))
        self._jr = np.zeros((3, nv))
        self._jcom = np.zeros((3, nv))
        self._tick = 0
        self._tau_qp = np.zeros(model.nu)
        self._vd_act = np.zeros(model.nu)
        self._qd_act0 = np.zeros(model.nu)
        self._t_qp = 0.0
        self.int_z = 0.0
        self.int_ori = np.zeros(3)
        self.last_status = "ok"
        self.n_fail = 0
        self.damping = np.tile(np.asarray(self.g.damping), 2)
        self.last_tau = np.zeros(model.nu)
        self.last_forces = np.zeros(0)
        self.last_vcom = np.zeros(3)
        self._neg_tau_max = -self.idx.tau_max
        self._inv_gear = 1.0 / self.idx.gear
        self.solve_times = None  # set to [] to record the wall time of every QP solve [s]
        # preallocated / precomputed pieces of the QP
        spin = [int(model.jnt_dofadr[model.joint(f"{s}-achilles-rod").id]) for s in SIDE_NAME]
        self._dep_used = np.array([d_ for d_ in self.idx.dep_dof if d_ not in spin])
        self._Jraw = np.zeros((6 + 6 + 12, nv))
        from scipy.linalg.lapack import dposv

        self._dposv = dposv
        self._eye_f = {2: np.eye(6), 4: np.eye(12)}
        g = self.g
        self._com_kp = np.asarray(g.com_kp, dtype=float)
        self._com_kd = np.asarray(g.com_kd, dtype=float)
        self._w_com = np.asarray(g.w_com, dtype=float)
        self._w_com_ss = np.asarray(g.w_com_ss, dtype=float)
        self._w_tau_ds = np.full(model.nu, g.w_tau)
        self._w_tau_ss = []
        for side in (LEFT, RIGHT):
            wt = self._w_tau_ds.copy()
            wt[5 * side + 4] += g.w_ankle_ss
            self._w_tau_ss.append(wt)
        self._reg_diag = g.w_reg * np.eye(ni)
        self._reg_diag[6:, 6:] += g.w_post * np.eye(10)
        self._fric_t, self._fric_b = {}, {}
        for nc in (2, 4):  # friction pyramid + minimum normal force, transposed: (3 nc, 5 nc)
            F = np.zeros((3 * nc, 5 * nc))
            for i in range(nc):
                j, r = 3 * i, 5 * i
                F[j + 2, r] = 1.0
                F[[j, j + 2], r + 1] = [1.0, g.mu]
                F[[j, j + 2], r + 2] = [-1.0, g.mu]
                F[[j + 1, j + 2], r + 3] = [1.0, g.mu]
                F[[j + 1, j + 2], r + 4] = [-1.0, g.mu]
            self._fric_t[nc] = F
            fb = np.zeros(5 * nc)
            fb[::5] = g.f_min
            self._fric_b[nc] = fb

    def reset_integrators(self):
        self.int_z = 0.0
        self.int_ori[:] = 0.0

    def will_solve(self) -> bool:
        """True if the next :meth:`control` call solves the QP (then it needs a fresh command)."""
        return self._tick % self.qp_every == 0

    # ------------------------------------------------------------------ model pieces
    def _projection(self, data) -> np.ndarray:
        """G (nv, 16): qdot = G v for the loop-closed, rigid-spring model (see module docstring).

        The achilles ball's spin dof (an exact null column of J_eq) is dropped, which leaves a full
        column rank least-squares problem per leg (6 rows, 5 unknowns; one plantar row is redundant):
        qd_d = -(A_d^T A_d)^{-1} A_d^T A_i v, solved with LAPACK's Cholesky ``dposv`` on 10x10
        (A_d^T A_d has condition ~200: smallest singular value of A_d 0.038, largest 0.50).
        """
        Jeq = data.efc_J[: 12 * self.m.nv].reshape(12, self.m.nv)
        Ad = Jeq[:, self._dep_used]
        AtA = Ad.T @ Ad
        rhs = Ad.T @ Jeq[:, self.idx.ind_dof]
        _, X, info = self._dposv(AtA, rhs, overwrite_a=1, overwrite_b=1)  # LAPACK Cholesky solve
        if info != 0:  # singular loop Jacobian (should not happen): fall back to a pseudo-inverse
            X = np.linalg.pinv(Ad, rcond=1e-6) @ Jeq[:, self.idx.ind_dof]
        self._G[self._dep_used] = -X
        return self._G

    # ------------------------------------------------------------------ control
    def control(self, data, cmd: WbcCommand) -> np.ndarray:
        """Torques for this physics step; solves the QP every ``qp_every`` steps (see module docstring)."""
        idx = self.idx
        qd_act = data.qvel[idx.act_dof]
        if self._tick % self.qp_every == 0:
            if self.solve_times is not None:
                t0 = _perf_counter()
                self._solve(data, cmd)
                self.solve_times.append(_perf_counter() - t0)
            else:
                self._solve(data, cmd)
            self._qd_act0 = qd_act.copy()
            self._t_qp = data.time
        self._tick += 1
        qd_pred = self._qd_act0 + self._vd_act * (data.time - self._t_qp)
        tau = self._tau_qp - self.damping * (qd_act - qd_pred)
        tau = np.minimum(np.maximum(tau, self._neg_tau_max), idx.tau_max)
        data.ctrl[:] = tau * self._inv_gear
        self.last_tau = tau
        return tau

    def _solve(self, data, cmd: WbcCommand):
        import mujoco
        import quadprog

        m, idx, g = self.m, self.idx, self.g
        dt = m.opt.timestep * self.qp_every
        ni = idx.n_ind
        mujoco.mj_fullM(m, data, self._M)
        G = self._projection(data)
        v = data.qvel[idx.ind_dof]
        Mr = G.T @ self._M @ G
        hr = G.T @ (data.qfrc_bias - data.qfrc_passive)

        stance = [s for s in (LEFT, RIGHT) if cmd.contact[s]]
        nc = 2 * len(stance)
        swing = cmd.swing_side
        # raw Jacobians stacked: rows 0-2 CoM, 3-5 pelvis angular, then swing ends (6), contacts (3 nc)
        nrow = 6 + (6 if swing >= 0 else 0) + 3 * nc
        Jraw = self._Jraw[:nrow]
        mujoco.mj_jacSubtreeCom(m, data, self._jcom, idx.pelvis)
        Jraw[0:3] = self._jcom
        mujoco.mj_jacBody(m, data, self._jp, self._jr, idx.pelvis)
        Jraw[3:6] = self._jr
        r = 6
        if swing >= 0:
            sw_pts = foot_points(m, data, idx, swing)
            for p in sw_pts:
                mujoco.mj_jac(m, data, self._jp, None, p, idx.foot_body[swing])
                Jraw[r:r + 3] = self._jp
                r += 3
        foot_of_pt = []
        for s in stance:
            for p in foot_points(m, data, idx, s):
                mujoco.mj_jac(m, data, self._jp, None, p, idx.foot_body[s])
                Jraw[r:r + 3] = self._jp
                r += 3
                foot_of_pt.append(s)
        J = Jraw @ G  # (nrow, 16)
        Jv = J @ v

        # task accelerations b and weights w for the rows of J (contacts: soft no-slip)
        b = np.empty(nrow)
        w = np.empty(nrow)
        com = data.subtree_com[idx.pelvis]
        vcom = Jv[0:3]
        e = cmd.com_pos - com
        self.int_z = min(max(self.int_z + e[2] * dt, -0.05), 0.05)
        b[0:3] = cmd.com_acc + self._com_kp * e + self._com_kd * (cmd.com_vel - vcom)
        b[2] += g.com_ki_z * self.int_z
        if not cmd.com_xy_feedback:
            b[0:2] = cmd.com_acc[:2]
        self.last_vcom = vcom.copy()
        w[0:3] = self._w_com if len(stance) == 2 else self._w_com_ss
        e_ori = orientation_error(data.xquat[idx.pelvis], cmd.yaw)
        self.int_ori = np.minimum(np.maximum(self.int_ori + e_ori * dt, -0.1), 0.1)
        b[3:6] = g.ori_kp * e_ori - g.ori_kd * Jv[3:6] + g.ori_ki * self.int_ori
        w[3:6] = g.w_ori
        r = 6
        if swing >= 0:
            pe = sw_pts.ravel()
            b[r:r + 6] = cmd.swing_acc.ravel() + g.swing_kp * (cmd.swing_pos.ravel() - pe) \
                + g.swing_kd * (cmd.swing_vel.ravel() - Jv[r:r + 6])
            w[r:r + 6] = g.w_swing
            r += 6
        Jc = J[r:]
        b[r:] = -g.contact_kd * Jv[r:]
        w[r:] = g.w_contact

        nf = 3 * nc
        nx = ni + nf
        H = np.zeros((nx, nx))
        c = np.zeros(nx)
        JtW = J.T * w
        H[:ni, :ni] = JtW @ J
        c[:ni] = JtW @ b
        # weak joint posture + regularisation
        q_act = data.qpos[idx.act_qpos]
        H[:ni, :ni] += self._reg_diag
        c[6:ni] += g.w_post * (g.post_kp * (idx.home_q - q_act) - g.post_kd * v[6:])
        if nf:
            H[ni:, ni:] += g.w_force * self._eye_f[nc]
        # tau = T x + t0, T = [Mr[6:], -Jc[:, 6:]^T]
        T = np.empty((10, nx))
        T[:, :ni] = Mr[6:]
        T[:, ni:] = -Jc[:, 6:].T
        t0 = hr[6:]
        # torque regularisation; in single support the stance ankle gets an extra weight: a (nearly)
        # passive ankle keeps the centre of pressure under the ankle axis, the pivot the planner assumes
        wt = self._w_tau_ss[stance[0]] if len(stance) == 1 else self._w_tau_ds
        TtW = T.T * wt
        H += TtW @ T
        c -= TtW @ t0

        # constraints, built transposed for quadprog (C^T x >= b): base dynamics (equalities), friction
        unload = np.isfinite(cmd.max_normal[0]) or np.isfinite(cmd.max_normal[1])
        n_unload = sum(1 for i in range(nc) if np.isfinite(cmd.max_normal[foot_of_pt[i]])) if unload else 0
        ncon = 6 + 5 * nc + n_unload
        Ct = np.zeros((nx, ncon))
        bc = np.zeros(ncon)
        Ct[:ni, :6] = Mr[:6].T
        Ct[ni:, :6] = -Jc[:, :6]
        bc[:6] = -hr[:6]
        if nc:
            Ct[ni:, 6:6 + 5 * nc] = self._fric_t[nc]
            bc[6:6 + 5 * nc] = self._fric_b[nc]
            col = 6 + 5 * nc
            for i in range(nc if n_unload else 0):
                fm = cmd.max_normal[foot_of_pt[i]]
                if np.isfinite(fm):
                    Ct[ni + 3 * i + 2, col] = -1.0
                    bc[col] = -max(0.5 * fm, g.f_min)
                    col += 1
        try:  # H is symmetric by construction (sums of A^T W A)
            x = quadprog.solve_qp(H, c, Ct, bc, 6)[0]
            tau = T @ x + t0
            if np.any(np.abs(tau) > idx.tau_max):
                # torque limits are rarely active: add them only when the unconstrained-torque solution
                # violates them (saves 20 rows in the common case)
                Ct2 = np.hstack([Ct, T.T, -T.T])
                bc2 = np.concatenate([bc, -idx.tau_max - t0, -idx.tau_max + t0])
                x = quadprog.solve_qp(H, c, Ct2, bc2, 6)[0]
                tau = T @ x + t0
            self.last_status = "ok"
        except ValueError as exc:  # infeasible: keep the previous torques; the damping layer acts
            self.n_fail += 1
            self.last_status = str(exc)
            return
        self._tau_qp = np.minimum(np.maximum(tau, -idx.tau_max), idx.tau_max)
        self._vd_act = x[6:ni].copy()
        self.last_forces = x[ni:]
        self.last_vdot = x[:ni]
        # diagnostics: commanded vs QP-achieved CoM and pelvis angular accelerations (J vdot, no Jdot v)
        self.last_task_cmd = b[:6].copy()
        self.last_task_qp = J[:6] @ x[:ni]
