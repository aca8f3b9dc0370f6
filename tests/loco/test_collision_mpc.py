"""The STL-MPC's leg self-collision constraint (issue 13): the learned clearance of stlc.collision
along the swing (``MpcConfig.collision = "mlp"``, the default; solved by IPOPT, or with
``mlp_solver="sqp"`` by casadi's SQP method first, with the structured exact derivatives of
stlc.collision.swing) and the ellipse stand-in."""

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from stlc.collision import clearance_numpy, leg_clearance_numpy  # noqa: E402
from stlc.collision.model import clearance_grad_numpy  # noqa: E402
from stlc.collision.swing import clearance_inputs, interval_fractions, leg_clearance_function, swing_height  # noqa: E402
from stlc.loco.alip import AlipFootPlacement  # noqa: E402
from stlc.loco.lipm import flow, periodic_touchdown_state  # noqa: E402
from stlc.loco.mpc import MpcConfig, StlMpc  # noqa: E402
from stlc.loco.reduced_sim import Push, ReducedState, evaluate_recovery, simulate  # noqa: E402

CLEARANCE_MIN = 0.02


def _nominal_state(gait, t_step=0.05):
    x0 = periodic_touchdown_state(gait, +1)
    x = flow(x0, [0.0, 0.0], gait.w, t_step)
    return ReducedState(p=x[0:2], v=x[2:4], s=x0[4:6], side=1, t_step=t_step, foot=np.array([0.0, 0.15]), t=t_step)


def trace_clearance(res, gait, height=0.09):
    """The learned clearance (numpy) at every sample of a reduced-order trace while a foot swings, with
    the MPC's swing-height profile at the sample's phase in its (executed) step."""
    s = res.trace.signals
    t = res.trace.time
    td = np.concatenate([[0.0], np.asarray(res.touchdown_times, dtype=float)])
    idx = np.searchsorted(td, t, side="right") - 1
    ok = idx < len(td) - 1          # samples inside a completed step (its duration is known)
    dur = np.where(ok, td[np.minimum(idx + 1, len(td) - 1)] - td[idx], np.nan)
    phase = np.clip(s["t_step"] / dur, 0.0, 1.0)
    dz = swing_height(phase, height)
    c = leg_clearance_numpy(s["swing_x"] - s["foot_x"], s["swing_y"] - s["foot_y"], dz,
                            s["com_x"] - s["foot_x"], s["com_y"] - s["foot_y"], s["pelvis_z"], s["stance"])
    return c[ok], ok


def test_query_layout_and_mirroring(gait):
    """x = (s_x, side s_y, dz, p_x, side p_y, H + pelvis offset); a right stance mirrors y, the same
    query as the spec-level numpy function (stance signal +-1)."""
    cfg = MpcConfig()
    xa = np.array([0.01, -0.12, 0.0, 0.0, 0.0, -0.20])
    xb = np.array([0.03, -0.10, 0.0, 0.0, 0.10, -0.25])
    for side in (1.0, -1.0):
        a, b = xa.copy(), xb.copy()
        a[[1, 5]] *= side
        b[[1, 5]] *= side
        q = np.asarray(clearance_inputs(a, b, 0.5, side, 0.5, gait, cfg)).ravel()
        sx, sy = (a[4] + b[4]) / 2, (a[5] + b[5]) / 2
        px, py = (a[0] + b[0]) / 2, (a[1] + b[1]) / 2
        np.testing.assert_allclose(q, [sx, side * sy, 0.09, px, side * py, gait.H + gait.pelvis_offset], atol=1e-12)
        f = leg_clearance_function()
        assert float(f(q)) == pytest.approx(float(leg_clearance_numpy(sx, sy, 0.09, px, py, q[5], side)), abs=1e-12)
    assert swing_height(0.0, 0.09) == 0 and swing_height(1.0, 0.09) == 0 and swing_height(0.5, 0.09) == pytest.approx(0.09)
    assert interval_fractions(4) == (0.2, 0.4, 0.6, 0.8, 1.0)


