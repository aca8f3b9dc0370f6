"""The locomotion specs (specs/loco/*.stl) on hand-made traces, with hand-computed robustness."""

import numpy as np
import pytest

import stlc
from stlc.loco.reduced_sim import SIGNALS, default_spec_path

W = 3.3445
V_LO, V_HI, D_LO, D_HI, KF = 0.2, 0.8, 0.05, 0.2, 20.0


@pytest.fixture(scope="module")
def doc():
    return stlc.load(default_spec_path())


def _trace(n, **over):
    sig = {k: np.zeros(n) for k in SIGNALS}
    sig["pelvis_z"][:] = 1.0
    sig.update({k: np.asarray(v, dtype=float) for k, v in over.items()})
    return sig


def test_the_files_declare_the_simulators_signals(doc):
    assert set(doc.signals) == set(SIGNALS)
    for name in ("phi_foot", "phi_keyframe", "phi_riem", "phi_loco"):
        assert name in doc.all_specs


def test_phi_foot_is_the_distance_to_the_treadmill_edges(doc):
    sig = _trace(3, foot_x=[0.0, 1.0, 29.5], foot_y=[0.1, -0.5, 0.7])
    rho = doc.robustness("phi_foot", sig, 0.01)
    # min over x in [-2, 30], y in [-0.6, 0.6]: sample 0: 0.6 - 0.1; sample 1: -0.5 + 0.6; sample 2: 0.6 - 0.7
    np.testing.assert_allclose(rho, [0.5, 0.1, -0.1], atol=1e-12)


def test_phi_riem_margins_by_hand(doc):
    v, d = 0.5, 0.12
    sig = _trace(1, sigma_x=[v**2], sigma_y=[-(W * d) ** 2])
    expect = min((v**2 - V_LO**2) / (2 * V_LO), (V_HI**2 - v**2) / (2 * V_HI),
                 (W**2 * d**2 - W**2 * D_LO**2) / (2 * W * D_LO), (W**2 * D_HI**2 - W**2 * d**2) / (2 * W * D_HI))
    assert doc.robustness("phi_riem", sig, 0.01)[0] == pytest.approx(expect, rel=1e-12)
    # to first order the margins are velocity differences: (v^2 - v_lo^2)/(2 v_lo) ~ v - v_lo
    sig = _trace(1, sigma_x=[(V_LO + 1e-4) ** 2], sigma_y=[-(W * 0.12) ** 2])
    assert doc.robustness("phi_riem", sig, 0.01)[0] == pytest.approx(1e-4, rel=1e-3)


def test_phi_keyframe_needs_the_flag_and_an_apex_ahead(doc):
    # sample 0: keyframe, CoM 0.1 behind the foot moving forward; 1: not a keyframe;
    # 2: keyframe but the CoM is already past the foot (no apex in this step)
    # (a left stance whose CoM moves towards the foot sideways: the lateral atoms, W 0.15 and 0.4, do not bind)
    lateral = {"stance": [1, 1, 1], "foot_y": [0.15] * 3, "com_vy": [0.4] * 3}
    sig = _trace(3, keyframe=[1, 0, 1], foot_x=[0.3, 0.3, 0.3], com_x=[0.2, 0.2, 0.35], com_vx=[0.6, 0.6, 0.6], **lateral)
    rho = doc.robustness("phi_keyframe", sig, 0.01)
    np.testing.assert_allclose(rho, [min(KF / 2, W * 0.1, 0.6), -KF / 2, W * -0.05], atol=1e-12)


def test_phi_keyframe_needs_the_lateral_apex_ahead_on_the_stance_side(doc):
    # four keyframes, sagittally fine (CoM 0.2 behind the foot at 0.8 m/s: W 0.2 = 0.67, 0.8):
    # 0: left stance, the foot 0.15 left of the CoM, the CoM moving left at 0.25 m/s -> 0.25
    # 1: left stance, the CoM still moving right (away from the foot) at 0.1 m/s  -> -0.1
    # 2: right stance, the foot 0.15 right of the CoM, the CoM moving right at 0.2 -> 0.2
    # 3: right stance on a crossed foot, 0.02 m left of the CoM                   -> -W 0.02
    sig = _trace(4, keyframe=[1] * 4, foot_x=[0.3] * 4, com_x=[0.1] * 4, com_vx=[0.8] * 4,
                 stance=[1, 1, -1, -1], foot_y=[0.15, 0.15, -0.1, 0.02], com_y=[0, 0, 0.05, 0],
                 com_vy=[0.25, -0.1, -0.2, -0.3])
    rho = doc.robustness("phi_keyframe", sig, 0.01)
    np.testing.assert_allclose(rho, [0.25, -0.1, 0.2, -W * 0.02], atol=1e-12)


def test_phi_loco_takes_the_best_keyframe_and_the_worst_foothold(doc):
    n = 4
    # (each stance foot on its own side of the CoM, the CoM moving towards it: the lateral atoms hold)
    sig = _trace(n, keyframe=[0, 1, 0, 1], foot_x=[0, 0.3, 0.3, 0.6], foot_y=[0.15, -0.15, -0.15, 0.5],
                 stance=[1, -1, -1, 1], com_vy=[0.3, -0.3, -0.3, 0.3],
                 com_x=[0.1, 0.2, 0.35, 0.5], com_vx=[0.5] * 4,
                 sigma_x=[0.25, 0.3, 0.3, 0.09], sigma_y=[-(W * 0.12) ** 2] * 4)
    riem = doc.robustness("phi_riem", sig, 1.0)
    kf = doc.robustness("phi_keyframe", sig, 1.0)
    step = np.minimum(riem, kf)
    expect = min(0.6 - 0.5, max(step))
    assert doc.robustness("phi_loco", sig, 1.0)[0] == pytest.approx(expect, rel=1e-12)
    # the same trace with the params overridden: a narrower treadmill makes the last foothold fail
    narrow = stlc.load(default_spec_path(), params={"tm_y_hi": 0.4})
    assert narrow.robustness("phi_loco", sig, 1.0)[0] == pytest.approx(0.4 - 0.5, rel=1e-12)
