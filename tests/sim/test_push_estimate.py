"""The push estimate on Cassie (``StlMpcPlanner``'s ``disturbance_accel``, the campaign's
``[estimate.cassie] threshold``, which ALIP + estimate reads too): above the model residual of unpushed
walking, below the acceleration of the pushes that the campaign's limits are made of."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stlc.campaign.settings import load_settings
from stlc.loco.push import Push
from stlc.sim.config import SimConfig
from stlc.sim.run import simulate


def test_the_planner_and_the_campaign_read_one_cassie_estimate():
    from stlc.sim.planner import StlMpcPlanner

    est = load_settings()["estimate"]["cassie"]
    cfg = StlMpcPlanner(speed=0.6, codegen=False).mpc.cfg
    assert (cfg.disturbance_accel, cfg.disturbance_settle, cfg.push_persist) == \
        (est["threshold"], est["settle"], est["persist"])


@pytest.mark.slow
def test_the_cassie_estimate_sees_a_75_N_push_and_nothing_unpushed(model):
    """The independent numbers: a 75 N push accelerates Cassie (its mass from MuJoCo's model, ~33 kg) by
    ~2.3 m/s^2, above the 2 m/s^2 threshold (and below session 18's 3, which missed it: on the tuning
    cell 240 deg, phase 0.6, the MPC then planned its recovery for the push's third step, one after
    the verdict's last); unpushed, nothing is taken for a push."""
    from stlc.sim.planner import StlMpcPlanner

    mass = float(np.sum(model.body_mass))
    threshold = load_settings()["estimate"]["cassie"]["threshold"]
    assert 30.0 < mass < 36.0 and 75.0 / mass > threshold
    cfg = SimConfig(planner="stl-mpc", speed=0.6, duration=4.0, planner_latency=0.033, check_spec=False)
    quiet = simulate(cfg, planner=StlMpcPlanner(speed=0.6), model=model)
    assert not quiet.fell and quiet.planner_stats["ticks"] > 100
    assert quiet.planner_stats["disturbed"] == 0
    push = Push(75.0, 240.0, 0.6, 0.1, after=2.0)
    pushed = simulate(dataclasses.replace(cfg, push=push), planner=StlMpcPlanner(speed=0.6), model=model)
    assert pushed.push_time is not None and not pushed.fell
    assert pushed.planner_stats["disturbed"] >= 1