def test_clearance_function_has_the_exact_derivatives():
    f = leg_clearance_function()
    x = ca.SX.sym("x", 6)
    grad = ca.Function("g", [x], [ca.gradient(f(x), x)])
    hess = ca.Function("h", [x], [ca.hessian(f(x), x)[0]])
    x0 = np.array([0.25, 0.05, 0.05, 0.12, -0.05, 1.006])
    np.testing.assert_allclose(np.asarray(grad(x0)).ravel(), clearance_grad_numpy(x0), rtol=1e-9, atol=1e-12)
    # the Hessian against central differences of the analytic gradient
    H = np.asarray(hess(x0))
    e = 1e-6
    Hfd = np.stack([(clearance_grad_numpy(x0 + e * d) - clearance_grad_numpy(x0 - e * d)) / (2 * e) for d in np.eye(6)])
    np.testing.assert_allclose(H, Hfd, atol=1e-5)


@pytest.fixture(scope="module")
def mlp_problem(gait, doc):
    # build only (no solve): the SX virtual machine, built in ~1 s
    return StlMpc(gait, MpcConfig(codegen=False, collision="mlp"), doc=doc)


@pytest.fixture(scope="module")
def sqp_problem(gait, doc):
    # the SQP method first (MpcConfig.mlp_solver), IPOPT its backup; the SX virtual machine
    return StlMpc(gait, MpcConfig(codegen=False, collision="mlp", mlp_solver="sqp"), doc=doc)


def _g(mpc):
    return ca.Function("g", [mpc.nlp["x"], mpc.nlp["p"]], [mpc.nlp["g"]])


def test_mlp_nlp_derivatives_are_exact(mlp_problem, gait):
    """The assembled constraint Jacobian and Hessian of the Lagrangian (network blocks, IPOPT's
    jac_g / hess_lag) against central differences of the constraints and of the Lagrangian's
    gradient, at a perturbed nominal plan with random multipliers."""
    mpc = mlp_problem
    solver = mpc.solvers["ipopt"]
    # FATROP takes no user derivatives: IPOPT is the solver, with no backup (it would repeat itself)
    assert mpc.solvers["first"] is solver and "backup" not in mpc.solvers and "fatrop" not in mpc.solvers
    st = _nominal_state(gait)
    P = mpc._params(st)
    rng = np.random.default_rng(4)
    z = mpc.cold_guess(st) + 0.01 * rng.normal(size=mpc._nz)
    lam_f, lam_g = 1.0, rng.normal(size=mpc._ng)
    jac_g, grad_f = solver.get_function("nlp_jac_g"), solver.get_function("nlp_grad_f")
    hess = np.asarray(ca.densify(solver.get_function("nlp_hess_l")(z, P, lam_f, lam_g)))
    g_fn = _g(mpc)

    def grad_lag(v):
        return lam_f * np.asarray(grad_f(v, P)[1]).ravel() + np.asarray(ca.densify(jac_g(v, P)[1])).T @ lam_g

    e = 1e-6
    J = np.asarray(ca.densify(jac_g(z, P)[1]))
    J_fd = np.stack([(np.asarray(g_fn(z + e * d, P)) - np.asarray(g_fn(z - e * d, P))).ravel() / (2 * e)
                     for d in np.eye(mpc._nz)], axis=1)
    np.testing.assert_allclose(J, J_fd, atol=2e-5 * max(1.0, np.abs(J).max()))
    H_fd = np.stack([(grad_lag(z + e * d) - grad_lag(z - e * d)) / (2 * e) for d in np.eye(mpc._nz)], axis=1)
    H_full = np.triu(hess) + np.triu(hess, 1).T
    np.testing.assert_allclose(H_full, H_fd, atol=2e-5 * max(1.0, np.abs(H_fd).max()))
    assert np.allclose(np.tril(hess, -1), 0)


