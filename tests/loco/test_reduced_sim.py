"""The reduced-order closed loop: trace contract, exact push response, recovery verdicts."""

import math

import numpy as np
import pytest

from stlc.loco.alip import AlipFootPlacement
from stlc.loco.reduced_sim import SIGNALS, Push, evaluate_recovery, simulate


def test_trace_has_every_signal_on_a_uniform_grid(gait):
    r = simulate(AlipFootPlacement(gait), gait, None, steps_after_push=4)
    tr = r.trace
    assert set(tr.signals) == set(SIGNALS) | {"swing_z"}
    assert np.allclose(np.diff(tr.time), tr.dt)
    assert all(len(v) == len(tr) for v in tr.signals.values())
    # keyframe = 1 exactly at the first sample after each touchdown (and at t = 0)
    kf = tr.keyframe_indices()
    assert kf[0] == 0 and len(kf) == len(r.touchdown_times) + 1
    for k, td in zip(kf[1:], r.touchdown_times):
        assert tr.time[k - 1] < td <= tr.time[k] + 1e-12
    # sigma is invariant within an unpushed LIPM step
    for a, b in zip(kf[:-1], kf[1:]):
        assert np.ptp(tr.signals["sigma_x"][a:b]) < 1e-9
        assert np.ptp(tr.signals["sigma_y"][a:b]) < 1e-9
    # the nominal ALIP gait stays on its orbit: 0.35 s steps
    np.testing.assert_allclose(np.diff(r.touchdown_times), gait.T, atol=1e-9)


def test_swing_height_is_the_mpc_swing_profile_at_the_steps_progress(gait):
    """swing_z = 16 h s^2 (1 - s)^2, h = MpcConfig.swing_height, s = t_step / (t_step + t_remaining):
    the unpushed ALIP gait steps every T = 0.35 s exactly, so s = t_step / T; by hand, at s = 0.2
    (t_step = 0.07 s) 16 * 0.09 * 0.04 * 0.64 = 0.036864 m, at mid-step (0.175 s) the apex 0.09 m, and
    0 at every keyframe (the sample right after a touchdown)."""
    from stlc.loco.mpc_config import MpcConfig
    from stlc.loco.reduced_sim import SWING_HEIGHT

    assert SWING_HEIGHT == MpcConfig().swing_height == 0.09
    r = simulate(AlipFootPlacement(gait), gait, None, steps_after_push=4)
    tr = r.trace.signals
    z, ts = tr["swing_z"], tr["t_step"]
    for t_step, expect in ((0.07, 0.036864), (0.175, 0.09), (0.28, 0.036864)):
        at = np.isclose(ts, t_step, atol=1e-9)
        assert at.sum() >= 4 and np.allclose(z[at], expect, atol=1e-12), t_step
    assert np.all(z[r.trace.keyframe_indices()] == 0.0)
    assert 0.0 <= z.min() and z.max() == pytest.approx(0.09)


def test_push_changes_the_velocity_by_the_pendulum_response(gait):
    """Within one stance the CoM is linear in the push: the difference between a pushed and an
    unpushed walk at the end of the push is a sinh(w d) / w in velocity (a = F / m)."""
    push = Push(100.0, 90.0, phase=0.2, duration=0.1)
    a = np.array([0.0, push.force / gait.mass])
    r0 = simulate(AlipFootPlacement(gait), gait, None, steps_after_push=3)
    r1 = simulate(AlipFootPlacement(gait), gait, push, steps_after_push=3)
    t0, t1 = r1.push_window
    assert t0 == pytest.approx(2 * gait.T + 0.2 * gait.T)
    k = int(round(t1 / r1.trace.dt))
    dv = np.array([r1.trace.signals["com_vx"][k] - r0.trace.signals["com_vx"][k],
                   r1.trace.signals["com_vy"][k] - r0.trace.signals["com_vy"][k]])
    np.testing.assert_allclose(dv, a * math.sinh(gait.w * push.duration) / gait.w, atol=1e-9)
    assert push.impulse == pytest.approx(10.0)


def test_unpushed_and_small_push_recover(gait, doc):
    for push in (None, Push(30.0, 0.0, 0.25)):
        v = evaluate_recovery(simulate(AlipFootPlacement(gait), gait, push), doc)
        assert v.success, v.reason


def test_huge_push_is_a_fall(gait, doc):
    r = simulate(AlipFootPlacement(gait), gait, Push(2000.0, 0.0, 0.25))
    assert r.fallen and "fall" in r.reason
    assert not evaluate_recovery(r, doc).success
    assert np.allclose(np.diff(r.trace.time), r.trace.dt)


def test_inward_push_defeats_alip_within_two_steps(gait, doc):
    """A left push during a left stance needs a crossed step or a wide second step: ALIP, which
    never crosses, is not back in the region within two steps at 150 N x 0.1 s."""
    v = evaluate_recovery(simulate(AlipFootPlacement(gait), gait, Push(150.0, 90.0, 0.25)), doc)
    assert not v.success
    assert max(v.riem_at_keyframes[:2]) < 0


@pytest.mark.parametrize("text, msg", [("1", "expects"), ("1,x", "numbers"), ("1,0,1.5", "phase"),
                                       ("1,0,0.2,0", "duration"), ("-5,0", "force"), ("nan,0", "finite")])
def test_push_parse_errors(text, msg):
    with pytest.raises(ValueError, match=msg):
        Push.parse(text)


def test_push_parse_defaults():
    p = Push.parse("120, 270")
    assert (p.force, p.direction_deg, p.phase, p.duration) == (120.0, 270.0, 0.0, 0.1)
