"""The render (no dark blocks at the horizon, the push drawn as an arrow) and the sim trace (checkable
with ``stlc check`` against the project's own spec, no NaN). Need the Cassie model and EGL."""

import csv
import math
import os

import numpy as np
import pytest

pytestmark = pytest.mark.menagerie

SPEC = os.path.join(os.path.dirname(__file__), "..", "..", "specs", "loco", "loco.stl")


def _frame(model, force=None, recorder=None):
    import mujoco

    from stlc.sim.render import FrameRecorder, VideoError

    d = mujoco.MjData(model)
    mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
    if force is not None:
        d.xfrc_applied[model.body("cassie-pelvis").id, :3] = force
    mujoco.mj_forward(model, d)
    rec = recorder or FrameRecorder()
    try:
        rec(model, d)
    except VideoError as exc:
        pytest.skip(f"no offscreen renderer: {exc}")
    return rec.frames[-1]


def _magenta(img) -> int:
    img = img.astype(int)
    return int(np.sum((img[..., 0] > 180) & (img[..., 1] < 90) & (img[..., 2] > 180)))


def _dark_blocks(img) -> float:
    """Fraction of the top 20 % of the frame (floor towards the horizon, sky) darker than half its
    row's median: the sun's shadow map ended there and drew black polygons (0.107 before the fix)."""
    top = img[: int(0.2 * img.shape[0])].astype(float).mean(axis=2)
    return float(np.mean(top < 0.5 * np.median(top, axis=1, keepdims=True)))


@pytest.mark.slow
def test_render_horizon_has_no_dark_blocks(model):
    assert _dark_blocks(_frame(model)) < 0.002


@pytest.mark.slow
def test_push_is_drawn_as_an_arrow_only_while_pushing(model):
    from stlc.sim.render import FrameRecorder

    rec = FrameRecorder()
    try:
        quiet = _frame(model, recorder=rec)
        side = _frame(model, force=(0.0, 150.0, 0.0), recorder=rec)
        fwd = _frame(model, force=(150.0, 0.0, 0.0), recorder=rec)
        big = _frame(model, force=(300.0, 0.0, 0.0), recorder=rec)
    finally:
        rec.close()
    assert _magenta(quiet) == 0                           # nothing magenta in the scene itself
    assert _magenta(side) > 50 and _magenta(fwd) > 50     # drawn while a force acts
    assert _magenta(big) > 1.5 * _magenta(fwd)            # scaled by the force
    # forward push (+x is to the right in the tracking camera): the arrow lies left of the pelvis
    cols = np.flatnonzero(((fwd[..., 0] > 180) & (fwd[..., 1] < 90) & (fwd[..., 2] > 180)).any(axis=0))
    robot_cols = np.flatnonzero((np.abs(fwd.astype(int) - quiet.astype(int)).sum(axis=2) > 60).any(axis=0))
    assert cols.mean() < np.median(robot_cols) + 5 or len(robot_cols) == 0


def test_front_camera_shows_the_left_leg_on_the_right(model):
    """The ``front`` camera looks back along -x: swinging the left leg (a +y body) forward changes the
    image's right half (3x or more the changed pixels of its left half, where only shading moves: 6x measured)."""
    import mujoco

    from stlc.sim.render import FrameRecorder

    rec = FrameRecorder(width=240, height=280, camera="front", draw_push=False)
    try:
        still = _frame(model, recorder=rec)
        d = mujoco.MjData(model)
        mujoco.mj_resetDataKeyframe(model, d, model.key("home").id)
        d.qpos[model.joint("left-hip-pitch").qposadr[0]] += 0.6   # the left leg swings
        mujoco.mj_forward(model, d)
        rec(model, d)
        moved = np.abs(rec.frames[-1].astype(int) - still.astype(int)).sum(axis=2) > 60
    finally:
        rec.close()
    half = moved.shape[1] // 2
    left, right = int(moved[:, :half].sum()), int(moved[:, half:].sum())
    assert right > 200 and right > 3 * left, (left, right)
    assert rec.times == [0.0, 0.0]


def test_snapshot_strip_picks_the_nearest_frames(tmp_path):
    """write_snapshots: n frames evenly spaced over [t0, t1], the nearest recorded ones, labelled."""
    from stlc.sim.render import VideoError, pick_frames, write_snapshots

    frames = [np.full((40, 30, 3), 10 * k, np.uint8) for k in range(11)]
    times = [0.1 * k for k in range(11)]
    # 0.2, 0.4, 0.6, 0.8 (0.1 s apart: the nearest are exact), and with a jittered clock the nearest
    assert pick_frames(times, 0.2, 0.8, 4) == [2, 4, 6, 8]
    assert pick_frames([0.0, 0.33, 0.34, 0.7, 1.0], 0.0, 1.0, 3) == [0, 2, 4]
    path = write_snapshots(frames, times, str(tmp_path / "s.png"), 0.2, 0.8, n=4, title="t")
    assert os.path.getsize(path) > 1000
    with pytest.raises(VideoError):
        write_snapshots([], [], str(tmp_path / "e.png"), 0.0, 1.0)


@pytest.mark.slow
def test_sim_trace_has_no_nan_and_is_checkable_with_stlc_check(model, tmp_path, capsys):
    """``stlc check specs/loco/loco.stl DIR/trace.csv`` failed with E412 on NaN in target_x/target_y
    (no plan yet while standing, and at each touchdown sample before the next plan)."""
    from stlc import cli
    from stlc.sim.run import SimConfig, simulate, write_trace_csv

    r = simulate(SimConfig(planner="alip", speed=0.3, duration=0.8, trace_from_start=True, check_spec=False),
                 model=model)
    path = str(tmp_path / "trace.csv")
    write_trace_csv(r.trace, path)
    with open(path) as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    assert "target_x" in header and "target_y" in header
    assert all(math.isfinite(float(v)) for row in rows[1:] for v in row)
    rc = cli.main(["check", SPEC, path])
    out, err = capsys.readouterr()
    assert rc in (0, 1), err
    assert "phi_loco" in out and "E412" not in err


def test_trace_writer_refuses_nan(tmp_path):
    from stlc.sim.run import write_trace_csv

    with pytest.raises(ValueError, match="target_x"):
        write_trace_csv({"time": np.array([0.0, 0.01]), "target_x": np.array([0.0, np.nan])},
                        str(tmp_path / "t.csv"))
