"""Many pushes from one warm-up (stlc.sim.fork.PushFork): every forked run equals the full simulation
with the same push sample by sample (the second implementation is simulate() itself)."""
from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from stlc.loco.push import Push
from stlc.sim.config import SimConfig
from stlc.sim.fork import PushFork
from stlc.sim.run import simulate


def _same_run(a, b):
    assert a.trace.keys() == b.trace.keys()
    assert len(a.trace["time"]) == len(b.trace["time"]) > 100
    for k in a.trace:
        np.testing.assert_array_equal(a.trace[k], b.trace[k], err_msg=k)
    assert a.steps == b.steps
    assert (a.fell, a.fall_time, a.fall_reason, a.push_time, a.leg_contacts) == \
        (b.fell, b.fall_time, b.fall_reason, b.push_time, b.leg_contacts)


@pytest.mark.parametrize("bad, why", [
    ({"planner_latency": "measured"}, "fixed planner_latency"),
    ({"planner_process": True}, "in this process"),
    ({"record_frames": lambda m, d: None}, "in this process"),
])
def test_what_cannot_be_forked_is_refused(bad, why):
    cfg = SimConfig(**{"planner": "alip", "speed": 0.6, "duration": 2.0, "planner_latency": 0.033, **bad})
    with pytest.raises(ValueError, match=why):
        PushFork(cfg, after=1.0)
    with pytest.raises(ValueError, match="after > 0"):
        PushFork(SimConfig(planner="alip"), after=0.0)


def test_forked_pushes_equal_full_runs(model):
    """ALIP at 0.6 m/s with the robot's 33 ms planner latency: a push that topples Cassie and one it
    walks through, in other directions and phases, each equal to its full run; the warm-up ends at the
    touchdown of the first left stance 0.6 s into walking, before any push acts."""
    cfg = SimConfig(planner="alip", speed=0.6, duration=1.8, planner_latency=0.033, check_spec=False)
    fork = PushFork(cfg, model=model, after=0.6)
    assert not fork.ended and fork.loop.push_time is None and fork.loop.steps
    assert fork.loop.t_td - fork.loop.walk_start >= 0.6
    falls = []
    for push in (Push(150.0, 90.0, 0.25, 0.1, after=0.6), Push(60.0, 200.0, 0.6, 0.1, after=0.6)):
        full = simulate(dataclasses.replace(cfg, push=push), model=model)
        forked = fork.run(push)
        _same_run(full, forked)
        assert forked.push_time > fork.loop.d.time
        falls.append(forked.fell)
    assert falls == [True, False]
    with pytest.raises(ValueError, match="0.6 s into walking"):
        fork.run(Push(60.0, 0.0, 0.5, 0.1, after=1.0))


@pytest.mark.slow
def test_forked_stl_mpc_push_equals_its_full_run(model):
    """The campaign's case: the STL-MPC (learned clearance, its warm start, push estimator and the
    plans in flight all in the copied state) pushed after the fork equals its full run."""
    from stlc.sim.planner import StlMpcPlanner

    planner = StlMpcPlanner(speed=0.6)
    cfg = SimConfig(planner="stl-mpc", speed=0.6, duration=1.6, planner_latency=0.033, check_spec=False)
    push = Push(120.0, 60.0, 0.25, 0.1, after=0.5)
    fork = PushFork(cfg, planner=planner, model=model, after=0.5)
    _same_run(simulate(dataclasses.replace(cfg, push=push), planner=planner, model=model), fork.run(push))
