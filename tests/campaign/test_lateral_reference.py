"""The Cassie STL-MPC's signed lateral keyframe reference (``MpcConfig.lateral_ref = "velocity"``,
stlc.sim.planner.StlMpcPlanner's Cassie default): a tuning trial whose walk drifted sideways off the
treadmill with the sign-blind orbital-energy reference recovers with it (docs/results/campaign.md,
session 12). The campaign's own run, settings and verdict; a tuning cell (phase 0.1), not a campaign
cell. Besides the verdicts, the mechanism: the sign of the lateral CoM velocity at each touchdown."""
import copy

import numpy as np
import pytest

from stlc.campaign.settings import load_settings, model_settings

pytestmark = pytest.mark.slow


def _walk(view, lateral_ref, swing_speed=None):
    """(verdict, stance * v_y right after each touchdown from the second after the push on, the
    stance feet's y over the same touchdowns). ``swing_speed``: StlMpcPlanner's, else its default."""
    from stlc.campaign.cassie import cassie_run
    from stlc.campaign.trials import loco_doc
    from stlc.sim.limits import judge_run

    v = copy.deepcopy(view)
    v["series"]["stl-mpc"]["mpc"] = {"lateral_ref": lateral_ref,
                                     **({} if swing_speed is None else {"swing_speed": swing_speed})}
    r, gait = cassie_run(v, f"test-lateral-{lateral_ref}-{swing_speed}", "stl-mpc", 60.0, 0.1, 75.0)
    verdict = judge_run(r, loco_doc(v, gait.w, dict(v["model_settings"]["region"])), 0.1)
    t = np.asarray(r.trace["time"])
    after = [s for s in r.steps if s["time"] >= r.push_time][1:]
    idx = [int(np.searchsorted(t, s["time"])) + 1 for s in after]
    idx = [i for i in idx if i < len(t)]
    toward = np.asarray(r.trace["stance"])[idx] * np.asarray(r.trace["com_vy"])[idx]
    return verdict, toward, np.array([s["y"] for s in after])


@pytest.mark.parametrize("swing_speed", [None, 2.5])
def test_the_75_N_push_that_drifted_off_the_treadmill_is_recovered(model, swing_speed):
    view = model_settings(load_settings(), "cassie")
    verdict, toward, feet_y = _walk(view, "velocity", swing_speed)
    assert verdict.success, verdict.reason
    # every touchdown after the first one past the push: the CoM moves towards the new stance foot,
    # and the feet stay well inside the treadmill (its edge is at |y| = 0.6 m; at most 0.404 m with
    # session 18's MPC, below 0.4 m before)
    assert len(toward) >= 4 and np.all(toward > 0), toward
    assert np.all(np.abs(feet_y) < 0.45), feet_y
    if swing_speed is None:
        # with the 3.5 m/s swing model (session 16) this push is recovered with either reference;
        # the comparison that chose the signed one (session 12) had the 2.5 m/s swing: the case below
        return
    # with the orbital energy the walk fails. How depends on the spec and on the CPU, as the MPC's
    # roundoff does (docs/results/campaign.md, sessions 14-15). Before phi_keyframe had its lateral
    # atoms, some touchdowns had the CoM moving away from the new stance foot and the walk drifted
    # sideways: on a 2.0 GHz Xeon a foothold left the treadmill (|y| > 0.6 m against < 0.4 m with the
    # signed reference: > 1.5x the drift), on an AMD EPYC it did not walk on inside the region (0.38 m
    # against 0.18 m: 2.0x). With the atoms it falls within two steps of the push (AMD EPYC: pelvis
    # tilt 44 deg, 0.68 s after it); session 12 saw this reference fall unpushed with the atoms.
    verdict, toward_e, feet_e = _walk(view, "energy", swing_speed)
    assert not verdict.success, verdict.reason
    if len(toward_e) >= 2:  # it walked on after the push: then the failure is the drift
        assert np.sum(toward_e < 0) >= 2, toward_e
        assert np.max(np.abs(feet_e)) > 1.5 * np.max(np.abs(feet_y)), (feet_e, feet_y)
    else:
        assert verdict.reason.startswith(("fall", "pelvis")), verdict.reason
