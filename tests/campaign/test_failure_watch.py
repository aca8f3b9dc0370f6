"""FailureWatch (stlc.loco.limits): fed a trace in pieces, it names a sure failure at the first piece
that holds one and never before, and judge_recovery on the trace cut there gives that failure. And the
steps of a push (recovery_keyframes): the touchdowns after its start, read at its end when they came
under it -- on a made-up walk whose touchdowns and region margins are set by hand."""
import numpy as np
import pytest

from stlc.loco.limits import FailureWatch, judge_recovery, recovery_keyframes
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


def _feed(doc, sig, push, piece=50, watch=None):
    """(the first piece's end index whose update named a failure, its reason) or (None, "");
    ``push`` = (start, end) [s], given to the watch once the trace has reached the start."""
    watch = watch or FailureWatch(doc, DT)
    n = len(sig["time"])
    for a in range(0, n, piece):
        b = min(a + piece, n)
        started = push is not None and sig["time"][b - 1] >= push[0]
        why = watch.update(sig["time"][a:b], {s: sig[s][a:b] for s in doc.signals}, push if started else None)
        if why:
            return b, why
    return None, ""


def _judge(doc, sig, end, push):
    cut = {s: sig[s][:end] for s in doc.signals}
    return judge_recovery(sig["time"][:end], cut, DT, doc, push)


def test_a_clean_walk_is_never_stopped(doc):
    sig = _walk(doc)
    assert _feed(doc, sig, push=(0.9, 1.0)) == (None, "")
    assert _judge(doc, sig, len(sig["time"]), (0.9, 1.0)).success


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
    end, why = _feed(doc, sig, push=(0.9, 1.0))
    assert end == 250   # the piece [200, 250) holds sample 237
    verdict = _judge(doc, sig, end, (0.9, 1.0))
    expect = {"treadmill": ("a foothold left the treadmill", "a foothold left the treadmill"),
              "upright": ("phi_upright violated", "did not stay upright")}[clause]
    assert why.startswith(expect[0]) and not verdict.success and verdict.reason.startswith(expect[1])
    # the full trace fails too, for the same clause
    assert not _judge(doc, sig, len(sig["time"]), (0.9, 1.0)).success


def test_two_keyframes_outside_the_region_after_the_push_stop_the_walk(doc):
    sig = _walk(doc)
    sig["sigma_x"] = sig["sigma_x"].copy()
    sig["sigma_x"][105:] = 0.9 ** 2 + 0.1    # apex speed above v_hi from t = 1.05 s on
    # touchdowns at samples 140 and 175 are the first two after the push's start (1.2 s), both after
    # its end (1.3 s)
    end, why = _feed(doc, sig, push=(1.2, 1.3), piece=10)
    assert end == 180 and "keyframe not back" in why
    verdict = _judge(doc, sig, end, (1.2, 1.3))
    assert not verdict.success and verdict.reason.startswith("keyframe not back in the region within 2 steps")
    # with no push seen yet, no keyframe counts
    assert _feed(doc, sig, push=None, piece=10)[0] is None


# The made-up walk touches down at samples 0, 35, 70, 105, 140, 175, ... (every 0.35 s).
@pytest.mark.parametrize("push, steps", [
    ((1.00, 1.10), [110, 140, 175]),   # the touchdown at 1.05 s came under the push: read at its end
    ((1.00, 1.06), [106, 140, 175]),   # 10 ms before the end ...
    ((1.00, 1.04), [105, 140, 175]),   # ... or 10 ms after it: the same three steps, read 10 ms apart
    ((1.05, 1.15), [140, 175, 210]),   # phase 0: the touchdown at the push's start is not a step of it
    ((0.98, 1.08), [108, 140, 175]),
])
def test_the_steps_of_a_push_are_the_touchdowns_after_its_start(doc, push, steps):
    sig = _walk(doc)
    got, pending = recovery_keyframes(sig["time"], sig, push)
    assert got[:3] == steps and not pending
    # no push: every touchdown, where it is
    assert recovery_keyframes(sig["time"], sig, (np.nan, np.nan))[0][:3] == [0, 35, 70]


def test_at_phase_0_the_touchdown_the_push_starts_at_is_not_a_step(doc):
    """As on Cassie: the touchdown at 1.05 s is recorded one sample later (keyframe at 1.06 s, t_step
    0.01 s) and the push starts at the touchdown; the keyframe sample is after the push's start, the
    touchdown is not. A touchdown 5 ms after the start is a step."""
    sig = _walk(doc)
    sig["t_step"] = sig["t_step"].copy()
    sig["keyframe"] = np.roll(sig["keyframe"], 1)
    sig["t_step"][sig["keyframe"] > 0.5] = 0.01
    assert recovery_keyframes(sig["time"], sig, (1.05, 1.15))[0][:3] == [141, 176, 211]
    assert recovery_keyframes(sig["time"], sig, (1.045, 1.145))[0][:3] == [115, 141, 176]


def test_a_step_under_the_push_counts_and_is_judged_at_the_push_end(doc):
    """The first step's state is read at 1.10 s (the push's end), not at its touchdown (1.05 s), and
    it is a keyframe there (phi_keyframe's touchdown flag raised where it is read)."""
    push = (1.0, 1.1)
    bad = 0.9 ** 2 + 0.1   # apex speed above v_hi
    cases = {
        # sigma_x outside the region on [a, b): (verdict, phi_step >= 0 at the first two steps; the
        # walk's lateral velocity is 0, so a step inside has robustness 0)
        (105, 110): (True, [True, True]),     # out at the touchdown, in by the push's end: counts as in
        (110, 140): (True, [False, True]),    # the push's step out, the next one in: within 2 steps
        (105, 175): (False, [False, False]),  # out for two steps (from the push's end: 140 out, 175 in)
        (140, 175): (True, [True, False]),    # the push's own step recovers
    }
    for (a, b), (ok, inside) in cases.items():
        sig = _walk(doc)
        sig["sigma_x"] = sig["sigma_x"].copy()
        sig["sigma_x"][a:b] = bad
        verdict = _judge(doc, sig, len(sig["time"]), push)
        assert verdict.success == ok, (a, b, verdict.reason)
        assert [r >= 0 for r in verdict.riem_at_keyframes[:2]] == inside, (a, b)
        # fed in pieces of 3 samples (the touchdown and the push's end in different pieces), the
        # watch reads the same two steps, and stops exactly when the judge fails
        watch = FailureWatch(doc, DT)
        end, why = _feed(doc, sig, push, piece=3, watch=watch)
        assert np.allclose(watch.riem_kf[:2], verdict.riem_at_keyframes[:2]), (a, b)
        assert (end is None) == ok and (ok or "keyframe not back" in why)
