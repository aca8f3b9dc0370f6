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
    from stlc.sim.passivity import _inv_transpose3

    H = np.random.default_rng(1).normal(size=(3, 3))
    assert np.allclose(_inv_transpose3(H.tolist()), np.linalg.inv(H.T), atol=1e-12)
    assert _inv_transpose3([[1, 0, 0], [1, 0, 0], [0, 0, 1]]) is None
