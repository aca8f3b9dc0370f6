"""The planner in its own process (stlc.sim.planner_process): the same plans as in-process, in order,
errors raised in the parent, stale requests discarded, the child gone after close."""
from __future__ import annotations

import time

import numpy as np
import pytest

from stlc.sim.planner_process import PlannerProcess, can_fork

pytestmark = pytest.mark.skipif(not can_fork(), reason="no fork start method here (or a daemonic process)")


class Counter:
    """A planner whose plan is the number of calls so far and its arguments (state carried in the child)."""

    rate_hz = 30.0

    def __init__(self):
        self.calls = 0
        self.speed = (0.0, 0.0)

    def plan(self, state, t):
        self.calls += 1
        if state == "boom":
            raise ValueError("bad state")
        time.sleep(0.002)
        return (self.calls, state, t, self.speed)

    @property
    def stats(self):
        return {"calls": self.calls}


def test_requests_are_served_in_order_with_the_childs_state():
    pp = PlannerProcess(Counter())
    try:
        ids = [pp.submit(f"s{i}", 0.1 * i, speed=(0.5, 0.0) if i == 2 else None) for i in range(4)]
        # asked out of order: each answer is its own request's, made in submission order
        assert pp.result(ids[3])[0] == (4, "s3", pytest.approx(0.3), (0.5, 0.0))
        assert pp.result(ids[0])[0] == (1, "s0", 0.0, (0.0, 0.0))
        pp.discard(ids[1])
        assert pp.result(ids[2])[0][:2] == (3, "s2")
        assert len(pp.times) == 4 and all(t >= 0.002 for t in pp.times)
        assert pp.stats() == {"calls": 4}
    finally:
        pp.close()
    assert not pp._proc.is_alive()


def test_a_planner_error_is_raised_in_the_parent_and_the_child_goes_on():
    pp = PlannerProcess(Counter())
    try:
        bad = pp.submit("boom", 0.0)
        good = pp.submit("ok", 0.0)
        with pytest.raises(ValueError, match="bad state"):
            pp.result(bad)
        assert pp.result(good)[0][:2] == (2, "ok")
    finally:
        pp.close()


def test_a_dead_child_is_an_error_not_a_hang():
    pp = PlannerProcess(Counter())
    pp._proc.terminate()
    pp._proc.join()
    with pytest.raises(RuntimeError, match="planner process ended"):
        pp.result(pp.submit("x", 0.0))
    pp.close()


def test_planner_process_same_run(model):
    """A 1 s ALIP walk with a 33 ms latency: the trace with the planner in a child process equals the
    in-process one sample by sample (the same plans, applied at the same ticks)."""
    from stlc.sim.config import SimConfig
    from stlc.sim.run import simulate

    runs = [simulate(SimConfig(planner="alip", speed=0.6, duration=1.0, planner_latency=0.033, planner_process=p,
                               check_spec=False), model=model) for p in (False, True)]
    a, b = runs[0].trace, runs[1].trace
    assert len(a["time"]) == len(b["time"]) > 50
    for k in a:
        np.testing.assert_array_equal(a[k], b[k], err_msg=k)
    assert len(runs[0].timing["planner_s"]) == len(runs[1].timing["planner_s"]) > 20
    assert runs[0].steps == runs[1].steps
