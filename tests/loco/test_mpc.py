"""The STL-MPC: its plans re-checked by the numpy monitor, its model against the plant, its
fall-back chain, and closed-loop recovery against the ALIP baseline."""

import math
from dataclasses import replace

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import stlc  # noqa: E402
from stlc.loco.alip import AlipFootPlacement  # noqa: E402
from stlc.loco.lipm import flow, periodic_touchdown_state  # noqa: E402
from stlc.loco.mpc import MpcConfig, StlMpc  # noqa: E402
from stlc.loco.nlp import PARAMS, ParamLayout  # noqa: E402
from stlc.loco.reduced_sim import Push, ReducedState, evaluate_recovery, simulate  # noqa: E402

K = 50.0


@pytest.fixture(scope="module")
def mpc(gait, doc):
    # the SX virtual machine: no C compile in the fast tests (same NLP, slower evaluations). The
    # ellipse keep-out: the learned clearance's 75 network Hessians cost ~2 s per solve in the VM
    # (compiled, a fraction of a millisecond); the MLP is tested in test_collision_mpc.py
    return StlMpc(gait, MpcConfig(codegen=False, collision="ellipse", semantics=stlc.LogSumExp(K)), doc=doc)


def _nominal_state(gait, t_step=0.0):
    x0 = periodic_touchdown_state(gait, +1)
    x = flow(x0, [0.0, 0.0], gait.w, t_step)
    return ReducedState(p=x[0:2], v=x[2:4], s=x0[4:6], side=1, t_step=t_step, foot=np.array([0.0, 0.15]), t=t_step)


def test_plan_robustness_recomputed_by_the_numpy_monitor(mpc, doc, gait):
    mpc.reset()
    st = _nominal_state(gait, 0.1)
    plan = mpc.solve(st)
    assert plan is not None and plan.status in ("solved", "solved_backup")
    sig = mpc.plan_signals(plan, st)
    n = len(sig["com_x"])
    assert n == 3 * (mpc.cfg.knots + 1) + 1
    # the NLP's robustness is the compiled spec's: the numpy monitor agrees under the same semantics
    rho_lse = doc.robustness("phi_loco", sig, 1.0, semantics=stlc.LogSumExp(K))[0]
    assert plan.rho == pytest.approx(rho_lse, abs=1e-9)
    # ... and the plan satisfies the exact (Standard) spec, within LogSumExp's documented bound
    rho = doc.robustness("phi_loco", sig, 1.0)[0]
    assert rho >= 0
    assert abs(rho - plan.rho) <= math.log(4 * n) / K + 1e-9


def test_signed_lateral_reference_plans_the_nominal_touchdown_velocity(gait, doc):
    # lateral_ref "velocity": each keyframe's stance * v_y is pulled to (W/2) w tanh(w T/2), the
    # nominal gait's lateral velocity towards the new stance foot (0.264 m/s for this gait); from the
    # nominal state the plan's keyframes stay near it (within what the robustness term pulls away:
    # 0.23-0.25 m/s), the CoM moving towards each new stance foot
    mpc = StlMpc(gait, MpcConfig(codegen=False, collision="ellipse", lateral_ref="velocity"), doc=doc)
    st = _nominal_state(gait, 0.1)
    plan = mpc.solve(st)
    assert plan is not None and plan.status in ("solved", "solved_backup")
    sig = mpc.plan_signals(plan, st)
    kf = sig["keyframe"] > 0.5
    ref = 0.5 * gait.width * gait.w * math.tanh(gait.w * gait.T / 2)
    assert mpc._params(st)[PARAMS.slice("ref")][1] == pytest.approx(ref, rel=1e-12)
    np.testing.assert_allclose(sig["stance"][kf] * sig["com_vy"][kf], ref, atol=0.05)
    with pytest.raises(ValueError, match="lateral_ref"):
        StlMpc(gait, MpcConfig(codegen=False, collision="ellipse", lateral_ref="sign"), doc=doc)


