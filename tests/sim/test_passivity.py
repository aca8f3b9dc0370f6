"""The 2 kHz passivity-based whole-body controller (stlc.sim.passivity).

The force-distribution tests need only numpy; the closed-loop ones use the Cassie model through the
``model`` fixture of tests/sim/conftest.py (skipped with the reason when it cannot be loaded).
"""
import math

import numpy as np
import pytest

MASS = 33.31
G0 = 9.81


# ---------------------------------------------------------------- force distribution (no model needed)
def _line_foot(cx=0.0, cy=0.0, half=0.08):
    return np.array([[cx - half, cy, 0.0], [cx + half, cy, 0.0]])


def test_vertical_wrench_at_the_foot_center_gives_pure_normal_forces():
    """A pure vertical wrench m g with the CoM above the foot centre: f_z = m g in total (m g / 2
    per end point, by symmetry), no tangential force, no moment."""
    from stlc.sim.passivity import distribute_wrench

    pts = _line_foot()
    com = np.array([0.0, 0.0, 0.8])
    f = distribute_wrench(pts, com, [0, 0, MASS * G0, 0, 0, 0], mu=0.6, f_min=10.0)
    assert f.shape == (2, 3)
    assert f[:, 2].sum() == pytest.approx(MASS * G0, rel=1e-3)  # regulariser Lambda = 1e-3: 0.05 %
    assert f[:, 2] == pytest.approx([MASS * G0 / 2] * 2, rel=1e-3)
    assert np.abs(f[:, :2]).max() < 1e-9


def test_double_support_pitch_moment_shifts_load_to_the_toes():
    """Two parallel feet; a moment about y (nose down: positive M_y) needs more toe (+x) load."""
    from stlc.sim.passivity import distribute_wrench

    pts = np.vstack([_line_foot(cy=0.135), _line_foot(cy=-0.135)])
    com = np.array([0.0, 0.0, 0.8])
    f = distribute_wrench(pts, com, [0, 0, MASS * G0, 0, 5.0, 0], mu=0.6, f_min=10.0)
    # (p - c) x f about y: (p_z - c_z) f_x - (p_x - c_x) f_z; with f_x ~ 0, heel (x < 0) load gives +M_y
    heel = f[[0, 2], 2].sum()
    toe = f[[1, 3], 2].sum()
    assert heel > toe
    r = pts - com
    moment = np.cross(r, f).sum(axis=0)
    assert moment[1] == pytest.approx(5.0, abs=0.05)
    assert f[:, 2].sum() == pytest.approx(MASS * G0, rel=1e-3)


def test_wrench_outside_the_friction_cone_is_clamped_onto_it():
    """A horizontal force of 0.9 m g with mu = 0.6, acting at the foot centre (so its moment about
    the CoM, (p0 - c) x f, is part of the wrench and the unclamped split is even): every point ends
    on the cone |f_t| = mu f_z, the tangential direction kept, the normal forces untouched."""
    from stlc.sim.passivity import distribute_wrench

    pts = _line_foot()
    com = np.array([0.0, 0.0, 0.8])
    force = np.array([0.9 * MASS * G0 * math.cos(0.5), 0.9 * MASS * G0 * math.sin(0.5), MASS * G0])
    w = np.concatenate([force, np.cross(pts.mean(axis=0) - com, force)])
    f = distribute_wrench(pts, com, w, mu=0.6, f_min=10.0)
    # the regulariser shortens the 290 N tangential force by ~0.2 %; its moment over the 0.8 m lever
    # shifts a few newtons between heel and toe (0.5 N m / 0.08 m): the split is even to ~2 %
    assert f[:, 2] == pytest.approx([MASS * G0 / 2] * 2, rel=0.03)
    ft = np.hypot(f[:, 0], f[:, 1])
    assert ft == pytest.approx(0.6 * f[:, 2], rel=1e-9)
    assert np.arctan2(f[:, 1], f[:, 0]) == pytest.approx([0.5, 0.5], abs=2e-3)  # radial clamp; LS ~7e-4


