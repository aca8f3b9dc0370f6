"""The loco controllers behind the simulator's Planner protocol (stlc/loco/planning.py)."""

import numpy as np
import pytest

from stlc.loco.alip import AlipFootPlacement, alip_foothold, clip_foothold
from stlc.loco.lipm import Gait, periodic_touchdown_state
from stlc.loco.planning import LocoPlanner, Planner
from stlc.loco.state import ReducedState


def _sim_state(gait, t_in_step=0.1):
    x0 = periodic_touchdown_state(gait, +1)
    foot = np.array([1.0, 0.15])
    return ReducedState.from_world(t=5.0, com_pos=np.array([*(foot + x0[0:2]), gait.H]),
                                   com_vel=np.array([*x0[2:4], 0.0]), stance_foot=foot, stance_side=1,
                                   t_in_step=t_in_step, swing_foot=foot + x0[4:6])


def test_world_state_is_stored_in_the_stance_foot_frame():
    g = Gait()
    s = _sim_state(g)
    x0 = periodic_touchdown_state(g, +1)
    np.testing.assert_allclose(s.x6, x0, atol=1e-15)
    assert s.side == s.stance_side == 1 and s.t_step == s.t_in_step == 0.1 and s.t == 5.0
    assert s.com_z == pytest.approx(g.H)
    np.testing.assert_allclose(s.com_pos, np.array([1.0, 0.15]) + x0[0:2])
    np.testing.assert_allclose(s.swing_foot, np.array([1.0, 0.15]) + x0[4:6])


def test_the_sim_planner_module_shares_the_loco_vocabulary():
    planner = pytest.importorskip("stlc.sim.planner")
    import stlc.sim.run as run
    from stlc.loco import planning, push, state

    assert planner.ReducedState is state.ReducedState and planner.Plan is planning.Plan
    assert planner.Planner is planning.Planner and run.Push is push.Push
    assert issubclass(planner.StlMpcPlanner, LocoPlanner)


def test_alip_through_the_planner_protocol():
    g = Gait()
    p = LocoPlanner(AlipFootPlacement(g), g, rate_hz=30.0)
    assert isinstance(p, Planner)
    s = _sim_state(g, 0.1)
    plan = p.plan(s, 5.0)
    expect = s.foot + clip_foothold(alip_foothold(s.p, s.v, g.T - 0.1, 1, g), 1, g, allow_cross=False)
    np.testing.assert_allclose(plan.footholds[0], expect, atol=1e-12)
    assert plan.step_durations[0] == pytest.approx(g.T)      # measured from the touchdown
    assert plan.touchdown_time(0.1) == pytest.approx(5.0 - 0.1 + g.T)
    assert plan.footholds.shape == (3, 2) and plan.stance_side == 1
    assert plan.swing_path is None     # one swing velocity: the straight line
    # alternating sides: right, left, right
    assert plan.footholds[1, 1] > plan.footholds[0, 1] > plan.footholds[1, 1] - 2 * g.width
    assert plan.footholds[2, 1] < plan.footholds[1, 1]
    nxt = plan.next_step()
    assert nxt.stance_side == -1 and np.allclose(nxt.footholds, plan.footholds[1:])
