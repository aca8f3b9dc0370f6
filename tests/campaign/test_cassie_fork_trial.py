"""The Cassie campaign's trial runs from one warm-up per series (stlc.sim.fork.PushFork): its verdict
and trace equal a full simulation's (cassie_run), and the warm-up is simulated once per worker."""
import copy

import numpy as np
import pytest

from stlc.campaign.settings import load_settings, model_settings

pytestmark = pytest.mark.slow


@pytest.fixture(scope="module")
def view(model):
    v = copy.deepcopy(model_settings(load_settings(), "cassie"))
    v["model_settings"].update(after=0.6, walk_after=2.0)   # a short walk: the same code path
    return v


def test_forked_trial_equals_the_full_run(view):
    from stlc.campaign import cassie as C
    from stlc.campaign.trials import loco_doc
    from stlc.sim.limits import judge_run

    digest = "test-fork-trial"
    verdicts = []
    for force, direction, phase in ((150.0, 90.0, 0.25), (40.0, 180.0, 0.5)):
        verdict, extra = C.cassie_trial(view, digest, "alip", direction, phase, force)
        full, gait = C.cassie_run(view, digest, "alip", direction, phase, force)
        ref = judge_run(full, loco_doc(view, gait.w, dict(view["model_settings"]["region"])), 0.1)
        assert verdict.success == ref.success
        forked = C.cassie_fork(view, digest, "alip").run(full.config.push)
        for k in full.trace:
            np.testing.assert_array_equal(forked.trace[k], full.trace[k], err_msg=k)
        if ref.success:   # never stopped early: the whole walk, the same verdict
            assert np.isnan(extra["stopped_at"]) and verdict.reason == ref.reason
            assert verdict.rho_loco_after_push == ref.rho_loco_after_push and verdict.rho_legs == ref.rho_legs
            assert extra["sim_time"] == full.sim_time and extra["steps"] == len(full.steps)
        else:             # stopped at a sure failure that the full walk has too
            assert extra["stopped_at"] < full.sim_time and extra["sim_time"] < full.sim_time
            why = verdict.reason
            full_has = {"leg-leg": full.leg_contacts > 0, "upright": ref.rho_upright < 0, "no_leg_contact": ref.rho_legs < 0,
                        "treadmill": ref.rho_foot < 0, "keyframe not back": max(ref.riem_at_keyframes[:2]) < 0}
            assert [k for k in full_has if k in why] and all(full_has[k] for k in full_has if k in why), (why, full_has)
        verdicts.append(verdict.success)
    assert verdicts == [False, True]
    assert C.cassie_fork(view, digest, "alip") is C.cassie_fork(view, digest, "alip")   # one warm-up