def test_pulling_wrench_is_clamped_to_the_minimum_normal_force():
    from stlc.sim.passivity import distribute_wrench

    f = distribute_wrench(_line_foot(), np.array([0, 0, 0.8]), [0, 0, -100.0, 0, 0, 0], mu=0.6, f_min=10.0)
    assert f[:, 2] == pytest.approx([10.0, 10.0])
    f = distribute_wrench(_line_foot(), np.array([0, 0, 0.8]), [0, 0, 1000.0, 0, 0, 0], f_max=[100.0, 100.0])
    assert f[:, 2] == pytest.approx([100.0, 100.0])


# ---------------------------------------------------------------- closed loop on Cassie
STAND_T = 3.0
H = 0.80  # run.py's default commanded CoM height (SimConfig.com_height)
# Bound on |CoM height error| once the 1 s transient is over.  Derivation: the height loop is
# m (k_p e + k_d edot + k_i int e) with k_p = 120 1/s^2, k_d = 22 1/s (zeta = 1.0, w_n = 11 rad/s), so
# the initial 0.077 m sag of the home keyframe (unloaded springs) has decayed to 0.077 e^{-11} (1 + 11)
# ~ 2e-5 m by t = 1 s; what remains is the static error of the model mismatch (rigid springs in G),
# dF / (m k_p) = dF / 4000 N/m before the integral removes it.  1 cm therefore tolerates an unmodelled
# vertical force of 40 N (12 % of the weight) even with the integral switched off.
STAND_BOUND = 0.01


@pytest.fixture(scope="module")
def standing_run(model):
    import mujoco

    from stlc.sim.passivity import PassivityController
    from stlc.sim.wbc import WbcCommand, foot_points

    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)  # as run.simulate does
    mujoco.mj_forward(model, d)
    ctrl = PassivityController(model, qp_every=4)  # the closed loop's QP argument is accepted
    idx = ctrl.idx
    fl = foot_points(model, d, idx, 0).mean(axis=0)
    fr = foot_points(model, d, idx, 1).mean(axis=0)
    mid = 0.5 * (fl + fr)
    cmd = WbcCommand()
    cmd.contact = (True, True)
    cmd.com_pos = np.array([mid[0], mid[1], H])
    n = int(round(STAND_T / model.opt.timestep))
    ts, ez, taus, ctrls = np.empty(n), np.empty(n), np.empty((n, model.nu)), np.empty((n, model.nu))
    for k in range(n):
        mujoco.mj_step1(model, d)
        if ctrl.will_solve():  # as run.py: rebuild the command only when asked (it is constant here)
            cmd.com_pos = np.array([mid[0], mid[1], H])
        tau = ctrl.control(d, cmd)
        mujoco.mj_step2(model, d)
        ts[k], ez[k] = d.time, d.subtree_com[idx.pelvis][2] - H
        taus[k], ctrls[k] = tau, d.ctrl
    return {"t": ts, "ez": ez, "tau": taus, "ctrl": ctrls, "ctrl_obj": ctrl, "pelvis_z": d.qpos[2], "model": model,
            "data": d, "cmd": cmd}


@pytest.mark.menagerie
def test_standing_holds_the_commanded_com_height(standing_run):
    r = standing_run
    assert r["pelvis_z"] > 0.8  # still standing
    after = r["t"] >= 1.0
    assert np.abs(r["ez"][after]).max() < STAND_BOUND
    assert np.sqrt(np.mean(r["ez"][r["t"] >= 1.5] ** 2)) < 0.5 * STAND_BOUND
    assert r["ctrl_obj"].n_fail == 0


@pytest.mark.menagerie
def test_standing_torques_are_finite_and_within_the_limits(standing_run):
    r = standing_run
    m = r["model"]
    tau_max = m.actuator_gear[:, 0] * m.actuator_ctrlrange[:, 1]
    assert np.isfinite(r["tau"]).all() and np.isfinite(r["ctrl"]).all()
    assert (np.abs(r["tau"]) <= tau_max + 1e-9).all()
    assert (r["ctrl"] >= m.actuator_ctrlrange[:, 0] - 1e-12).all()
    assert (r["ctrl"] <= m.actuator_ctrlrange[:, 1] + 1e-12).all()