def test_plan_respects_bounds_and_matches_the_plant(mpc, gait):
    mpc.reset()
    st = _nominal_state(gait, 0.05)
    plan = mpc.solve(st)
    T1 = plan.durations[0]
    assert gait.T_min - st.t_step - 1e-6 <= T1 <= gait.T_max - st.t_step + 1e-6
    assert np.all((plan.durations[1:] >= gait.T_min - 1e-6) & (plan.durations[1:] <= gait.T_max + 1e-6))
    assert np.all(np.abs(plan.inputs) <= gait.u_max + 1e-6)
    # integrate the first step's knots with the simulator's flow: the swing foot lands where planned
    x = st.x6
    for u in plan.inputs[0]:
        x = flow(x, u, gait.w, T1 / mpc.cfg.knots)
    np.testing.assert_allclose(st.foot + x[4:6], plan.footholds[0], atol=1e-9)
    np.testing.assert_allclose(st.foot + x[0:2], plan.com[mpc.cfg.knots], atol=1e-9)
    # alternating sides, and every foothold in the kinematic box
    side = st.side
    prev = st.foot
    for f in plan.footholds:
        d = f - prev
        q = -side * d[1]
        assert abs(d[0]) <= gait.step_max_x + 1e-6
        assert -gait.cross_max - 1e-6 <= q <= gait.width_max + 1e-6
        prev, side = f, -side


def test_failed_solves_are_counted_and_answered(gait, doc):
    bad = StlMpc(gait, MpcConfig(codegen=False, collision="ellipse", max_iter=1), doc=doc)
    st = _nominal_state(gait, 0.1)
    cmds = [bad(st) for _ in range(3)]
    for c in cmds:
        assert np.all(np.isfinite(c.u_knots)) and np.isfinite(c.t_remaining) and c.t_remaining > 0
        assert c.status in ("solved", "solved_backup", "relaxed", "relaxed_foot", "relaxed_margin", "fallback_shift", "fallback_alip")
    s = bad.stats
    assert s["ticks"] == 3
    assert sum(s[k] for k in ("solved", "solved_backup", "relaxed", "relaxed_foot", "relaxed_margin", "fallback_shift", "fallback_alip")) == 3
    assert s["fallback_alip"] >= 1 and len(s["solve_times"]) == 3


def test_relaxed_plan_keeps_the_footholds_on_the_treadmill(mpc, gait, doc):
    # right stance 0.2 m from the treadmill's left edge (y = 0.6), the CoM running left at 0.5 m/s:
    # no plan recovers the region within the horizon, so rho >= 0 is released
    x0 = periodic_touchdown_state(gait, -1)
    x = flow(x0, [0.0, 0.0], gait.w, 0.05)
    st = ReducedState(p=x[0:2], v=np.array([x[2], 0.5]), s=x0[4:6], side=-1, t_step=0.05,
                      foot=np.array([0.0, 0.2]), t=0.05)
    edge = doc.params["tm_y_hi"]

    def relaxed_plan(m):
        m.reset()
        plan = m.solve(st)
        assert plan is not None and plan.status == "relaxed" and plan.rho < 0
        sig = m.plan_signals(plan, st)
        kf = sig["keyframe"] > 0.5
        # phi_foot by the exact numpy monitor at every planned foothold
        return plan, np.asarray(doc.robustness("phi_foot", sig, 1.0))[kf]

    plan, kept = relaxed_plan(mpc)
    # released everything (the former "relaxed", with its robustness weight 1: with 10 this cold
    # start ends at IPOPT's 60 iterations): the plan steps 0.19 m off the treadmill
    loose = StlMpc(gait, replace(mpc.cfg, foot_spec_name="", relaxed_rho_w=1.0), doc=doc)
    plan_loose, released = relaxed_plan(loose)
    assert released.min() < -0.15 and plan_loose.footholds[:, 1].max() > edge + 0.15
    # the penalty (soft: 5.3 cm off here against the released plan's 0.19 m; 3 cm with the relaxed
    # robustness weight 1 of before session 18, and on the edge with relaxed_foot_w 1000, which the
    # tuning cells did not prefer: specs/loco/campaign.toml) holds the footholds within 6 cm of the
    # edge. (Its rho is not compared with the released plan's: since phi_keyframe has its lateral
    # atoms the released plan's is the higher one.)
    assert kept.min() > -0.06 and plan.footholds[:, 1].max() < edge + 0.06