def test_the_sqp_methods_derivatives_are_ipopts(sqp_problem, gait):
    """The SQP method's ``nlp_jac_fg`` and full Hessian of the Lagrangian (stlc.loco.nlp_solvers.
    sqp_derivatives) against IPOPT's ``nlp_grad_f`` / ``nlp_jac_g`` and upper-triangular Hessian
    (checked against central differences above), at a perturbed plan with random multipliers."""
    mpc = sqp_problem
    assert mpc.solvers["first"] is mpc.solvers["sqp"] and mpc.solvers["backup"] is mpc.solvers["ipopt"]
    sqp, ipopt = mpc.solvers["sqp"], mpc.solvers["ipopt"]
    st = _nominal_state(gait)
    P = mpc._params(st)
    rng = np.random.default_rng(7)
    z = mpc.cold_guess(st) + 0.01 * rng.normal(size=mpc._nz)
    lam_g = rng.normal(size=mpc._ng)
    f, grad_f, g, jac = (np.asarray(ca.densify(v)) for v in sqp.get_function("nlp_jac_fg")(z, P))
    np.testing.assert_allclose(grad_f, np.asarray(ipopt.get_function("nlp_grad_f")(z, P)[1]), rtol=1e-12, atol=1e-12)
    g_i, jac_i = (np.asarray(ca.densify(v)) for v in ipopt.get_function("nlp_jac_g")(z, P))
    np.testing.assert_allclose(g, g_i, rtol=1e-12, atol=1e-12)
    np.testing.assert_allclose(jac, jac_i, rtol=1e-12, atol=1e-12)
    H = np.asarray(ca.densify(sqp.get_function("nlp_hess_l")(z, P, 0.7, lam_g)))
    U = np.asarray(ca.densify(ipopt.get_function("nlp_hess_l")(z, P, 0.7, lam_g)))
    np.testing.assert_allclose(H, np.triu(U) + np.triu(U, 1).T, rtol=1e-12, atol=1e-12)


def test_a_solver_whose_stats_raise_counts_as_a_failed_attempt(mlp_problem, gait):
    """casadi 3.8's sqpmethod raises in ``stats()`` when a solve ended before it set a status (its
    eigenvalue convexification failing, seen in a probe): the attempt is a failure, not a crash."""
    class Broken:
        def __call__(self, **kw):
            return {"x": np.zeros(mlp_problem._nz)}

        def stats(self):
            raise RuntimeError("basic_string: construction from null is not valid")

    st = _nominal_state(gait)
    lbx, ubx = mlp_problem._bounds(st.t_step)
    z0 = mlp_problem.cold_guess(st)
    assert mlp_problem._run(Broken(), z0, mlp_problem._params(st), lbx, ubx, 0.0, None, None) == (None, None)


def test_a_foothold_in_the_legs_contact_region_violates_the_constraint(mlp_problem, gait):
    """A plan whose first step lands the swing foot just beside the stance foot (5 cm to the swing
    side, 5 cm ahead: where the legs touch) violates the clearance constraints; the nominal plan
    (the cold guess) satisfies them. The NLP's constraint is the model's value minus nothing else."""
    mpc = mlp_problem
    st = _nominal_state(gait)
    P = mpc._params(st)
    lbx, ubx = mpc._bounds(st.t_step)
    clear = np.flatnonzero(np.isclose(mpc._lbg, CLEARANCE_MIN))
    N, S = mpc._N, mpc._S
    assert len(clear) == S * N     # one soft-min row per knot interval
    z = mpc.cold_guess(st)
    gv = np.asarray(_g(mpc)(z, P)).ravel()
    assert np.all(gv[clear] >= CLEARANCE_MIN)
    # first step: from the swing foot's start straight to (0.05, -0.05) relative to the stance foot
    target = np.array([0.05, -0.05])
    z_bad = z.copy()
    u = (target - st.s) / z[0]
    z_bad[S:S + 2 * N] = np.tile(u, N)
    gv = np.asarray(_g(mpc)(z_bad, P)).ravel()
    first_touchdown = clear[N - 1]    # the last interval of the first step ends at the touchdown
    assert gv[first_touchdown] < 0 < CLEARANCE_MIN
    expected = clearance_numpy([0.05, -0.05, 0.0, *np.zeros(2), gait.H + gait.pelvis_offset])
    assert expected < 0
    assert not np.all(gv[clear] >= mpc._lbg[clear])


def test_ellipse_option_builds_the_knot_keepout(gait, doc):
    mpc = StlMpc(gait, MpcConfig(codegen=False, collision="ellipse"), doc=doc)
    assert np.count_nonzero(np.isclose(mpc._lbg, CLEARANCE_MIN)) == 0
    st = _nominal_state(gait)
    plan = mpc.solve(st)
    assert plan is not None and plan.status.startswith("solved")
    with pytest.raises(ValueError, match="collision"):
        StlMpc(gait, MpcConfig(codegen=False, collision="capsules"), doc=doc)


