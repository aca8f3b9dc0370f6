"""Fast tests of the plan interface, the ALIP planner's mathematics, push parsing, the CLI's error
handling and the spec-check guard.  No MuJoCo model needed."""
import dataclasses
import math

import numpy as np
import pytest

from stlc.sim.planner import GRAVITY, ALIPPlanner, Plan, Planner, ReducedState
from stlc.sim.run import TRACE_SIGNALS, Push, check_trace


def _world(s: ReducedState, **changes) -> ReducedState:
    """``s`` with world-frame fields changed (com_pos, com_vel, stance_foot, stance_side, t_in_step)."""
    kw = dict(t=s.t, com_pos=s.com_pos, com_vel=s.com_vel, stance_foot=s.stance_foot, stance_side=s.stance_side,
              t_in_step=s.t_in_step, swing_foot=s.swing_foot, ang_mom=s.ang_mom, mass=s.mass)
    kw.update(changes)
    return ReducedState.from_world(**kw)


def _periodic_touchdown_state(pl: ALIPPlanner, side: int, mass=33.31) -> ReducedState:
    """State right after touchdown on the nominal periodic orbit (LIP, no angular-momentum offset)."""
    H, T, W, v = pl.com_height, pl.period, pl.width, pl.speed[0]
    l = math.sqrt(GRAVITY / H)
    # sagittal: symmetric orbit x(t) = a sinh(l (t - T/2)) about the stance foot, velocity v at the
    # switch: xd(0) = a l cosh(l T/2) = v  ->  a = v / (l cosh(l T/2)), x(0) = -a sinh(l T/2)
    a = v / (l * math.cosh(l * T / 2))
    x0, vx0 = -a * math.sinh(l * T / 2), v
    # lateral: y(t) = -side d cosh(l (t - T/2)), W = 2 d cosh(l T / 2)
    d = W / (2 * math.cosh(l * T / 2))
    y0 = -side * d * math.cosh(l * T / 2)
    vy0 = side * d * l * math.sinh(l * T / 2)
    foot = np.array([1.0, 0.5 * side * W])
    com = np.array([foot[0] + x0, foot[1] + y0, H])
    return ReducedState.from_world(t=0.0, com_pos=com, com_vel=np.array([vx0, vy0, 0.0]), stance_foot=foot,
                                   stance_side=side, t_in_step=0.0, mass=mass)


def test_plan_and_state_are_frozen():
    p = Plan(footholds=np.zeros((1, 2)), step_durations=np.array([0.35]), com_height=0.8, com_vel=np.zeros(2),
             stance_side=1, t_plan=0.0)
    with pytest.raises(dataclasses.FrozenInstanceError):
        p.com_height = 1.0
    assert isinstance(ALIPPlanner(), Planner)
    s = ReducedState.from_world(t=0.0, com_pos=[0.1, 0.0, 0.8], com_vel=[0.0, 0.0], stance_foot=[0.0, 0.1],
                                stance_side=1, t_in_step=0.0)
    assert s.com_z == 0.8 and np.allclose(s.p, [0.1, -0.1]) and np.allclose(s.swing_foot, s.stance_foot)
    assert p.touchdown_time(0.1) == pytest.approx(0.25)


@pytest.mark.parametrize("side", [1, -1])
@pytest.mark.parametrize("speed", [0.0, 0.3, 0.6])
def test_alip_keeps_the_periodic_orbit(side, speed):
    """On the periodic orbit the ALIP foothold is the orbit's own next foothold: step length
    2 a sinh(l T/2) forward and the step width W to the other side."""
    pl = ALIPPlanner(speed=(speed, 0.0), com_height=0.8, period=0.35, width=0.32, center_y=None)
    s = _periodic_touchdown_state(pl, side)
    plan = pl.plan(s, 0.0)
    l = pl.omega
    a = speed / (l * math.cosh(l * pl.period / 2))
    step = 2 * a * math.sinh(l * pl.period / 2)
    assert plan.footholds[0][0] - s.stance_foot[0] == pytest.approx(step, abs=1e-9)
    assert plan.footholds[0][1] - s.stance_foot[1] == pytest.approx(-side * pl.width, abs=1e-9)
    # mid-step replans agree (the prediction is exact for the LIP)
    tm = 0.2
    ch, sh = math.cosh(l * tm), math.sinh(l * tm)
    rel = s.com_pos[:2] - s.stance_foot
    vel = s.com_vel[:2]
    p2 = rel * ch + vel * sh / l
    v2 = rel * l * sh + vel * ch
    s2 = _world(s, com_pos=np.r_[s.stance_foot + p2, 0.8], com_vel=np.r_[v2, 0.0], t_in_step=tm)
    assert np.allclose(pl.plan(s2, tm).footholds[0], plan.footholds[0], atol=1e-9)


def test_alip_never_crosses_the_legs():
    pl = ALIPPlanner(speed=(0.0, 0.0), center_y=None)
    s = _periodic_touchdown_state(pl, side=1)
    # a huge velocity toward the stance (left) side asks for a crossing step; it is clipped
    s = _world(s, com_vel=np.array([0.0, 2.0, 0.0]))
    f = pl.plan(s, 0.0).footholds[0]
    assert s.stance_foot[1] - f[1] >= pl.min_width - 1e-12


def test_push_parse():
    p = Push.parse("120, 90, 0.25, 0.1")
    assert (p.force, p.direction_deg, p.phase, p.duration) == (120.0, 90.0, 0.25, 0.1)
    assert p.impulse == pytest.approx(12.0)
    for bad in ("1,2,3", "a,b,c,d", "10,0,1.0,0.1", "10,0,0.5,0", "-5,0,0.5,0.1"):
        with pytest.raises(ValueError):
            Push.parse(bad)