def test_touchdown_commitment_never_postpones_an_imminent_touchdown(mpc, gait):
    """A forward push across the nominal touchdown (phase 0.75): without the commitment every tick
    re-planned a slightly later touchdown (by up to 25 ms in a probe); with it, once the planned
    touchdown is within commit_window, no solved plan lands later than the previous one."""
    mpc.reset()
    log = []
    simulate(mpc, gait, Push(210.0, 0.0, 0.75), steps_after_push=1,
             on_tick=lambda st, c: log.append((st.t, st.side, c.t_remaining, c.status)))
    checked = 0
    for (t0, s0, r0, _), (t1, s1, r1, status) in zip(log, log[1:]):
        left = r0 - (t1 - t0)
        if s0 == s1 and left <= mpc.cfg.commit_window and status.startswith("solved"):
            checked += 1
            # 2e-6: the 1 us gap that keeps T_1 from being a fixed variable (see _solve_nlp)
            assert r1 <= max(left, mpc.cfg.dt_min) + 2e-6
    assert checked >= 3


def _pushed_cop(p0, v0, w, a, h, tau=None):
    """Independent reference: RK45 on p'' = w^2 p + a (a only for t < tau), per axis."""
    from scipy.integrate import solve_ivp

    tau = h if tau is None else tau

    def rhs(t, y):
        acc = np.asarray(a) if t < tau else np.zeros(2)
        return np.concatenate([y[2:4], w * w * y[0:2] + acc])

    # integrate the two pieces separately so the discontinuity in a sits on a step boundary
    y = np.concatenate([p0, v0])
    for t0, t1 in ((0.0, min(tau, h)), (min(tau, h), h)):
        if t1 > t0:
            y = solve_ivp(rhs, (t0, t1), y, rtol=1e-12, atol=1e-12).y[:, -1]
    return y[0:2], y[2:4]


def test_disturbance_estimate_recovers_a_constant_push(mpc, gait):
    """The push estimate inverts the LIPM flow: a CoM pushed by a constant 150 N / 33.31 kg for one
    20 ms tick (integrated by RK45, not by the model's closed form) gives back that acceleration."""
    mpc.reset()
    st0 = _nominal_state(gait, 0.1)
    a = np.array([-150.0, 60.0]) / gait.mass
    p1, v1 = _pushed_cop(st0.p, st0.v, gait.w, a, 0.02)
    st1 = ReducedState(p=p1, v=v1, s=st0.s, side=1, t_step=0.12, foot=st0.foot, t=st0.t + 0.02)
    assert mpc._disturbance(st0) is None           # no previous observation
    est = mpc._disturbance(st1)
    assert est is not None and np.allclose(est, a, atol=1e-6)
    # unpushed: below the threshold
    x = flow(st1.x6, [0.0, 0.0], gait.w, 0.02)
    st2 = ReducedState(p=x[0:2], v=x[2:4], s=x[4:6], side=1, t_step=0.14, foot=st0.foot, t=st1.t + 0.02)
    assert mpc._disturbance(st2) is None
    assert mpc.cfg.disturbance_accel == pytest.approx(2.0)
    # inside the touchdown transient (disturbance_settle, used for Cassie) the same push is ignored
    from dataclasses import replace

    cfg = mpc.cfg
    try:
        mpc.cfg = replace(cfg, disturbance_settle=0.2)
        mpc._disturbance(st0)
        assert mpc._disturbance(st1) is None
    finally:
        mpc.cfg = cfg


def test_disturbance_estimate_across_a_touchdown(mpc, gait):
    """A push that goes on through a touchdown between two ticks: RK45 about the old stance foot up
    to the touchdown (7 ms after the first tick), the pivot moved to the new foot (world CoM and
    velocity continuous), RK45 about it for the 13 ms after. The estimate gives back the push, and
    two touchdowns between ticks (t_step longer than the interval) give no estimate."""
    mpc.reset()
    st0 = _nominal_state(gait, 0.33)
    a = np.array([-120.0, 200.0]) / gait.mass
    p_td, v_td = _pushed_cop(st0.p, st0.v, gait.w, a, 0.007)
    foot_new = st0.foot + np.array([0.31, -0.27])   # a crossed-over step, not the nominal one
    p1, v1 = _pushed_cop(st0.foot + p_td - foot_new, v_td, gait.w, a, 0.013)
    st1 = ReducedState(p=p1, v=v1, s=-st0.s, side=-1, t_step=0.013, foot=foot_new, t=st0.t + 0.02)
    assert mpc._disturbance(st0) is None
    est = mpc._disturbance(st1)
    assert est is not None and np.allclose(est, a, atol=1e-6)
    # the same observation read as if no touchdown had happened is wrong: the pivot matters
    mpc._disturbance(st0)
    same_side = ReducedState(p=p1 + foot_new - st0.foot, v=v1, s=st0.s, side=1, t_step=0.35, foot=st0.foot, t=st1.t)
    wrong = mpc._disturbance(same_side)
    assert wrong is not None and not np.allclose(wrong, a, atol=0.5)
    mpc._disturbance(st0)
    twice = ReducedState(p=p1, v=v1, s=-st0.s, side=-1, t_step=0.03, foot=foot_new, t=st0.t + 0.02)
    assert mpc._disturbance(twice) is None


