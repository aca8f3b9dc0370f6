"""Closed-loop tests on the MuJoCo Cassie model (skipped when the model cannot be loaded)."""

import numpy as np
import pytest

pytestmark = pytest.mark.menagerie


def test_scene_contacts_gravity_and_plant(model):
    import mujoco

    floor = model.geom("floor")
    assert floor.conaffinity[0] == 15 and floor.condim[0] == 3
    assert np.allclose(model.opt.gravity, [0, 0, -9.81])
    assert model.opt.timestep == pytest.approx(0.0005)
    # the plant keeps its springs and closed chains
    assert model.neq == 4 and all(model.eq_type == mujoco.mjtEq.mjEQ_CONNECT)
    assert model.jnt_stiffness[model.joint("left-shin").id] == pytest.approx(1500)
    assert model.jnt_stiffness[model.joint("right-heel-spring").id] == pytest.approx(1250)
    assert model.body_subtreemass[1] == pytest.approx(33.31, abs=0.01)


def test_reduced_model_projection_satisfies_the_loops(model):
    """qdot = G v satisfies the four loop closures (J_eq G ~ 0) and keeps the springs rigid.

    The residual is the least-squares error of each plantar loop's degenerate out-of-plane row: its
    entries on the base rotation and hip roll/yaw are ~1e-3 in the model file (the rod's anchor is a
    hair out of the four-bar's plane), which the two in-plane unknowns cannot cancel."""
    import mujoco

    from stlc.sim.wbc import WholeBodyController

    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, 0)
    mujoco.mj_forward(model, d)
    wbc = WholeBodyController(model)
    G = wbc._projection(d)
    Jeq = d.efc_J[: 12 * model.nv].reshape(12, model.nv)
    assert np.abs(Jeq @ G).max() < 5e-3
    assert np.median(np.abs(Jeq @ G)) < 1e-12
    assert np.abs(G[wbc.idx.spring_dof]).max() == 0.0


def test_standing_holds_height_and_torque_limits(model):
    from stlc.sim.run import SimConfig, simulate

    # the default (passivity) controller, the default 0.6 s weight shift: CoM height error from the end of
    # settling to the first step, measured 2.8 mm rms (the QP: 1.8 mm). A 0.1 s shift (the QP-era value of
    # this test) launches the first step with the CoM still off the stance foot: the passivity
    # controller's CoM then jumps by up to 8.5 cm (37 mm rms), the QP's does not (README_sim.md)
    r = simulate(SimConfig(speed=0.0, duration=0.05, settle=2.0, check_spec=False), model=model)
    assert not r.fell
    assert r.qp_failures == 0
    assert r.tracking["com_height_rms_m"] < 0.01


@pytest.mark.slow
def test_walk_10s_without_fall_and_spec_check(model):
    from stlc.sim.run import SimConfig, simulate

    r = simulate(SimConfig(speed=0.6, duration=10.0), model=model)
    assert not r.fell, r.fall_reason
    assert len(r.steps) >= 25
    assert r.leg_contacts == 0
    assert r.tracking["walk_speed_mps"] > 0.4
    assert r.tracking["touchdown_error_mean_m"] < 0.03
    tr = r.trace
    dt = np.diff(tr["time"])
    assert np.allclose(dt, dt[0], atol=1e-9)  # uniform sampling
    assert tr["keyframe"].sum() == len(r.steps)
    assert r.check["verdict"] is True, r.check  # None (the check failed to run) is a failure too


@pytest.mark.slow
def test_moderate_lateral_push_is_recovered(model):
    from stlc.sim.run import Push, SimConfig, simulate

    # outward (to the right during a left stance): 10 N s; the measured limit is ~14 N s (README_sim.md)
    push = Push(force=100.0, direction_deg=-90.0, phase=0.25, duration=0.1, after=2.0)
    # the QP (tests/sim/test_passivity.py has the same push with the default passivity controller)
    r = simulate(SimConfig(speed=0.3, duration=5.0, push=push, check_spec=False, wbc="qp"), model=model)
    assert r.push_time is not None
    assert not r.fell, r.fall_reason