def test_cli_errors_exit_2_without_traceback(capsys):
    import argparse

    from stlc.sim import cli

    parser = argparse.ArgumentParser()
    sub = parser.add_subparsers()
    cli.add_parser(sub)
    for argv in (["sim", "--push", "1,2,3"], ["sim", "--duration", "-1"], ["sim", "--qp-rate", "700"],
                 ["sim", "--video", "x.avi"]):
        args = parser.parse_args(argv)
        assert args.run(args) == 2
        err = capsys.readouterr().err
        # one prefix for every command (was "stlc sim: error:"), with a stable E7xx code
        assert err.startswith("stlc: error[E7") and "stlc sim:" not in err and "Traceback" not in err


def _synthetic_trace(n=300, dt=0.01):
    t = np.arange(n) * dt
    tr = {"time": t}
    for k in TRACE_SIGNALS:
        tr[k] = np.zeros(n)
    tr["keyframe"][5::35] = 1.0
    tr["sigma_x"][:] = 0.25  # apex speed 0.5 m/s
    tr["sigma_y"][:] = -(3.5 * 0.13) ** 2
    tr["stance"][:] = 1.0
    tr["com_x"][:] = -0.1  # the apex lies ahead: CoM behind the stance foot, moving forward
    tr["com_vx"][:] = 0.5
    tr["com_y"][:] = -0.13  # and laterally: the left stance foot 0.13 m left of the CoM, the CoM moving towards it
    tr["com_vy"][:] = 0.2
    return tr


def test_check_trace_guard():
    res = check_trace(_synthetic_trace(), spec_file="does/not/exist.stl")
    assert res["verdict"] is None and res["note"]
    res = check_trace({"time": np.zeros(1)})
    assert res["verdict"] is None


def test_check_trace_with_the_language_core():
    # the language core and specs/loco are part of the package: a verdict of None here is a bug
    res = check_trace(_synthetic_trace(), params={"w": 3.5})
    assert res["verdict"] is True and res["robustness"] > 0, res["note"]
    bad = _synthetic_trace()
    bad["foot_y"][:] = 5.0  # off the treadmill
    assert check_trace(bad, params={"w": 3.5})["verdict"] is False


def test_orientation_error_is_the_log_map():
    """orientation_error(q, yaw) is the world-frame rotation vector of R_des R^T."""
    from scipy.spatial.transform import Rotation

    from stlc.sim.cassie import orientation_error

    rng = np.random.default_rng(0)
    for _ in range(20):
        rv = rng.normal(size=3) * 0.5
        yaw = rng.uniform(-1, 1)
        R = Rotation.from_rotvec(rv)
        q = R.as_quat()  # x, y, z, w
        e = orientation_error(np.array([q[3], q[0], q[1], q[2]]), yaw)
        expect = (Rotation.from_euler("z", yaw) * R.inv()).as_rotvec()
        assert np.allclose(e, expect, atol=1e-9)


def test_alip_switch_integral_removes_a_velocity_offset():
    """The step-switch integral raises the commanded L_y when the measured switch velocity lags."""
    pl = ALIPPlanner(speed=(0.3, 0.0), center_y=None, switch_ki=0.5)
    s = _periodic_touchdown_state(pl, side=1)
    f0 = pl.plan(s, 0.0).footholds[0]
    slow = _world(s, stance_side=-1, stance_foot=np.array([f0[0], f0[1]]),
                  com_pos=np.r_[f0 + (s.com_pos[:2] - s.stance_foot) * [1, -1], 0.8],
                  com_vel=np.array([0.2, -s.com_vel[1], 0.0]))
    pl.plan(slow, 0.35)
    assert pl.switch_integral == pytest.approx(0.5 * (0.3 - 0.2))


def test_swing_reference_follows_a_plan_path_then_lands_on_target():
    from stlc.sim.swing import SwingRef

    ends0 = np.array([[-0.06, -0.15, 0.02], [0.06, -0.15, 0.02]])
    rel = ends0 - ends0.mean(axis=0)
    ref = SwingRef(ends0, height=0.09, z_end=0.014)
    # a path that detours in +x (around a stance foot) before reaching the foothold (0.3, -0.15)
    path = np.array([[0.0, 0.0, -0.15], [0.1, 0.15, -0.05], [0.2, 0.3, -0.05], [0.3, 0.3, -0.15]])
    target = rel.copy()
    target[:, :2] += [0.3, -0.15]
    pos, vel, _ = ref(0.15, 0.3, target, path, 0.15, rel)
    assert np.allclose(pos[:, :2].mean(axis=0), [0.225, -0.05])
    assert np.allclose(vel[:, 0], 1.5) and np.allclose(vel[:, 1], 0.0)
    assert pos[0, 2] > 0.05  # clearance bump mid-swing
    pos, _, _ = ref(0.31, 0.3, target, path, 0.31, rel)  # past the path: the straight reference's end
    assert np.allclose(pos[:, :2], target[:, :2])
    # no path: min-jerk straight line, at rest at both ends
    p0, v0, _ = ref(0.0, 0.3, target)
    assert np.allclose(p0[:, :2], ends0[:, :2]) and np.allclose(v0[:, :2], 0)


def test_push_limit_plot(tmp_path):
    pytest.importorskip("matplotlib")
    from stlc.sim.plots import plot_push_limits

    res = [{"planner": pl, "phase": 0.25, "direction_deg": d, "max_force_N": 100.0 + d / 10, "impulse_Ns": 10 + d / 100}
           for pl in ("alip", "stl-mpc") for d in range(0, 360, 30)]
    out = plot_push_limits(res, str(tmp_path / "spider.png"))
    assert (tmp_path / "spider.png").stat().st_size > 1000 and out.endswith("spider.png")
