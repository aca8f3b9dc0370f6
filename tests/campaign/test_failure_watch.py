"""FailureWatch (stlc.loco.limits): fed a trace in pieces, it names a sure failure at the first piece
that holds one and never before, and judge_recovery on the trace cut there gives that failure."""
import numpy as np
import pytest

from stlc.loco.limits import FailureWatch, judge_recovery
from stlc.loco.spec import load_loco_spec

DT = 0.01


@pytest.fixture(scope="module")
def doc():
    return load_loco_spec(path="specs/loco/recovery.stl")


def _walk(doc, n=400):
    """A made-up steady walk that satisfies every always-clause: feet 0.3 m apart on the treadmill,
    the pelvis level at 1 m, the swing foot 5 cm up beside the stance foot, a touchdown every 35
    samples whose keyframe state lies in the region (sigma_x = 0.25, sigma_y = -w^2 0.1^2)."""
    w = doc.params["w"]
    t = np.arange(n) * DT
    k = np.arange(n)
    side = np.where((k // 35) % 2 == 0, 1.0, -1.0)
    sig = {"time": t, "com_x": 0.6 * t, "com_y": np.zeros(n), "com_vx": np.full(n, 0.5), "com_vy": np.zeros(n),
           "foot_x": 0.6 * t + 0.05, "foot_y": 0.15 * side, "stance": side, "swing_x": 0.6 * t + 0.1,
           "swing_y": -0.15 * side, "swing_z": np.full(n, 0.05), "t_step": (k % 35) * DT,
           "keyframe": (k % 35 == 0).astype(float), "sigma_x": np.full(n, 0.25),
           "sigma_y": np.full(n, -(w * 0.1) ** 2), "pelvis_z": np.full(n, 1.0), "pelvis_tilt": np.zeros(n)}
    missing = set(doc.signals) - set(sig)
    assert not missing, missing
    return sig


def _feed(doc, sig, push_end, piece=50):
    """(the first piece's end index whose update named a failure, its reason) or (None, "")."""
    watch = FailureWatch(doc, DT)
    n = len(sig["time"])
    for a in range(0, n, piece):
        b = min(a + piece, n)
        why = watch.update(sig["time"][a:b], {s: sig[s][a:b] for s in doc.signals}, push_end)
        if why:
            return b, why
    return None, ""


def _judge(doc, sig, end, push_end):
    cut = {s: sig[s][:end] for s in doc.signals}
    return judge_recovery(sig["time"][:end], cut, DT, doc, push_end)


def test_a_clean_walk_is_never_stopped(doc):
    sig = _walk(doc)
    assert _feed(doc, sig, push_end=1.0) == (None, "")
    assert _judge(doc, sig, len(sig["time"]), 1.0).success


@pytest.mark.parametrize("clause", ["treadmill", "upright"])
def test_an_always_clause_stops_at_its_first_violating_piece(doc, clause):
    sig = _walk(doc)
    k = 237
    if clause == "treadmill":
        sig["foot_y"] = sig["foot_y"].copy()
        sig["foot_y"][k] = doc.params["tm_y_hi"] + 0.05
    else:
        sig["pelvis_tilt"] = sig["pelvis_tilt"].copy()
        sig["pelvis_tilt"][k] = doc.params["tilt_max"] + 0.2
    end, why = _feed(doc, sig, push_end=1.0)
    assert end == 250   # the piece [200, 250) holds sample 237
    verdict = _judge(doc, sig, end, 1.0)
    expect = {"treadmill": ("a foothold left the treadmill", "a foothold left the treadmill"),
              "upright": ("phi_upright violated", "did not stay upright")}[clause]
    assert why.startswith(expect[0]) and not verdict.success and verdict.reason.startswith(expect[1])
    # the full trace fails too, for the same clause
    assert not _judge(doc, sig, len(sig["time"]), 1.0).success


def test_two_keyframes_outside_the_region_after_the_push_stop_the_walk(doc):
    sig = _walk(doc)
    sig["sigma_x"] = sig["sigma_x"].copy()
    sig["sigma_x"][105:] = 0.9 ** 2 + 0.1    # apex speed above v_hi from t = 1.05 s on
    # keyframes at samples 140 and 175 are the first two after the push's end (1.3 s)
    end, why = _feed(doc, sig, push_end=1.3, piece=10)
    assert end == 180 and "keyframe not back" in why
    verdict = _judge(doc, sig, end, 1.3)
    assert not verdict.success and verdict.reason.startswith("keyframe not back in the region within 2 steps")
    # with the push not over, no keyframe counts
    assert _feed(doc, sig, push_end=None, piece=10)[0] is None
