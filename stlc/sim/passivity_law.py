"""The per-tick part of the passivity-based law (:mod:`stlc.sim.passivity`) as one casadi function,
evaluated every 0.5 ms on MuJoCo's own state arrays with no copy, and the force-distribution
algebra it shares with :func:`stlc.sim.passivity.distribute_wrench`.

Why casadi: a tick of the law is a few hundred floating-point operations on 3-vectors plus one
10 x (2 nv + 27) matrix-vector product.  Written in Python floats it cost ~90 us per tick (the
interpreter, not the arithmetic); the same expressions as a casadi ``Function`` bound once to the
``MjData`` buffers (``Function.buffer``: inputs read in place, the command written straight into
``data.ctrl``) cost a few microseconds: ~14 us in casadi's virtual machine, ~4 us compiled to C
(:func:`compile_functions`, what :class:`~stlc.sim.passivity.PassivityController` runs by default: the
same operations in the same order, bit for bit).  The equations are exactly those of the module docstring of
:mod:`stlc.sim.passivity` (steps 1-3); nothing is linearised or held between ticks here: every
state-dependent quantity below is read from ``data`` at the tick.

Inputs (in this order; the first ten are ``MjData`` arrays, bound by pointer):
    qfrc_bias, qfrc_passive, qvel, qpos, subtree_com, subtree_linvel, xquat, xmat, geom_xpos, geom_xmat,
    par  -- the references and switches of :data:`PAR` (written when a command is latched, and ``tc``
            every tick),
    st   -- the integrator states (int e_z, int e_R),
    Mbig -- the motor map of the last refresh (10 x (2 nv + 27), column-major),
    B    -- the force-distribution map f* = B w (12 x 6, column-major; zero rows off the stance points).
Outputs: ctrl (nu) -- the clipped torques over the gears, tau (nu) -- the clipped torques,
check (1) -- the sum of the unclipped torques (non-finite iff any torque is), st_out (4) -- the
updated integrators, forces (12) -- the clamped contact forces.

The point layout is fixed: points 0, 1 the left heel and toe, 2, 3 the right heel and toe; z, the
vector that ``Mbig`` multiplies after (h, qdot), is (f (12), M_p (3), F_swing (6), xddot_swing,d (6)).
"""
from __future__ import annotations

import numpy as np

__all__ = ["N_PAR", "N_Z", "PAR", "build_law", "build_maps", "clamp_forces", "compile_functions", "cone_clamp",
           "distribute_wrench", "force_map", "force_map_expr", "inv_transpose3"]

#: the parameter vector's fields (name, length), in order
#: (the 27 reference numbers first, then the 11 switches, then tc: a latch is two slice writes)
_PAR_FIELDS = (("com_pos", 3), ("com_vel", 3), ("com_acc", 3), ("swing_pos", 6), ("swing_vel", 6),
               ("swing_acc", 6), ("yaw_cs", 2), ("max_normal", 2), ("xy_feedback", 1),
               ("swing_sel", 2), ("stance_pts", 4), ("tc", 1))
PAR = {}
_o = 0
for _name, _n in _PAR_FIELDS:
    PAR[_name] = slice(_o, _o + _n)
    _o += _n
N_PAR = _o
N_Z = 27  # f (12), M_p (3), F_swing (6), xddot_d (6)


def force_map_expr(ca, rel, w_tangent: float, reg_force: float, reg_moment: float, mask):
    """B (3n x 6) with f* = B w (step 2 of :mod:`stlc.sim.passivity`): B = W^-1 A^T (A W^-1 A^T + Lambda)^-1,
    as a casadi expression of the points relative to the CoM ``rel`` (n 3-vectors p_i - c, SX or MX);
    ``mask`` (n,) of 0/1 drops points (their columns of A are zero, so their rows of B are zero)."""
    cols = []
    for r in rel:
        skew = ca.vertcat(ca.horzcat(0, -r[2], r[1]), ca.horzcat(r[2], 0, -r[0]), ca.horzcat(-r[1], r[0], 0))  # [r]x
        cols.append(ca.vertcat(ca.DM.eye(3), skew))
    A = ca.horzcat(*cols)  # (6, 3n)
    winv = np.repeat(np.asarray(mask, dtype=float), 3) * np.array([1.0 / w_tangent, 1.0 / w_tangent, 1.0] * len(rel))
    AW = ca.mtimes(A, ca.DM(np.diag(winv)))
    K = ca.mtimes(AW, A.T) + ca.DM(np.diag([reg_force] * 3 + [reg_moment] * 3))
    # MX (the controller's maps): casadi's LDL^T linear solver, numeric at evaluation; SX: symbolic
    return (ca.solve(K, AW, "ldl") if isinstance(K, ca.MX) else ca.solve(K, AW)).T