def test_closed_loop_push_estimate_is_exact_through_the_touchdown(mpc, gait, doc, monkeypatch):
    """200 N towards 210 deg for 0.2 s from phase 0.75 of a left stance: the push (0.97-1.17 s)
    spans the touchdown (nominally at 1.06 s). The reduced plant is the model, so every tick whose
    interval since the previous tick lies inside the push window, the tick at the touchdown and the
    first of the new stance included, must estimate exactly F / m towards 210 deg. (Without
    ``push_min_t1``, which postpones the touchdown under this outward push until the push is over: the
    estimate through a touchdown is what is tested here.)"""
    seen = []
    estimate = mpc._disturbance
    monkeypatch.setattr(mpc, "cfg", replace(mpc.cfg, push_min_t1=0.0))

    def recorded(state):
        a = estimate(state)
        seen.append((state.t, state.t_step, state.side, a))
        return a

    monkeypatch.setattr(mpc, "_disturbance", recorded)
    res = simulate(mpc, gait, Push(200.0, 210.0, 0.75, 0.2))
    t0, t1 = res.push_window
    th = math.radians(210.0)
    push = 200.0 / gait.mass * np.array([math.cos(th), math.sin(th)])
    inside = [(prev, now) for prev, now in zip(seen[:-1], seen[1:]) if prev[0] >= t0 - 1e-9 and now[0] <= t1 + 1e-9]
    assert len(inside) >= 3
    assert any(prev[2] != now[2] for prev, now in inside), "no touchdown under the push"
    for prev, now in inside:
        assert now[3] is not None and np.allclose(now[3], push, atol=1e-6), (prev[:3], now)
    # before and after the push: nothing detected
    assert all(a is None for t, _, _, a in seen if t < t0 - 1e-9 or t > t1 + 0.03)


def test_pushed_plan_predicts_the_push_going_on(mpc, gait):
    """Under an observed push the NLP's model integrates the push for push_persist more seconds:
    the plan's CoM at the knots of its first step equals an RK45 integration with the push acting for
    push_persist and then released (the knots cut the push where it ends)."""
    mpc.reset()
    st0 = _nominal_state(gait, 0.1)
    mpc.solve(st0)
    a = np.array([-300.0, 0.0]) / gait.mass
    p1, v1 = _pushed_cop(st0.p, st0.v, gait.w, a, 0.02)
    st1 = ReducedState(p=p1, v=v1, s=st0.s, side=1, t_step=0.12, foot=st0.foot, t=st0.t + 0.02)
    plan = mpc.solve(st1)
    assert plan is not None and mpc.stats["disturbed"] == 1
    par = PARAMS.unpack(plan.params)
    assert np.allclose(par["push_a"], a, atol=1e-6) and par["push_tau"] == mpc.cfg.push_persist
    N, T1 = mpc.cfg.knots, plan.durations[0]
    for k in range(1, N + 1):
        p, _ = _pushed_cop(st1.p, st1.v, gait.w, a, k * T1 / N, tau=mpc.cfg.push_persist)
        assert np.allclose(plan.com[k], st1.foot + p, atol=1e-7), k
    # the unpushed model would have predicted something else (the test can tell the two apart)
    p_free, _ = _pushed_cop(st1.p, st1.v, gait.w, np.zeros(2), T1)
    assert np.linalg.norm(plan.com[N] - (st1.foot + p_free)) > 1e-3