@pytest.mark.menagerie
def test_non_finite_state_falls_back_to_a_finite_damping_command(standing_run):
    import mujoco

    r = standing_run
    m, ctrl = r["model"], r["ctrl_obj"]
    d = mujoco.MjData(m)
    d.qpos[:] = r["data"].qpos
    d.qvel[:] = r["data"].qvel
    mujoco.mj_forward(m, d)
    d.qvel[3] = np.nan  # a pelvis angular velocity gone bad
    n0 = ctrl.n_fail
    tau = ctrl.control(d, r["cmd"])
    assert np.isfinite(tau).all() and np.isfinite(d.ctrl).all()
    assert ctrl.n_fail == n0 + 1


@pytest.mark.menagerie
def test_drop_in_interface(model):
    """What stlc.sim.run.simulate uses on its controller."""
    from stlc.sim.passivity import PassivityController
    from stlc.sim.wbc import WbcGains

    c = PassivityController(model, gains=WbcGains(), qp_every=4)  # QP gains are ignored, not an error
    assert c.idx.nv == model.nv and c.n_fail == 0
    assert c.will_solve()  # tick 0 wants a command
    c.reset_integrators()
    c.solve_times = []
    assert c.last_vcom.shape == (3,)


# ---------------------------------------------------------------- the closed loop with the passivity controller
def _walk(model, **kw):
    from stlc.sim.run import SimConfig, simulate

    cfg = dict(planner="alip", speed=0.3, duration=10.0, wbc="passivity", check_spec=False)
    cfg.update(kw)
    return simulate(SimConfig(**cfg), model=model)


@pytest.mark.menagerie
@pytest.mark.slow
def test_passivity_walks_10_s(model):
    """10 s at 0.3 m/s (ALIP, the 33 ms planner budget as latency): no fall, no fallback command, no
    leg contact; CoM height within 5 mm rms and footholds within 3 cm of the plan on average
    (measured: 1.6 mm, 9 mm)."""
    r = _walk(model, planner_latency=0.033, record_timing=True)
    assert not r.fell, r.fall_reason
    assert r.qp_failures == 0 and r.leg_contacts == 0
    assert len(r.steps) >= 25
    assert r.tracking["com_height_rms_m"] < 0.005
    assert r.tracking["touchdown_error_mean_m"] < 0.03
    assert abs(r.tracking["walk_speed_mps"] - 0.3) < 0.05
    assert r.planner_overruns == 0  # the ALIP planner takes ~0.1 ms of its 33 ms
    # every tick ran the law: one control call (one timing) per physics step
    assert len(r.timing["qp_s"]) == int(round(r.sim_time / model.opt.timestep))


@pytest.mark.menagerie
@pytest.mark.slow
def test_passivity_recovers_a_push(model):
    """10 N s outward (-90 deg at phase 0.25 of a left stance) at 0.3 m/s: recovered (as with the QP)."""
    from stlc.loco.push import Push

    r = _walk(model, duration=6.0, push=Push(100.0, -90.0, 0.25, 0.1, after=2.0))
    assert r.push_time is not None and not r.fell and r.leg_contacts == 0


@pytest.mark.menagerie
@pytest.mark.slow
def test_passivity_huge_push_is_a_detected_fall(model):
    """80 N s sideways cannot be recovered: the run ends with a fall, never with a NaN command."""
    from stlc.loco.push import Push

    r = _walk(model, duration=6.0, push=Push(400.0, -90.0, 0.25, 0.2, after=2.0))
    assert r.push_time is not None and r.fell and r.fall_time is not None and r.fall_reason
    assert r.qp_failures == 0
    assert np.isfinite(r.trace["com_x"]).all()


@pytest.mark.menagerie
def test_planner_latency_is_honoured_on_the_plan_queue(model):
    """A plan made at t with planner_latency = 33 ms is not in effect before t + 33 ms and is at
    t + 33 ms (a stub planner; the loop's own replan / _apply_pending)."""
    from stlc.loco.planning import Plan
    from stlc.sim.config import SimConfig
    from stlc.sim.loop import ClosedLoop

    class Stub:
        rate_hz = 30.0

        def plan(self, state, t):
            return Plan(footholds=np.array([[t, 0.0]]), step_durations=np.array([0.35]), com_height=0.8,
                        com_vel=np.zeros(2), stance_side=1, t_plan=t)

    loop = ClosedLoop(SimConfig(planner_latency=0.033), planner=Stub(), model=model)
    loop.replan(1.0)  # the first plan of a walk: nothing to hold meanwhile, in effect at once
    first = loop.plan
    assert first.t_plan == 1.0 and not loop.pending
    loop.replan(2.0)
    assert len(loop.pending) == 1 and loop.pending[0][0] == pytest.approx(2.033)
    for t in (2.0, 2.01, 2.0325):
        loop._apply_pending(t)
        assert loop.plan is first
    loop._apply_pending(2.033)
    assert loop.plan is not first and loop.plan.t_plan == 2.0 and not loop.pending
    # a solve slower than the 1/30 s budget is counted
    n0 = loop.plan_overruns
    loop.plan_budget = -1.0
    loop.replan(3.0)
    assert loop.plan_overruns == n0 + 1