_FORCE_MAP_FNS = {}


def force_map(rel, w_tangent: float, reg_force: float, reg_moment: float) -> np.ndarray:
    """:func:`force_map_expr` in numbers: ``rel`` (n, 3) -> B (3n, 6)."""
    import casadi as ca

    rel = np.asarray(rel, dtype=float)
    key = (rel.shape[0], w_tangent, reg_force, reg_moment)
    fn = _FORCE_MAP_FNS.get(key)
    if fn is None:
        x = ca.SX.sym("rel", 3 * rel.shape[0])
        pts = [x[3 * i:3 * i + 3] for i in range(rel.shape[0])]
        fn = _FORCE_MAP_FNS[key] = ca.Function("force_map", [x], [force_map_expr(ca, pts, w_tangent, reg_force, reg_moment,
                                                                                 np.ones(rel.shape[0]))])
    return np.asarray(fn(rel.reshape(-1)))


def cone_clamp(fx, fy, fz, mu: float, f_min: float, f_max):
    """One point's force projected onto {f_min <= f_z <= max(f_max, f_min), |f_t| <= mu f_z} (radial in
    f_t): casadi expressions (SX or numbers)."""
    import casadi as ca

    fz = ca.fmin(ca.fmax(fz, f_min), ca.fmax(f_max, f_min))
    lim = mu * fz  # > 0: f_min > 0
    s = ca.fmin(1.0, lim / ca.sqrt(fx * fx + fy * fy))  # |f_t| = 0 gives inf -> 1
    return fx * s, fy * s, fz


_CLAMP_FNS = {}


def clamp_forces(f: np.ndarray, mu: float, f_min: float, f_max) -> np.ndarray:
    """:func:`cone_clamp` applied to every row of ``f`` (n, 3) with ``f_max`` (n,) (numbers in, numbers out)."""
    import casadi as ca

    n = f.shape[0]
    fn = _CLAMP_FNS.get(n)
    if fn is None:
        x, top, p = ca.SX.sym("f", 3 * n), ca.SX.sym("top", n), ca.SX.sym("p", 2)
        out = []
        for i in range(n):
            out += cone_clamp(x[3 * i], x[3 * i + 1], x[3 * i + 2], p[0], p[1], top[i])
        fn = _CLAMP_FNS[n] = ca.Function("clamp", [x, top, p], [ca.vertcat(*out)])
    return np.asarray(fn(f.reshape(-1), np.asarray(f_max, dtype=float), [mu, f_min])).reshape(n, 3)


def distribute_wrench(points, com, wrench, mu: float = 0.6, f_min: float = 10.0, f_max=None,
                      w_tangent: float = 4.0, reg_force: float = 1e-3, reg_moment: float = 1e-4) -> np.ndarray:
    """Contact forces (n, 3) for the desired centroidal wrench (6,) = (force, moment about ``com``).

    Step 2 of :mod:`stlc.sim.passivity` with the controller's own pieces (:func:`force_map`, :func:`cone_clamp`):
    f* = W^-1 A^T (A W^-1 A^T + Lambda)^-1 w, then each point's force clamped onto {f_min <= f_z <= f_max, |f_t| <= mu f_z} (``f_max``: None, or one upper bound per
    point).  ``points`` (n, 3) are world positions; the floor normal is +z.
    """
    P = np.asarray(points, dtype=float)
    B = force_map(P - np.asarray(com, dtype=float), w_tangent, reg_force, reg_moment)
    f = (B @ np.asarray(wrench, dtype=float)).reshape(-1, 3)
    top = np.full(len(P), np.inf) if f_max is None else np.asarray(f_max, dtype=float)
    return clamp_forces(f, mu, f_min, top)


