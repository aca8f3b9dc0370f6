"""The campaign's hardest-push videos (stlc.campaign.video): which cell, which frame times, and that the
reduced model's top view draws the push arrow exactly while the push acts."""
from types import SimpleNamespace

import numpy as np
import pytest

from stlc.campaign.video import FPS, SLOW, SLOW_AFTER, SLOW_BEFORE, frame_times, hardest_cells, reduced_frames


def test_hardest_cell_per_series_ignores_cells_without_a_recovery():
    rows = [{"controller": "alip", "confirmed_N": 120.0, "direction_deg": 0.0},
            {"controller": "alip", "confirmed_N": 180.0, "direction_deg": 90.0},
            {"controller": "alip", "confirmed_N": 180.0, "direction_deg": 270.0},   # a tie: the first stays
            {"controller": "stl-mpc", "confirmed_N": 0.0, "direction_deg": 0.0},
            {"controller": "stl-mpc", "confirmed_N": None, "direction_deg": 30.0},
            {"controller": "alip-estimate", "confirmed_N": float("nan"), "direction_deg": 0.0}]
    best = hardest_cells(rows)
    assert set(best) == {"alip"} and best["alip"]["direction_deg"] == 90.0


def test_frame_times_slow_down_around_the_push_only():
    t = frame_times(0.0, 3.0, (1.0, 1.1))
    dt = np.diff(t)
    slow = (t[1:] > 1.0 - SLOW_BEFORE + 1e-9) & (t[1:] <= 1.1 + SLOW_AFTER)
    assert np.allclose(dt[slow], 1.0 / (SLOW * FPS))
    far = (t[1:] < 0.8) | (t[1:] > 1.5)
    assert np.allclose(dt[far], 1.0 / FPS)
    # the 0.1 s push alone gets SLOW x 3 frames instead of 3
    assert np.sum((t >= 1.0) & (t <= 1.1)) == SLOW * 3 + 1


def _magenta(frame):
    return int(((frame[..., 0] > 180) & (frame[..., 1] < 90) & (frame[..., 2] > 180)).sum())


def test_reduced_top_view_draws_the_arrow_while_the_push_acts():
    pytest.importorskip("matplotlib")
    t = np.arange(0.37, 0.56 + 1e-9, 0.01)   # short: every frame here is a slow-motion one
    n = len(t)
    sig = {"com_x": 0.3 * t, "com_y": 0.05 * np.sin(6 * t), "foot_x": np.floor(t / 0.35) * 0.2,
           "foot_y": np.where((np.floor(t / 0.35) % 2) == 0, 0.15, -0.15), "stance": np.ones(n),
           "keyframe": (np.arange(n) % 35 == 0).astype(float)}
    frames = reduced_frames(SimpleNamespace(time=t, signals=sig), (0.4, 0.5), (0.0, 200.0),
                            {"tm_y_lo": -0.6, "tm_y_hi": 0.6}, "test")
    times = frame_times(t[0], t[-1], (0.4, 0.5))
    assert len(frames) == len(times) and frames[0].shape == (360, 640, 3) and frames[0].dtype == np.uint8
    during = [f for f, tk in zip(frames, times) if 0.41 <= tk <= 0.49]
    before = [f for f, tk in zip(frames, times) if tk < 0.39]
    after = [f for f, tk in zip(frames, times) if tk > 0.52]
    # the arrow (~200 magenta pixels here, the 0.4 m arrow of a 200 N push) is drawn while the push acts;
    # before it nothing is magenta, after it only the pushed stretch of the CoM path (a few dozen pixels)
    assert during and all(_magenta(f) > 150 for f in during)
    assert all(_magenta(f) == 0 for f in before)
    assert after and all(0 < _magenta(f) < 60 for f in after)