@pytest.mark.slow
def test_mlp_mpc_solves_the_nominal_state_within_the_clearance(mlp_problem, gait):
    mpc = mlp_problem
    mpc.reset()
    st = _nominal_state(gait)
    plan = mpc.solve(st)
    assert plan is not None and plan.status.startswith("solved")
    clear = np.isclose(mpc._lbg, CLEARANCE_MIN)
    assert np.all(np.asarray(_g(mpc)(plan.z, plan.params)).ravel()[clear] >= CLEARANCE_MIN - 1e-4)


def _crossed_steps(res):
    """the steps whose foothold lands across the stance foot (the right foot left of the left foot)"""
    tr = res.trace.signals
    kf = res.trace.keyframe_indices()
    return sum(-tr["stance"][a] * (tr["foot_y"][b] - tr["foot_y"][a]) < 0 for a, b in zip(kf[:-1], kf[1:]))


# 300 N x 0.1 s at 60 deg, phase 0.25 (session 7, judged by recovery.stl): mlp recovers it with one
# crossed step, learned clearance >= 0.021 m on the executed swing; the ellipse crosses too but its
# legs interpenetrate (-0.024 m: leg contact); ALIP falls. (At 90 deg, phase 0.5 -- this test's push
# before the judge counted leg contact -- the mlp MPC is not recovered: a foothold leaves the
# treadmill; the ellipse's "recovery" there is the leg contact of the next test.)
@pytest.mark.slow
def test_inward_push_recovered_with_a_crossed_step_and_clear_legs(gait, doc, verdict_doc):
    """``stlc walk --controller stl-mpc --collision mlp --push 300,60,0.25,0.1``: recovered with a
    crossed step (the right foot lands left of the left foot), which ALIP, never crossing, cannot
    take; every executed plan point keeps the learned clearance >= clearance_min, and the executed
    swing, checked densely on the trace with the executed steps' durations, too."""
    push = Push(300.0, 60.0, 0.25, 0.1)
    mpc = StlMpc(gait, MpcConfig(collision="mlp"), doc=doc)
    checked = []

    def on_tick(state, cmd):
        if cmd.plan is not None and cmd.status.startswith("solved"):
            checked.append((cmd.plan.z, cmd.plan.params))

    res = simulate(mpc, gait, push, on_tick=on_tick)
    v = evaluate_recovery(res, verdict_doc)
    assert v.success, v.reason
    assert not res.collided and _crossed_steps(res) >= 1
    assert v.rho_legs >= -1e-3
    g = _g(mpc)
    clear = np.isclose(mpc._lbg, CLEARANCE_MIN)
    worst = min(float(np.min(np.asarray(g(z, P)).ravel()[clear])) for z, P in checked)
    assert worst >= CLEARANCE_MIN - 1e-4
    c, _ = trace_clearance(res, gait)
    assert np.min(c) >= CLEARANCE_MIN - 2e-3, np.min(c)
    assert not evaluate_recovery(simulate(AlipFootPlacement(gait), gait, push), verdict_doc).success


@pytest.mark.slow
def test_the_ellipse_crossed_step_is_judged_a_leg_contact(gait, verdict_doc, doc):
    """``--collision ellipse --push 300,90,0.5,0.1``: the ellipse keeps the feet apart and "recovers"
    with a crossed step by the old judge (loco.stl: feet only), but its legs pass through each other:
    the learned clearance on the executed swing (computed here from the executed steps' durations,
    independently of the trace's swing_z) is -0.077 m, so the verdict (recovery.stl) is leg contact,
    with robustness that clearance (the verdict's threshold is 0; the worst point is a crossed double support,
    swing height ~0 both ways)."""
    res = simulate(StlMpc(gait, MpcConfig(collision="ellipse"), doc=doc), gait, Push(300.0, 90.0, 0.5, 0.1))
    assert not res.collided and _crossed_steps(res) >= 1
    assert evaluate_recovery(res, doc).success
    c, _ = trace_clearance(res, gait)
    assert np.min(c) < -0.05
    v = evaluate_recovery(res, verdict_doc)
    assert not v.success and v.reason.startswith("leg contact (learned clearance)")
    assert v.rho_legs == pytest.approx(np.min(c), abs=5e-3)