@pytest.mark.slow
def test_large_push_is_detected_as_a_fall(model):
    from stlc.sim.run import Push, SimConfig, simulate

    push = Push(force=600.0, direction_deg=-90.0, phase=0.25, duration=0.1, after=2.0)
    r = simulate(SimConfig(speed=0.3, duration=5.0, push=push, check_spec=False, wbc="qp"), model=model)
    assert r.push_time is not None
    assert r.fell and r.fall_time > r.push_time
    assert r.fall_reason


@pytest.mark.slow
def test_cli_writes_trace_plots_and_result(model, tmp_path, capsys):
    import argparse
    import csv
    import json

    from stlc.sim import cli

    parser = argparse.ArgumentParser()
    cli.add_parser(parser.add_subparsers())
    out = tmp_path / "out"
    args = parser.parse_args(["sim", "--speed", "0.3", "--duration", "1.0", "--out", str(out), "--json", "--quiet"])
    rc = args.run(args)
    res = json.loads(capsys.readouterr().out)
    assert rc in (0, 1) and res["fell"] is False
    for f in ("trace.csv", "com.png", "footholds.png", "result.json"):
        assert (out / f).exists()
    with open(out / "trace.csv") as fh:
        header = next(csv.reader(fh))
    from stlc.sim.run import TRACE_SIGNALS

    assert header[0] == "time" and set(TRACE_SIGNALS) <= set(header)


@pytest.mark.slow
def test_stl_mpc_planner_plugs_into_the_same_interface(model):
    pytest.importorskip("casadi")  # the one named reason to skip: the optional MPC dependency is absent
    from stlc.sim.planner import Planner, StlMpcPlanner

    planner = StlMpcPlanner(speed=0.6)  # any other error is a failure
    assert isinstance(planner, Planner)
    from stlc.sim.run import SimConfig, simulate

    # 3.5 s of walking: the default MPC (the learned leg clearance) steps every ~0.42 s on Cassie, so
    # at least 7 touchdowns with one to spare (3 s gave 6 or 7, the seventh ~0.03 s before the end)
    r = simulate(SimConfig(planner="stl-mpc", speed=0.6, duration=3.5, check_spec=False), planner=planner, model=model)
    assert not r.fell, r.fall_reason
    assert len(r.steps) >= 7
    assert all(0.25 <= s["duration"] <= 0.6 for s in r.steps[1:]), [s["duration"] for s in r.steps]


@pytest.mark.slow
def test_find_push_limit_uses_the_reduced_sweeps_search_and_criterion(model):
    from stlc.sim.limits import find_push_limit

    # f_hi is tried first (a 600 N lateral push is a fall), then one bisection step: 300 N is not
    # recovered either under the sweep's criterion, so the bracket is [0, 300]
    res = find_push_limit(-90.0, phase=0.25, speed=0.3, f_hi=600.0, iterations=1, after=2.0, walk_after=2.0,
                          model=model, wbc="qp")
    assert res["simulations"] == 2 and not res["capped"]
    assert res["max_force_N"] == 0.0 and res["first_fail_N"] == 300.0 and res["reason_above"]
    assert res["impulse_Ns"] == 0.0


@pytest.mark.menagerie
def test_sensors_off_changes_no_state(model):
    """build_model() disables MuJoCo's sensors (nothing reads them): 0.2 s of stepping under a fixed
    command gives bit-identical states with and without them."""
    import copy

    import mujoco

    assert model.opt.disableflags & int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    on = copy.deepcopy(model)
    on.opt.disableflags &= ~int(mujoco.mjtDisableBit.mjDSBL_SENSOR)
    states = []
    for m in (model, on):
        d = mujoco.MjData(m)
        mujoco.mj_resetDataKeyframe(m, d, m.key("home").id)
        d.ctrl[:] = 0.1
        for _ in range(400):
            mujoco.mj_step(m, d)
        states.append((d.qpos.copy(), d.qvel.copy(), d.sensordata.copy()))
    assert np.array_equal(states[0][0], states[1][0]) and np.array_equal(states[0][1], states[1][1])
    assert not states[0][2].any() and states[1][2].any()  # only the sensors' outputs differ