def test_inverse_transpose_3x3():
    """The closed-form (H^T)^-1 of the stance-hip term (casadi, as the controller evaluates it) against
    numpy's inverse; a singular H gives zeros (the pelvis term is dropped), never a NaN."""
    import casadi as ca

    from stlc.sim.passivity_law import inv_transpose3

    x = ca.SX.sym("x", 9)
    f = ca.Function("f", [x], [inv_transpose3(ca, x)])
    H = np.random.default_rng(1).normal(size=(3, 3))
    assert np.allclose(np.asarray(f(H.reshape(-1))), np.linalg.inv(H.T), atol=1e-12)
    assert np.array_equal(np.asarray(f([1, 0, 0, 1, 0, 0, 0, 0, 1])), np.zeros((3, 3)))


@pytest.mark.menagerie
def test_compiled_tick_equals_the_docstring_equations_in_numpy(standing_run):
    """One tick of the compiled law (stlc.sim.passivity_law: casadi, read in place from MjData) against
    a second implementation of the module docstring's steps 1-3 in numpy (its own loop projection by
    least squares, point Jacobians at cassie.foot_points, force map by np.linalg.solve, the numpy
    rotation-vector error, np.linalg.inv for the hip term), on a single-support command (left stance,
    right swing 1 cm ahead of the foot) from the standing state."""
    import mujoco

    from stlc.sim.cassie import foot_points, orientation_error
    from stlc.sim.passivity import PassivityController
    from stlc.sim.wbc import WbcCommand

    r = standing_run
    m = r["model"]
    d = mujoco.MjData(m)
    d.qpos[:], d.qvel[:] = r["data"].qpos, r["data"].qvel
    d.qvel[3:6] += [0.05, -0.03, 0.02]  # a pelvis rate, so that the damping terms are not zero
    mujoco.mj_forward(m, d)
    c = PassivityController(m, qp_every=4)
    idx, g, nv = c.idx, c.g, m.nv
    sw_pts = foot_points(m, d, idx, 1)
    cmd = WbcCommand(contact=(True, False), swing_side=1, com_xy_feedback=False, yaw=0.05,
                     com_pos=d.subtree_com[idx.pelvis] + [0.0, 0.0, 0.01], com_vel=np.array([0.1, 0.0, 0.02]),
                     com_acc=np.array([0.3, -0.2, 0.0]), swing_pos=sw_pts + [0.01, 0.0, 0.005],
                     swing_vel=np.full((2, 3), 0.1), swing_acc=np.full((2, 3), 0.5))
    tau = c.control(d, cmd).copy()

    # ---- the second implementation
    mass, dt = idx.mass, m.opt.timestep
    J = d.efc_J[:12 * nv].reshape(12, nv)
    dep = c._dep_used
    Ga = np.zeros((nv, 10))
    Ga[idx.act_dof, np.arange(10)] = 1.0
    Ga[dep] = -np.linalg.lstsq(J[:, dep], J[:, idx.act_dof], rcond=None)[0]
    pts = np.vstack([foot_points(m, d, idx, 0), sw_pts])
    Jr = np.zeros((12, nv))
    for i in range(4):
        jp = np.zeros((3, nv))
        mujoco.mj_jac(m, d, jp, None, pts[i], idx.foot_body[i // 2])
        Jr[3 * i:3 * i + 3] = jp
    JG = Jr @ Ga
    com, vcom = d.subtree_com[idx.pelvis], d.subtree_linvel[idx.pelvis]
    ez = cmd.com_pos[2] - com[2]
    fz = mass * (cmd.com_acc[2] + g.com_kp[2] * ez + g.com_kd[2] * (cmd.com_vel[2] - vcom[2]) + g.com_ki_z * ez * dt + 9.81)
    om = d.xmat[idx.pelvis].reshape(3, 3) @ d.qvel[3:6]
    e = orientation_error(d.xquat[idx.pelvis], cmd.yaw)
    tau_d = c._Ic * (np.array(g.ori_kp) * e - np.array(g.ori_kd) * om + g.ori_ki * e * dt)
    w = np.r_[mass * cmd.com_acc[0], mass * cmd.com_acc[1], fz, tau_d]
    P = pts[:2] - com  # the left foot's heel and toe
    A = np.vstack([np.hstack([np.eye(3)] * 2), np.hstack([np.cross(np.eye(3), p) for p in P])])  # rows e_i x p: [p]x
    Wi = np.diag([1 / g.w_tangent, 1 / g.w_tangent, 1.0] * 2)
    f = (Wi @ A.T @ np.linalg.solve(A @ Wi @ A.T + np.diag([g.reg_force] * 3 + [g.reg_moment] * 3), w)).reshape(2, 3)
    f[:, 2] = np.maximum(f[:, 2], g.f_min)
    ft = np.hypot(f[:, 0], f[:, 1])
    f[:, :2] *= np.minimum(1.0, g.mu * f[:, 2] / ft)[:, None]
    Mp = np.array(g.hip_ori_kp) * e - np.array(g.hip_ori_kd) * om
    H = d.xaxis[c._hip_jnt[0]]  # rows: the left hip's roll, yaw, pitch axes
    tau_ref = Ga.T @ (d.qfrc_bias - d.qfrc_passive) - c.damping * d.qvel[idx.act_dof] - JG[:6].T @ f.reshape(-1)
    tau_ref[0:3] -= np.linalg.inv(H.T) @ Mp
    Jss = JG[6:12, 5:10]
    F = g.swing_kp * (cmd.swing_pos - sw_pts).reshape(-1) + g.swing_kd * cmd.swing_vel.reshape(-1)
    Mfull = np.zeros((nv, nv))
    mujoco.mj_fullM(m, d, Mfull)
    Gs = Ga[:, 5:10]
    ff = Gs.T @ Mfull @ Gs @ np.linalg.solve(Jss.T @ Jss + 1e-4 * np.eye(5), Jss.T) @ cmd.swing_acc.reshape(-1)
    tau_ref[5:10] += Jss.T @ (F - g.swing_kd * (Jr[6:12] @ d.qvel)) + ff
    tau_ref = np.clip(tau_ref, -c._tau_max, c._tau_max)
    assert c.n_fail == 0
    assert np.abs(tau - tau_ref).max() < 1e-6 * max(1.0, np.abs(tau_ref).max())
    assert np.allclose(d.ctrl, tau_ref / idx.gear, atol=1e-8)
    assert np.allclose(c.last_forces[:6], f.reshape(-1), rtol=1e-7, atol=1e-7) and not c.last_forces[6:].any()


def test_compiled_law_and_maps_equal_the_virtual_machine_bit_for_bit(model):
    """compiled=True (the default) runs the law and the walk's three contact-mode maps as C
    (stlc.sim.passivity_law.compile_functions): the same operations as casadi's virtual machine, so the
    same bits, on random inputs; and every controller on one model shares the built functions."""
    from stlc.sim.passivity import PassivityController

    c, v = PassivityController(model), PassivityController(model, compiled=False)
    if not c._fns["law"].is_a("External"):
        pytest.skip("no working C compiler: the controller runs the virtual machine")
    assert PassivityController(model)._fns is c._fns  # built (and compiled) once per model and gains
    assert set(c._fns) == set(v._fns) == {"law", ((True, True), -1), ((True, False), 1), ((False, True), 0)}
    rng = np.random.default_rng(0)
    for key, fv in v._fns.items():
        fc = c._fns[key]
        for _ in range(20):
            args = [rng.standard_normal(fv.sparsity_in(i).shape) for i in range(fv.n_in())]
            for a, b in zip(fc.call(args), fv.call(args)):
                assert np.array_equal(np.asarray(a), np.asarray(b), equal_nan=True), key