@pytest.mark.slow
def test_an_iteration_capped_solve_is_used_only_when_its_iterate_is_feasible(gait, doc):
    """``mlp_max_iter``: a stopped solve's iterate is taken only when every constraint holds (checked
    here with the NLP's own g, independently of IPOPT's verdict); from an infeasible start (the
    swing foot into the legs' contact region) one iteration is not enough, and the solve goes on
    uncapped from that iterate to a converged, feasible plan. (From this start IPOPT needs ~60
    iterations, 64 on an AMD EPYC, fewer on a Xeon: the roundoff is the CPU's; ``max_iter`` 100 keeps
    the test about the hand-over, not about that count.)"""
    mpc = StlMpc(gait, MpcConfig(codegen=False, collision="mlp", mlp_max_iter=1, max_iter=100), doc=doc)
    assert "capped" in mpc.solvers and "backup" not in mpc.solvers
    assert "capped" not in StlMpc(gait, MpcConfig(codegen=False, collision="mlp", mlp_max_iter=0), doc=doc).solvers
    st = _nominal_state(gait)
    P = mpc._params(st)
    lbx, ubx = mpc._bounds(st.t_step)
    N, S = mpc._N, mpc._S
    z = mpc.cold_guess(st)
    g_fn = _g(mpc)
    assert mpc._feasible(z, np.asarray(g_fn(z, P)).ravel(), lbx, ubx, mpc._lbg)
    z_bad = z.copy()
    z_bad[S:S + 2 * N] = np.tile((np.array([0.05, -0.05]) - st.s) / z[0], N)
    assert not mpc._feasible(z_bad, np.asarray(g_fn(z_bad, P)).ravel(), lbx, ubx, mpc._lbg)
    plan, _, _ = mpc._solve_nlp(P, np.clip(z_bad, lbx, ubx), lbx, ubx, False, capped=True)
    assert plan.status == "solved" and mpc.stats["capped"] == 0 and plan.iterations > 1
    g = np.asarray(g_fn(plan.z, P)).ravel()
    assert np.all(g >= mpc._lbg - 1e-4) and np.all(g <= mpc._ubg + 1e-4)


@pytest.mark.slow
def test_the_sqp_method_and_ipopt_find_the_same_plan(sqp_problem, gait):
    """Two solvers, one NLP: IPOPT's plan at the nominal state 0.25 s into the step (from the cold
    guess), perturbed by 0.5 ms on each duration and 2 mm/s on each input, is where the SQP method,
    warm-started there with IPOPT's multipliers as the MPC does, converges back to (durations to 1 ms,
    inputs to 1 cm/s). The neighbourhood is that small: 3x the perturbation, or earlier in the step,
    and the SQP method stops at its first iteration (an indefinite Hessian, stlc.loco.nlp_solvers)."""
    mpc = sqp_problem
    st = _nominal_state(gait, t_step=0.25)
    P = mpc._params(st)
    lbx, ubx = mpc._bounds(st.t_step)
    out, stats = mpc._run(mpc.solvers["ipopt"], mpc.cold_guess(st), P, lbx, ubx, 0.0, None, None)
    assert mpc._converged(stats)
    z_ip = np.asarray(out["x"]).ravel()
    S = mpc._S
    rng = np.random.default_rng(3)
    z0 = z_ip + np.concatenate([0.0005 * rng.choice([-1, 1], S), 0.002 * rng.choice([-1, 1], mpc._nz - S)])
    out, stats = mpc._run(mpc.solvers["sqp"], np.clip(z0, lbx, ubx), P, lbx, ubx, 0.0,
                          np.asarray(out["lam_g"]).ravel(), np.asarray(out["lam_x"]).ravel())
    assert mpc._converged(stats) and stats["iter_count"] >= 1, stats.get("return_status")
    z_sqp = np.asarray(out["x"]).ravel()
    np.testing.assert_allclose(z_sqp[:S], z_ip[:S], atol=1e-3)
    np.testing.assert_allclose(z_sqp[S:], z_ip[S:], atol=1e-2)


