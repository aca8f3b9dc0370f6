"""The STL-MPC: its plans re-checked by the numpy monitor, its model against the plant, its
fall-back chain, and closed-loop recovery against the ALIP baseline."""

import math

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

import stlc  # noqa: E402
from stlc.loco.alip import AlipFootPlacement  # noqa: E402
from stlc.loco.lipm import Gait, flow, periodic_touchdown_state  # noqa: E402
from stlc.loco.mpc import MpcConfig, StlMpc  # noqa: E402
from stlc.loco.reduced_sim import Push, ReducedState, evaluate_recovery, load_loco_spec, simulate  # noqa: E402

K = 50.0


@pytest.fixture(scope="module")
def mpc(gait, doc):
    # the SX virtual machine: no C compile in the fast tests (same NLP, slower evaluations)
    return StlMpc(gait, MpcConfig(codegen=False, semantics=f"lse:{K:g}"), doc=doc)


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
    bad = StlMpc(gait, MpcConfig(codegen=False, max_iter=1), doc=doc)
    st = _nominal_state(gait, 0.1)
    cmds = [bad(st) for _ in range(3)]
    for c in cmds:
        assert np.all(np.isfinite(c.u_knots)) and np.isfinite(c.t_remaining) and c.t_remaining > 0
        assert c.status in ("solved", "solved_backup", "relaxed", "fallback_shift", "fallback_alip")
    s = bad.stats
    assert s["ticks"] == 3
    assert s["solved"] + s["solved_backup"] + s["relaxed"] + s["fallback_shift"] + s["fallback_alip"] == 3
    assert s["fallback_alip"] >= 1 and len(s["solve_times"]) == 3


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
            assert r1 <= max(left, mpc.cfg.dt_min) + 1e-7
    assert checked >= 3


def test_nan_evaluation_warnings_are_counted_not_printed(capsys):
    from stlc.loco.mpc import _CountEvalWarnings

    x = ca.SX.sym("x")
    f = ca.if_else(x > 0.5, float("nan"), (x - 2) ** 2)
    solver = ca.nlpsol("nan_probe", "ipopt", {"x": x, "f": f},
                       {"print_time": False, "ipopt.print_level": 0, "ipopt.sb": "yes", "ipopt.max_iter": 5})
    stats = {}
    with _CountEvalWarnings(stats):
        solver(x0=0, lbx=-1, ubx=3)
        import sys
        sys.stderr.write("an unrelated line\n")
    err = capsys.readouterr().err
    assert stats["nan_evals"] > 0
    assert "NaN detected" not in err and "an unrelated line" in err


def test_closed_loop_nominal_walk(mpc, gait, doc):
    r = simulate(mpc, gait, None, steps_after_push=4)
    v = evaluate_recovery(r, doc)
    assert not r.fallen and v.success
    s = mpc.stats
    assert s["ticks"] > 50 and s["fallback_alip"] == 0
    assert (s["solved"] + s["solved_backup"] + s["relaxed"]) / s["ticks"] >= 0.98


def test_stl_mpc_recovers_an_inward_push_that_alip_does_not(mpc, gait, doc):
    push = Push(150.0, 90.0, 0.25)
    alip = evaluate_recovery(simulate(AlipFootPlacement(gait), gait, push), doc)
    ours = evaluate_recovery(simulate(mpc, gait, push), doc)
    assert not alip.success
    assert ours.success, ours.reason


@pytest.mark.slow
@pytest.mark.parametrize("direction", [0, 90, 180, 270])
def test_stl_mpc_withstands_at_least_the_alip_push(direction, gait):
    from stlc.loco.sweep import SweepConfig, max_recoverable_force

    cfg = SweepConfig(directions=(direction,), phases=(0.25,), iterations=5, f_max=400.0, workers=1)
    ours = max_recoverable_force("stl-mpc", direction, 0.25, cfg, gait)
    base = max_recoverable_force("alip", direction, 0.25, cfg, gait)
    resolution = cfg.f_max / 2 ** cfg.iterations
    assert ours.max_force >= base.max_force - resolution
    if direction == 90:   # inward lateral: clearly larger
        assert ours.max_force >= 1.2 * base.max_force


@pytest.mark.slow
@pytest.mark.parametrize("direction", [0, 330])
def test_stl_mpc_withstands_the_alip_push_across_the_nominal_touchdown(direction, gait):
    """Phase 0.75: the push overlaps the nominal touchdown (the touchdown commitment's case)."""
    from stlc.loco.sweep import SweepConfig, max_recoverable_force

    cfg = SweepConfig(directions=(direction,), phases=(0.75,), iterations=5, f_max=400.0, workers=1)
    ours = max_recoverable_force("stl-mpc", direction, 0.75, cfg, gait)
    base = max_recoverable_force("alip", direction, 0.75, cfg, gait)
    assert ours.max_force >= base.max_force - cfg.f_max / 2 ** cfg.iterations


@pytest.mark.slow
def test_inward_recovery_uses_a_crossed_leg_step(gait, doc):
    """300 N x 0.1 s to the left at mid left stance: the STL-MPC recovers with a crossed step (the
    right foot lands left of the left foot), which ALIP, never crossing, cannot take."""
    mpc = StlMpc(gait, MpcConfig(), doc=doc)
    res = simulate(mpc, gait, Push(300.0, 90.0, 0.5))
    assert evaluate_recovery(res, doc).success
    tr = res.trace.signals
    kf = res.trace.keyframe_indices()
    crossed = [-tr["stance"][a] * (tr["foot_y"][b] - tr["foot_y"][a]) < 0 for a, b in zip(kf[:-1], kf[1:])]
    assert any(crossed)
    assert not res.collided
    assert not evaluate_recovery(simulate(AlipFootPlacement(gait), gait, Push(300.0, 90.0, 0.5)), doc).success