def _rotvec_error(ca, q, cw, sz):
    """World rotation vector of q_des q^-1, q_des = (cw, 0, 0, sz) (:func:`stlc.sim.cassie.rotvec_error`)."""
    w, x, y, z = q[0], -q[1], -q[2], -q[3]
    ew, ex, ey, ez = cw * w - sz * z, cw * x - sz * y, cw * y + sz * x, cw * z + sz * w
    sgn = ca.if_else(ew < 0, -1.0, 1.0)  # the shorter way round
    ew, ex, ey, ez = sgn * ew, sgn * ex, sgn * ey, sgn * ez
    n = ca.sqrt(ex * ex + ey * ey + ez * ez)
    k = ca.if_else(n < 1e-9, 2.0, 2.0 * ca.atan2(n, ew) / ca.fmax(n, 1e-12))
    return k * ex, k * ey, k * ez


def build_law(model, idx, gains, consts: dict):
    """The casadi function of the module docstring for this model and these gains.

    ``consts``: ``half_len`` (signed capsule half lengths, heel = centre + half_len * axis), ``Ic``
    (the centroidal inertia diagonal), ``tau_max`` (nu,), ``dt``.
    """
    import casadi as ca

    g = gains
    nv, nq, nb, ng, nu = model.nv, model.nq, model.nbody, model.ngeom, model.nu
    ncol = 2 * nv + N_Z
    MX = ca.MX
    h, passive, qvel, qpos = MX.sym("h", nv), MX.sym("passive", nv), MX.sym("qvel", nv), MX.sym("qpos", nq)
    scom, svel, xquat, xmat = MX.sym("scom", 3 * nb), MX.sym("svel", 3 * nb), MX.sym("xquat", 4 * nb), MX.sym("xmat", 9 * nb)
    gpos, gmat = MX.sym("gpos", 3 * ng), MX.sym("gmat", 9 * ng)
    par, st, Mbig, B = MX.sym("par", N_PAR), MX.sym("st", 4), MX.sym("Mbig", 10 * ncol), MX.sym("B", 72)

    # ---- the nonlinear small part (SX): steps 1 and 2, the swing impedance
    S = ca.SX
    c, v, q, R, w = S.sym("c", 3), S.sym("v", 3), S.sym("q", 4), S.sym("R", 9), S.sym("w", 3)
    feet = [(S.sym(f"p{s}", 3), S.sym(f"m{s}", 9)) for s in (0, 1)]
    p, s_st, Bs = S.sym("par", N_PAR), S.sym("st", 4), S.sym("B", 12, 6)
    P = {k: p[sl] for k, sl in PAR.items()}
    tc, dt, m = P["tc"], float(consts["dt"]), float(idx.mass)
    hh = 0.5 * tc * tc
    cd = P["com_pos"] + P["com_vel"] * tc + hh * P["com_acc"]  # references extrapolated from the latch
    ud = P["com_vel"] + P["com_acc"] * tc
    ad = P["com_acc"]
    kp, kd = g.com_kp, g.com_kd
    ez = cd[2] - c[2]
    iz = ca.fmin(ca.fmax(s_st[0] + ez * dt, -0.05), 0.05)
    fz_d = m * (ad[2] + kp[2] * ez + kd[2] * (ud[2] - v[2]) + g.com_ki_z * iz - float(model.opt.gravity[2]))
    fb = P["xy_feedback"]
    fx_d = m * (ad[0] + fb * (kp[0] * (cd[0] - c[0]) + kd[0] * (ud[0] - v[0])))
    fy_d = m * (ad[1] + fb * (kp[1] * (cd[1] - c[1]) + kd[1] * (ud[1] - v[1])))
    o = [R[3 * r] * w[0] + R[3 * r + 1] * w[1] + R[3 * r + 2] * w[2] for r in range(3)]  # omega, world
    e = _rotvec_error(ca, q, P["yaw_cs"][0], P["yaw_cs"][1])
    i_ori = [ca.fmin(ca.fmax(s_st[1 + j] + e[j] * dt, -0.1), 0.1) for j in range(3)]
    Ic = consts["Ic"]
    tau_d = [Ic[j] * (g.ori_kp[j] * e[j] - g.ori_kd[j] * o[j] + g.ori_ki * i_ori[j]) for j in range(3)]
    f = ca.mtimes(Bs, ca.vertcat(fx_d, fy_d, fz_d, *tau_d))
    forces = []
    for i in range(4):
        top = 0.5 * P["max_normal"][i // 2]
        fx, fy, fz = cone_clamp(f[3 * i], f[3 * i + 1], f[3 * i + 2], g.mu, g.f_min, top)
        on = P["stance_pts"][i]
        forces += [on * fx, on * fy, on * fz]
    Mp = [g.hip_ori_kp[j] * e[j] - g.hip_ori_kd[j] * o[j] for j in range(3)]
    ends = []
    for s, (gp, gm) in enumerate(feet):
        hl = consts["half_len"][s]
        ax = [hl * gm[2], hl * gm[5], hl * gm[8]]  # the capsule axis (third column of the geom frame)
        ends.append([gp[0] + ax[0], gp[1] + ax[1], gp[2] + ax[2], gp[0] - ax[0], gp[1] - ax[1], gp[2] - ax[2]])
    sel = P["swing_sel"]
    sp = P["swing_pos"] + P["swing_vel"] * tc + hh * P["swing_acc"]
    sv = P["swing_vel"] + P["swing_acc"] * tc
    Fsw = [g.swing_kp * (sp[j] - sel[0] * ends[0][j] - sel[1] * ends[1][j]) + g.swing_kd * sv[j] for j in range(6)]
    z = ca.vertcat(*forces, *Mp, *Fsw, P["swing_acc"])
    core = ca.Function("pbc_core", [c, v, q, R, w, feet[0][0], feet[0][1], feet[1][0], feet[1][1], p, s_st, Bs],
                       [z, ca.vertcat(iz, *i_ori), ca.vertcat(*forces)])

    # ---- the MX graph: slices of the MjData arrays, the core, the one matrix-vector product (step 3)
    pel = idx.pelvis
    gl, gr = idx.foot_geom
    z_mx, st_out, f_mx = core(scom[3 * pel:3 * pel + 3], svel[3 * pel:3 * pel + 3], xquat[4 * pel:4 * pel + 4],
                              xmat[9 * pel:9 * pel + 9], qvel[3:6], gpos[3 * gl:3 * gl + 3], gmat[9 * gl:9 * gl + 9],
                              gpos[3 * gr:3 * gr + 3], gmat[9 * gr:9 * gr + 9], par, st, ca.reshape(B, 12, 6))
    tau = ca.mtimes(ca.reshape(Mbig, 10, ncol), ca.vertcat(h - passive, qvel, z_mx))
    if g.hip_yaw_kp > 0.0:  # a weak posture spring on the swing hip yaw
        sel = par[PAR["swing_sel"]]
        yaw = np.zeros((nu, 2))
        yaw[1, 0] = yaw[6, 1] = -g.hip_yaw_kp
        tau = tau + ca.mtimes(ca.DM(yaw), ca.vertcat(sel[0] * qpos[int(idx.act_qpos[1])], sel[1] * qpos[int(idx.act_qpos[6])]))
    tmax = ca.DM(consts["tau_max"])
    tau_c = ca.fmin(ca.fmax(tau, -tmax), tmax)
    ctrl = tau_c * ca.DM(1.0 / idx.gear)
    return ca.Function("pbc_tick", [h, passive, qvel, qpos, scom, svel, xquat, xmat, gpos, gmat, par, st, Mbig, B],
                       [ctrl, tau_c, ca.sum1(tau), st_out, f_mx])


def inv_transpose3(ca, a):
    """(H^T)^-1 for H with rows a[0:3], a[3:6], a[6:9] (the hip axes), in closed form: rows
    (a_1 x a_2, a_2 x a_0, a_0 x a_1) / det; zero when |det| < 1e-9 (the pelvis term is then dropped)."""
    r = [a[0:3], a[3:6], a[6:9]]
    cross = lambda u, v: [u[1] * v[2] - u[2] * v[1], u[2] * v[0] - u[0] * v[2], u[0] * v[1] - u[1] * v[0]]
    c0, c1, c2 = cross(r[1], r[2]), cross(r[2], r[0]), cross(r[0], r[1])
    det = r[0][0] * c0[0] + r[0][1] * c0[1] + r[0][2] * c0[2]
    k = ca.if_else(ca.fabs(det) < 1e-9, 0.0, 1.0 / det)
    return ca.vertcat(ca.horzcat(*c0), ca.horzcat(*c1), ca.horzcat(*c2)) * k


def build_maps(model, idx, gains, consts: dict, stance: tuple, sw: int):
    """The configuration-dependent maps of one contact mode (``stance`` (left, right) booleans, ``sw``
    the swing side or -1) as a casadi function, written in place into the law's ``Mbig`` and ``B``.

    Inputs: ``Jr`` (12 x nv, row-major: the point Jacobians of the left heel, left toe, right heel, right
    toe), ``Jeq`` (12 x nv, row-major: the loop-closure rows of ``efc_J``), ``M`` (nv x nv, the mass
    matrix), ``subtree_com``, ``geom_xpos``, ``geom_xmat``, ``xaxis``.  The algebra is that of the module
    docstring of :mod:`stlc.sim.passivity` (step 3) and of :func:`force_map`:

        Ga = the motor columns of G: act rows I, dependent rows -(J_d^T J_d)^-1 J_d^T J_m
        JG = J_r Ga,  J_ss = the swing points' rows of JG on the swing leg's motors
        Mbig = [Ga^T | D_m - k_d S J_ss^T J_r,sw | -JG^T diag(stance) | -H_s^-1 / n_st | S J_ss^T | S M_ss J_ss^+]
        M_ss = S^T Ga^T M Ga S,  J^+ = (J^T J + 1e-4 I)^-1 J^T,  S: the swing leg's 5 motors.
    """
    import casadi as ca

    g = gains
    nv, nb, ng, nj = model.nv, model.nbody, model.ngeom, model.njnt
    MX, DM = ca.MX, ca.DM
    JrT, JeqT, M = MX.sym("JrT", nv, 12), MX.sym("JeqT", nv, 12), MX.sym("M", nv, nv)
    scom, gpos, gmat, xaxis = MX.sym("scom", 3 * nb), MX.sym("gpos", 3 * ng), MX.sym("gmat", 9 * ng), MX.sym("xaxis", 3 * nj)
    Jr, Jeq = JrT.T, JeqT.T
    dep, act = [int(i) for i in consts["dep"]], [int(i) for i in idx.act_dof]
    nd = len(dep)
    Jd, Jm = Jeq[:, dep], Jeq[:, act]
    X = ca.solve(ca.mtimes(Jd.T, Jd), ca.mtimes(Jd.T, Jm), "ldl")  # (nd, 10)
    P = DM(nv, 10 + nd)  # Ga = P [I; -X]: a constant scatter of the motor and the dependent rows
    for j, r in enumerate(act + dep):
        P[r, j] = 1.0
    Ga = ca.mtimes(P, ca.vertcat(DM.eye(10), -X))
    JG = ca.mtimes(Jr, Ga)  # (12, 10)
    n_st = int(stance[0]) + int(stance[1])
    mask = [float(stance[i // 6]) for i in range(12)]  # per force component
    D = np.zeros((10, nv))
    D[np.arange(10), idx.act_dof] = -np.tile(np.asarray(g.damping, dtype=float), 2)
    if sw >= 0 and g.swing_damping is not None:
        D[5 * sw + np.arange(5), idx.act_dof[5 * sw + np.arange(5)]] = -np.asarray(g.swing_damping, dtype=float)
    Vblk = MX(DM(D))
    Fblk = -ca.mtimes(JG.T, DM(np.diag(mask))) if n_st else MX(10, 12)
    H = MX(10, 3)
    # the small scalar algebra as SX sub-functions (one MX node each instead of dozens)
    x9 = ca.SX.sym("axes", 9)
    hinv = ca.Function("hip_inv_t", [x9], [inv_transpose3(ca, x9)])
    for s in (0, 1):
        if stance[s]:
            ax = ca.vertcat(*[xaxis[3 * int(j):3 * int(j) + 3] for j in consts["hip_jnt"][s]])
            E = np.zeros((10, 3))
            E[5 * s:5 * s + 3] = np.eye(3)
            H = H + ca.mtimes(DM(E), hinv(ax)) * (-1.0 / n_st)
    Sblk, Ablk = MX(10, 6), MX(10, 6)
    if sw >= 0:
        S = np.zeros((10, 5))
        S[5 * sw + np.arange(5), np.arange(5)] = 1.0
        S = DM(S)
        rows = list(range(6 * sw, 6 * sw + 6))
        Jss = ca.mtimes(JG[rows, :], S)  # (6, 5)
        Sblk = ca.mtimes(S, Jss.T)
        Vblk = Vblk - g.swing_kd * ca.mtimes(Sblk, Jr[rows, :])  # -k_d J_s^T J_s qdot (measured point velocities)
        if g.swing_ff:
            Gs = ca.mtimes(Ga, S)
            Mss = ca.mtimes(Gs.T, ca.mtimes(M, Gs))
            Xff = ca.solve(ca.mtimes(Jss.T, Jss) + 1e-4 * DM.eye(5), Jss.T, "ldl")
            Ablk = ca.mtimes(S, ca.mtimes(Mss, Xff))
    Mbig = ca.horzcat(Ga.T, Vblk, Fblk, H, Sblk, Ablk)
    # the force-distribution map (force_map's algebra, symbolic)
    c = scom[3 * idx.pelvis:3 * idx.pelvis + 3]
    rel = []
    for s in (0, 1):
        gid = idx.foot_geom[s]
        gp, gm = gpos[3 * gid:3 * gid + 3], gmat[9 * gid:9 * gid + 9]
        axis = consts["half_len"][s] * ca.vertcat(gm[2], gm[5], gm[8])
        rel += [gp + axis - c, gp - axis - c]  # heel, toe, relative to the CoM
    if n_st:
        x12 = ca.SX.sym("rel", 12)
        bfun = ca.Function("force_map", [x12], [force_map_expr(ca, [x12[3 * i:3 * i + 3] for i in range(4)], g.w_tangent,
                                                               g.reg_force, g.reg_moment, np.repeat(np.asarray(stance, float), 2))])
        B = bfun(ca.vertcat(*rel))
    else:
        B = MX(12, 6)
    return ca.Function(f"pbc_maps_{int(stance[0])}{int(stance[1])}_swing{sw + 1}", [JrT, JeqT, M, scom, gpos, gmat, xaxis],
                       [ca.densify(Mbig), ca.densify(B)])


#: flags of :func:`compile_functions`: no -ffast-math and no FMA contraction, so that every operation is
#: the one IEEE operation the casadi virtual machine performs (checked bit for bit, tests/sim/test_passivity.py)
COMPILE_FLAGS = ("-O2", "-ffp-contract=off")


def compile_functions(functions, flags: tuple = COMPILE_FLAGS, with_path: bool = False):
    """The casadi ``functions`` compiled to C in one shared library, loaded back as ``casadi.external``
    functions (same names, inputs and outputs), or None when no C compiler works or the cache is not
    writable (the caller keeps the virtual machine); ``with_path``: (functions, the library's path) or
    (None, None).  Cached by the hash of the generated source
    (:func:`stlc.ccache.cached_library`, as the STL-MPC's NLP).

    Why: the casadi VM interprets an MX graph node by node; compiled, the same operations in the same
    order (so the same bits: casadi emits the routines its VM calls, e.g. ``casadi_mtimes``,
    ``casadi_ldl``) run without the interpreter: the law of a tick ~14 -> ~4 us, a map refresh ~62 ->
    ~40 us on a 2 GHz Xeon.  A cold compile takes a few seconds (said on stderr), once per model and gains.
    """
    import os
    import tempfile

    import casadi as ca

    from ..ccache import CompileError, cached_library, say

    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator("pbc_law.c", {"with_header": False})
        for f in functions:
            cg.add(f)
        cg.generate(tmp + os.sep)
        try:
            so = cached_library(os.path.join(tmp, "pbc_law.c"), "pbc_law", flags, announce=(
                "compiling the passivity controller's law and maps to C (first run only, a few seconds)"))
        except CompileError as exc:
            say(f"compiling the passivity controller failed ({exc}); using the casadi virtual machine (the "
                "same numbers, slower)")
            return (None, None) if with_path else None
    try:
        fns = [ca.external(f.name(), so) for f in functions]
    except RuntimeError as exc:  # e.g. a damaged library in the cache: the virtual machine, said once
        say(f"loading the compiled passivity controller {so} failed ({exc}); using the casadi virtual machine")
        return (None, None) if with_path else None
    return (fns, so) if with_path else fns