@pytest.mark.slow
def test_a_failed_sqp_attempt_goes_to_the_capped_ipopt_solve(gait, doc):
    """A quiet tick whose SQP attempt does not converge (one iteration allowed, from a start with the
    swing foot in the legs' contact region) is answered by the capped IPOPT solve and IPOPT from its
    iterate, with a feasible plan, and marks the next tick to start capped (``max_iter`` 100: see
    the test above)."""
    mpc = StlMpc(gait, MpcConfig(codegen=False, collision="mlp", mlp_solver="sqp", sqp_max_iter=1, mlp_max_iter=1,
                                 max_iter=100), doc=doc)
    st = _nominal_state(gait)
    P = mpc._params(st)
    lbx, ubx = mpc._bounds(st.t_step)
    N, S = mpc._N, mpc._S
    z_bad = mpc.cold_guess(st)
    z_bad[S:S + 2 * N] = np.tile((np.array([0.05, -0.05]) - st.s) / z_bad[0], N)
    plan, _, _ = mpc._solve_nlp(P, np.clip(z_bad, lbx, ubx), lbx, ubx, False, capped=True)
    assert mpc._first_failed
    assert plan.status in ("solved", "solved_backup") and plan.iterations >= 1
    g = np.asarray(_g(mpc)(plan.z, P)).ravel()
    assert np.all(g >= mpc._lbg - 1e-4) and np.all(g <= mpc._ubg + 1e-4)
    # the next quiet tick leaves the SQP method out (skip_first) and is answered by IPOPT
    calls, sqp = [], mpc.solvers["first"]

    class Counted:
        def __call__(self, **kw):
            calls.append(kw)
            return sqp(**kw)

        def stats(self):
            return sqp.stats()

    mpc.solvers["first"] = Counted()
    try:
        plan, _, _ = mpc._solve_nlp(P, plan.z, lbx, ubx, False, capped=True, skip_first=True)
    finally:
        mpc.solvers["first"] = sqp
    assert not calls and plan.status in ("solved", "solved_backup")


def test_a_swing_inside_the_margin_is_planned_with_clearance_above_zero():
    """The last attempt before the fallbacks keeps the learned clearance >= 0 (the judge's bound)
    instead of the plan's 2 cm margin. The state is the Cassie STL-MPC's 1.28 s after a 170 N push
    at 90 deg, phase 0.25 (left stance, 94 ms into it, the right foot 10 cm to the right of the left
    foot and the CoM running left at 0.54 m/s): every attempt with the margin is infeasible there (the
    current swing's last clearance row by a few mm) and the controller fell back to ALIP, then fell.
    The plan now crosses the right foot over (it lands left of the stance foot) and its touchdown's
    clearance, by the numpy network (not the NLP's casadi graph), is >= 0 and below the margin. The
    swing model is that controller's (2.5 m/s; with StlMpcPlanner's 3.5 m/s since session 16 the foot
    leaves the margin in time and the relaxed attempt with it is feasible from this state)."""
    from stlc.sim.planner import StlMpcPlanner

    mpc = StlMpcPlanner(speed=0.6, codegen=False, swing_speed=2.5).mpc
    st = ReducedState(p=np.array([0.02504416, 0.07770837]), v=np.array([0.76299668, 0.54494227]),
                      s=np.array([0.02775445, -0.09893067]), side=1, t_step=0.094, foot=np.array([1.60297743, 0.56392715]),
                      t=5.9295, mass=33.312)
    cmd = mpc(st)
    assert cmd.status == "relaxed_margin"
    s = mpc.stats
    assert s["relaxed"] == s["relaxed_foot"] == s["fallback_shift"] == s["fallback_alip"] == 0 and s["relaxed_margin"] == 1
    plan = cmd.plan
    g = np.asarray(_g(mpc)(plan.z, plan.params)).ravel()[mpc._clear_index]
    assert g.min() >= -1e-6 and g.min() < mpc.cfg.clearance_min
    d = plan.footholds[0] - st.foot           # the touchdown, relative to the stance foot
    assert -st.side * d[1] < 0                 # crossed: the right foot lands left of the left foot
    N = mpc._N
    com = plan.com[N] - st.foot                # the CoM at that touchdown (the step's last knot)
    gait = mpc.gait
    c = clearance_numpy([d[0], st.side * d[1], 0.0, com[0], st.side * com[1], gait.H + gait.pelvis_offset])
    assert c >= -1e-3
