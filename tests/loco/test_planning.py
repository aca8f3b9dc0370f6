"""The loco controllers behind the simulator's Planner protocol (stlc/sim/planner.py)."""

import numpy as np
import pytest

planner = pytest.importorskip("stlc.sim.planner")

from stlc.loco.alip import AlipFootPlacement, alip_foothold, clip_foothold  # noqa: E402
from stlc.loco.lipm import Gait, periodic_touchdown_state  # noqa: E402
from stlc.loco.planning import LocoPlanner, to_loco_state  # noqa: E402


def _sim_state(gait, t_in_step=0.1):
    x0 = periodic_touchdown_state(gait, +1)
    foot = np.array([1.0, 0.15])
    return planner.ReducedState(t=5.0, com_pos=np.array([*(foot + x0[0:2]), gait.H]),
                                com_vel=np.array([*x0[2:4], 0.0]), stance_foot=foot, stance_side=1,
                                t_in_step=t_in_step, swing_foot=foot + x0[4:6])


def test_state_conversion_is_the_stance_foot_frame():
    g = Gait()
    s = _sim_state(g)
    ls = to_loco_state(s, 5.0)
    x0 = periodic_touchdown_state(g, +1)
    np.testing.assert_allclose(ls.x6, x0, atol=1e-15)
    assert ls.side == 1 and ls.t_step == 0.1 and ls.t == 5.0


def test_alip_through_the_planner_protocol():
    g = Gait()
    p = LocoPlanner(AlipFootPlacement(g), g, rate_hz=30.0)
    assert isinstance(p, planner.Planner)
    s = _sim_state(g, 0.1)
    plan = p.plan(s, 5.0)
    ls = to_loco_state(s, 5.0)
    expect = ls.foot + clip_foothold(alip_foothold(ls.p, ls.v, g.T - 0.1, 1, g), 1, g, allow_cross=False)
    np.testing.assert_allclose(plan.footholds[0], expect, atol=1e-12)
    assert plan.step_durations[0] == pytest.approx(g.T)      # measured from the touchdown
    assert plan.touchdown_time(0.1) == pytest.approx(5.0 - 0.1 + g.T)
    assert plan.footholds.shape == (3, 2) and plan.stance_side == 1
    # alternating sides: right, left, right
    assert plan.footholds[1, 1] > plan.footholds[0, 1] > plan.footholds[1, 1] - 2 * g.width
    assert plan.footholds[2, 1] < plan.footholds[1, 1]