def test_nan_evaluation_warnings_are_counted_not_printed(capsys):
    from stlc.loco.nlp import CountEvalWarnings

    x = ca.SX.sym("x")
    f = ca.if_else(x > 0.5, float("nan"), (x - 2) ** 2)
    solver = ca.nlpsol("nan_probe", "ipopt", {"x": x, "f": f},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 5})
    stats = {}
    with CountEvalWarnings(stats):
        solver(x0=0, lbx=-1, ubx=3)
        import sys
        sys.stderr.write("an unrelated line\n")
    err = capsys.readouterr().err
    assert stats["nan_evals"] > 0
    assert "NaN detected" not in err and "an unrelated line" in err


def test_fatrop_keeps_its_options_after_a_pinned_touchdown(gait, doc):
    """Late in a stance T_1's bounds meet at dt_min. Passed as a fixed variable (lbx == ubx) that
    made FATROP drop its options for every later solve (max_iter back to 1000, mu_init to 0.1, tol to
    its own): seen as 1000-iteration, 250 ms ticks in bench/mpc.py. With max_iter = 3 every FATROP
    solve must stop by its 4th iteration count, before and after such a solve."""
    capped = StlMpc(gait, MpcConfig(codegen=False, collision="ellipse", max_iter=3), doc=doc)
    fatrop = capped.solvers["fatrop"]
    pinned = gait.T_max - 0.5 * capped.cfg.dt_min
    lbx, ubx = capped._bounds(pinned)
    assert lbx[0] == ubx[0] == capped.cfg.dt_min
    for t_step in (0.1, pinned, 0.1, 0.2):
        capped.reset()
        capped.solve(_nominal_state(gait, t_step))
        assert fatrop.stats()["iter_count"] <= 4, t_step


def test_closed_loop_nominal_walk(mpc, gait, verdict_doc):
    r = simulate(mpc, gait, None, steps_after_push=4)
    v = evaluate_recovery(r, verdict_doc)
    assert not r.fallen and v.success
    s = mpc.stats
    assert s["ticks"] > 50 and s["fallback_alip"] == 0
    assert (s["solved"] + s["solved_backup"] + s["relaxed"]) / s["ticks"] >= 0.98


def test_stl_mpc_recovers_an_inward_push_that_alip_does_not(mpc, gait, verdict_doc):
    # judged with leg contact by the learned clearance, which the ellipse stand-in does not know: its
    # crossed steps at 120, 140 and 150 N touch (clearance -0.005 / -0.04 / -0.055 m; before session
    # 18's recovery window and relaxed weight 140 N kept 0.07 m), at 130 N they keep 0.069 m; ALIP
    # fails from 130 N
    push = Push(130.0, 90.0, 0.25)
    alip = evaluate_recovery(simulate(AlipFootPlacement(gait), gait, push), verdict_doc)
    ours = evaluate_recovery(simulate(mpc, gait, push), verdict_doc)
    assert not alip.success
    assert ours.success, ours.reason
    assert ours.rho_legs > 0.02


@pytest.mark.slow
@pytest.mark.parametrize("direction,phase", [(0, 0.25), (90, 0.25), (180, 0.25), (270, 0.25),
                                             # the push overlaps the nominal touchdown (the sweep's
                                             # closest cell: 30 deg; 90 deg: inward, then outward)
                                             (0, 0.75), (30, 0.75), (90, 0.75), (180, 0.75), (210, 0.75)])
