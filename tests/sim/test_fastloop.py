"""The walking kernel (stlc.sim.fastloop) computes what the Python ticks compute, bit for bit.

``model`` fixture of tests/conftest.py (skipped with the reason when it cannot be loaded).
"""
import numpy as np
import pytest

from stlc.sim.loop import ClosedLoop
from stlc.sim.run import Push, SimConfig


def _run(model, fast: bool, stop_every=None, **cfg):
    loop = ClosedLoop(SimConfig(planner="alip", speed=0.6, check_spec=False, **cfg), model=model)
    loop.fast = fast
    states = []

    def stop(lp):
        states.append(np.concatenate((lp.d.qpos, lp.d.qvel, lp.d.ctrl)))
        return False

    r = loop.run(stop=stop, stop_every=stop_every) if stop_every else loop.run()
    return loop, r, states


@pytest.mark.parametrize("cfg", [dict(duration=1.2, planner_latency=0.033),
                                 dict(duration=1.2, push=Push(120.0, 90.0, 0.25, 0.1, after=0.3))])
def test_kernel_ticks_equal_python_ticks(model, cfg):
    from stlc.sim.fastloop import walk_kernel

    probe = ClosedLoop(SimConfig(planner="alip", speed=0.6, duration=0.1, check_spec=False), model=model)
    if walk_kernel(probe) is None:
        pytest.skip("no walking kernel here (no C compiler or no compiled passivity controller)")
    slow, r_slow, s_slow = _run(model, False, stop_every=7, **cfg)
    fast, r_fast, s_fast = _run(model, True, stop_every=7, **cfg)
    assert len(s_slow) == len(s_fast) and all(np.array_equal(a, b) for a, b in zip(s_slow, s_fast))
    for k, col in r_slow.trace.items():
        assert np.array_equal(col, r_fast.trace[k]), k
    assert r_slow.steps == r_fast.steps and r_slow.fell == r_fast.fell
    assert fast.wbc._tick == slow.wbc._tick and np.array_equal(fast.wbc._st, slow.wbc._st)
    # without a stop callback the kernel runs up to the fall check / trace ticks: the same end state
    _, r_free, _ = _run(model, True, **cfg)
    assert np.array_equal(r_free.trace["com_x"], r_slow.trace["com_x"]) and r_free.steps == r_slow.steps
