"""The Cassie STL-MPC's signed lateral keyframe reference (``MpcConfig.lateral_ref = "velocity"``,
stlc.sim.planner.StlMpcPlanner's Cassie default): a tuning trial whose walk drifted sideways off the
treadmill with the sign-blind orbital-energy reference recovers with it (docs/results/campaign.md,
session 12). The campaign's own trial and settings; a tuning cell (phase 0.1), not a campaign cell."""
import copy

import pytest

from stlc.campaign.settings import load_settings, model_settings

pytestmark = pytest.mark.slow


def test_the_75_N_push_that_drifted_off_the_treadmill_is_recovered(model):
    from stlc.campaign.cassie import cassie_trial

    view = model_settings(load_settings(), "cassie")
    verdict, _ = cassie_trial(view, "test-lateral-velocity", "stl-mpc", 60.0, 0.1, 75.0)
    assert verdict.success, verdict.reason
    energy = copy.deepcopy(view)
    energy["series"]["stl-mpc"]["mpc"] = {"lateral_ref": "energy"}
    verdict, _ = cassie_trial(energy, "test-lateral-energy", "stl-mpc", 60.0, 0.1, 75.0)
    assert not verdict.success and "treadmill" in verdict.reason, verdict.reason