def test_stl_mpc_withstands_at_least_the_alip_push(direction, phase, gait):
    """The default STL-MPC (the ellipse) against ALIP, both judged by recovery.stl (leg contact by the
    learned clearance included). Where the ellipse's stronger recoveries are crossings through the
    other leg (LEG_CONTACT_CELLS, session 7: 90 deg 175 vs ALIP 212.5 N, first failure -0.052 m;
    210 deg 262.5 vs 375 N, -0.112 m; by the feet-only judge they were >= ALIP's) it stays below ALIP,
    failing by leg contact; the MPC with the learned constraint is not: at 210 deg it survives f_max
    (at 90 deg, 250 N >= 212.5 N by the same bisection, 76 s: not run here)."""
    from stlc.loco.sweep import SweepConfig, max_recoverable_force

    cfg = SweepConfig(directions=(direction,), phases=(phase,), iterations=5, f_max=400.0, workers=1,
                      collision="ellipse")
    ours = max_recoverable_force("stl-mpc", direction, phase, cfg, gait)
    base = max_recoverable_force("alip", direction, phase, cfg, gait)
    step = cfg.f_max / 2 ** cfg.iterations
    if (direction, phase) in LEG_CONTACT_CELLS and ours.max_force < base.max_force - step:
        assert ours.reason_above.startswith("leg contact (learned clearance)"), ours.reason_above
        if (direction, phase) == (210, 0.75):
            mlp = max_recoverable_force("stl-mpc", direction, phase, replace(cfg, collision="mlp"), gait)
            assert mlp.max_force >= base.max_force - step, mlp
        return
    assert ours.max_force >= base.max_force - step
    if (direction, phase) == (90, 0.25):
        # inward lateral: clearly larger with the learned constraint (session 15: 200 against ALIP's
        # 125 N). The ellipse's own margin went with phi_keyframe's lateral atoms: 112.5 N, and its
        # crossed step above that is a leg contact by the learned clearance
        mlp = max_recoverable_force("stl-mpc", direction, phase, replace(cfg, collision="mlp"), gait)
        assert mlp.max_force >= 1.2 * base.max_force, mlp


#: cells where the ellipse's crossings beyond ALIP's limit are leg contacts by the learned clearance
LEG_CONTACT_CELLS = {(90, 0.75), (210, 0.75)}
# (330, 0.75) was a cell of the test above until the steps of a push were counted from its start
# (session 17, stlc.loco.limits.recovery_keyframes): there the MPC's touchdown under the push and the
# next one both miss the region and the third is in (150 N: phi_step -0.04, -0.08, +0.22), while
# ALIP's second is in (-0.05, +0.15); limits 125 / 137.5 N (ellipse / learned clearance) against
# ALIP's 225 N by this test's bisection. The MPC's spec asks for a keyframe in the region somewhere in
# its horizon, not within two steps: a loss, reported in docs/results/campaign.md.


# The crossed-leg step: tests/loco/test_collision_mpc.py (300 N at 60 deg, phase 0.25: recovered with a
# crossed step and clear legs by the learned clearance, not by ALIP; the ellipse's crossed step at
# 300 N, 90 deg, phase 0.5 -- this file's test before the verdict counted leg contact -- is a leg
# contact by the learned clearance, -0.077 m).


@pytest.mark.slow
def test_late_backward_push_recovered_with_the_push_predicted(gait, doc, verdict_doc):
    """150 N x 0.1 s backwards at phase 0.75 of a left stance: the push is detected and predicted, and
    the walk recovers within the push's two steps (its touchdown under the push, read at the push's
    end, phi_step -0.12; the next one +0.10). ALIP misses both (-0.05, -0.04), and so does the same
    MPC with push handling off (disturbance_accel = 0: -0.22, -0.76). At 440 N, this test's push while
    the steps were counted from the push's end, the MPC and its blind twin need three steps and ALIP
    four."""
    push = Push(150.0, 180.0, 0.75)
    mpc = StlMpc(gait, MpcConfig(), doc=doc)
    res = simulate(mpc, gait, push)
    assert evaluate_recovery(res, verdict_doc).success
    assert mpc.stats["disturbed"] >= 3
    assert not evaluate_recovery(simulate(AlipFootPlacement(gait), gait, push), verdict_doc).success
    blind = StlMpc(gait, MpcConfig(disturbance_accel=0.0), doc=doc)
    res_blind = simulate(blind, gait, push)
    assert blind.stats["disturbed"] == 0
    assert not evaluate_recovery(res_blind, verdict_doc).success


def test_after_a_push_only_the_keyframes_of_its_first_steps_are_due(mpc, gait):
    """The keyframe flag of the plan's signals follows the parameter ``due`` (the first ``due`` of
    the horizon's three touchdowns are keyframes, the rest not), and with ``recovery_steps = 2``
    the controller makes them the push's first two: 2 keyframes due right after the push is
    observed, 1 after its first touchdown, all 3 again after its second (sides set by hand)."""
    mpc.reset()
    st = _nominal_state(gait, 0.1)
    plan = mpc.solve(st)
    assert plan is not None
    kf = list(mpc.problem.kf_index)
    assert len(kf) == 3
    for due in (0, 1, 2, 3):
        M = np.asarray(mpc._signals_fn(plan.z, mpc._params(st, due=due)))
        flags = M[:, mpc.signal_names.index("keyframe")]
        np.testing.assert_array_equal(flags[kf], [1.0] * due + [0.0] * (3 - due))
        assert flags.sum() == due
    cfg = mpc.cfg
    assert cfg.recovery_steps == 2   # the push protocol's (specs/loco/campaign.toml)
    try:
        # recovery_steps = 0: every keyframe due whatever the pushes
        mpc.cfg = replace(cfg, recovery_steps=0)
        assert mpc._due(st, pushed=True) == 3
        mpc.cfg = cfg
        mpc.reset()
        walk = [(+1, False, 3), (+1, True, 2), (+1, False, 2), (-1, True, 1), (-1, False, 1), (+1, False, 3),
                (+1, True, 2), (-1, False, 1), (+1, True, 2)]   # (side, push observed, keyframes due)
        assert [mpc._due(replace(st, side=side), pushed) for side, pushed, _ in walk] == [d for *_, d in walk]
    finally:
        mpc.cfg = cfg
        mpc.reset()


def test_parameter_layout_covers_the_vector_and_round_trips(mpc):
    """The MPC's parameter vector has one named layout: its blocks tile [0, size) without overlap,
    pack/unpack round-trip, and it is the vector the NLP was built with."""
    covered = np.zeros(PARAMS.size, dtype=int)
    for name, k in PARAMS.blocks:
        sl = PARAMS.slice(name)
        assert sl.stop - sl.start == k
        covered[sl] += 1
    assert np.all(covered == 1)
    assert mpc.nlp["p"].numel() == PARAMS.size
    rng = np.random.default_rng(1)
    values = {name: (float(rng.normal()) if k == 1 else rng.normal(size=k)) for name, k in PARAMS.blocks}
    P = PARAMS.pack(**values)
    back = PARAMS.unpack(P)
    for name, k in PARAMS.blocks:
        np.testing.assert_array_equal(np.ravel(back[name]), np.ravel(values[name]))
    # what the controller packs for a state reads back as that state
    st = _nominal_state(mpc.gait, 0.1)
    par = PARAMS.unpack(mpc._params(st))
    np.testing.assert_array_equal(par["x0"], st.x6)
    assert par["t_step"] == st.t_step and par["side"] == st.side and np.all(par["push_a"] == 0) and par["push_tau"] == 0
    assert par["foot_w"] == 0   # the foothold penalty is the relaxed attempt's alone
    with pytest.raises(ValueError):
        PARAMS.pack(**{**values, "foot": np.zeros(3)})
    with pytest.raises(ValueError):
        ParamLayout(("a", 2), ("a", 1))


@pytest.mark.parametrize("direction, bound", [(270.0, True), (180.0, True), (90.0, False)])
def test_no_touchdown_in_push_min_t1_under_a_push_that_is_not_inward(mpc, gait, monkeypatch, direction, bound):
    """In a left stance a 250 N push is observed (two ticks, the reduced plant's exact flow). Outward
    (270 deg) or backward, the plan's current step then lasts at least push_min_t1 more; inward (90 deg,
    towards the stance foot) the bound is not applied, and the plan is the one without it."""
    def plan(min_t1):
        monkeypatch.setattr(mpc, "cfg", replace(mpc.cfg, push_min_t1=min_t1))
        mpc.reset()
        st0 = _nominal_state(gait, 0.2)
        mpc.solve(st0)
        th = math.radians(direction)
        a = 250.0 / gait.mass * np.array([math.cos(th), math.sin(th)])
        p1, v1 = _pushed_cop(st0.p, st0.v, gait.w, a, 0.02)
        st1 = ReducedState(p=p1, v=v1, s=st0.s, side=1, t_step=0.22, foot=st0.foot, t=st0.t + 0.02)
        out = mpc.solve(st1)
        assert out is not None and mpc.stats["disturbed"] == 1
        return float(out.durations[0])

    # 0.2 s, longer than the plan's own remaining step (0.13-0.18 s here), so that the bound binds
    free, bounded = plan(0.0), plan(0.2)
    if bound:
        assert free < 0.2 - 1e-3 and bounded >= 0.2 - 1e-6   # it binds, and it holds
    else:
        assert bounded == pytest.approx(free, abs=1e-9)
