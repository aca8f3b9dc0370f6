"""A crossed-leg recovery on Cassie, in the style of the paper's Fig. 2(a): the campaign's STL-MPC
trial at its confirmed limit in the cell 60 deg, phase 0.5 (`docs/results/cassie_campaign.csv`; of the
12 inward cells' limit trials of run M19 (session 19), 2 cross with the first step after the push:
this one by 6.6 cm, 150 N, and 60 deg at phase 0 by 4.1 cm, 98 N, run J's figure. At 225 N, run
L19's limit there, the same cell crossed by 22.1 cm. In runs H / I it was 60 deg, phase 0.75,
13.9 cm, which no longer crosses at its new limit), seen
from the front while the right swing leg moves around the left stance leg, lands across it, and the
left leg then steps out around the right one. Writes docs/img/cassie_crossed_step.png (and, with a
second path, an .mp4 of the same frames):

    MENAGERIE_ROOT=... MUJOCO_GL=egl python docs/scripts/cassie_crossed_step.py [OUT.png [OUT.mp4]]

Top: snapshots evenly spaced from the crossing swing's lift-off to the uncrossing swing's touchdown
(front camera: the robot's left is the image's right). Bottom: the feet's lateral positions (the
right foot left of the left one is the crossing, shaded) and the distance between the legs: MuJoCo's
own (`mj_geomDistance` over the left and right legs' collision capsules, at every frame) beside the
learned clearance on the trace (the network the MPC plans with, read as the verdict's
`no_leg_contact` reads it: specs/loco/collision.stl's `clearance` on the trace's swing height).
"""
import csv
import sys

import numpy as np

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402

from stlc.campaign.cassie import cassie_run  # noqa: E402
from stlc.campaign.settings import load_settings, model_settings, series_hash  # noqa: E402
from stlc.campaign.trials import loco_doc  # noqa: E402
from stlc.collision import leg_clearance_numpy  # noqa: E402
from stlc.collision.geometry import LegIK  # noqa: E402
from stlc.loco.style import PUSH_COLOR  # noqa: E402
from stlc.sim.limits import judge_run  # noqa: E402
from stlc.sim.render import FrameRecorder, pick_frames, write_video  # noqa: E402

DIRECTION, PHASE = 60.0, 0.5
SNAPSHOTS = 7


class LegDistanceRecorder(FrameRecorder):
    """Frames from the front, and at each the smallest signed distance between a left and a right leg
    collision capsule (the pairs of :class:`stlc.collision.geometry.LegIK`: the geoms that can touch
    in the simulator)."""

    def __init__(self):
        super().__init__(width=360, height=420, camera="front")
        self.distance = []
        self._pairs = None

    def _camera(self, model, data):
        # the front camera, closer and lower than the videos' (stlc.sim.render.FRONT_CAMERA): the legs
        # fill the frame
        cam = super()._camera(model, data)
        cam.distance, cam.elevation = 1.25, -4.0
        cam.lookat[2] = 0.42
        return cam

    def __call__(self, model, data):
        import mujoco

        super().__call__(model, data)
        if self._pairs is None:
            self._pairs = LegIK(model).pairs
        self.distance.append(min(mujoco.mj_geomDistance(model, data, a, b, 1.0, None) for a, b in self._pairs))


def confirmed_limit(direction, phase, path="docs/results/cassie_campaign.csv"):
    for row in csv.DictReader(open(path)):
        if row["controller"] == "stl-mpc" and float(row["direction_deg"]) == direction and float(row["phase"]) == phase:
            return float(row["confirmed_N"])
    raise SystemExit(f"no STL-MPC row for {direction} deg, phase {phase} in {path}")


def feet_y(tr):
    """Left and right foot y over the trace (the stance foot and the swing foot by the stance side)."""
    left = np.where(tr["stance"] > 0, tr["foot_y"], tr["swing_y"])
    right = np.where(tr["stance"] > 0, tr["swing_y"], tr["foot_y"])
    return left, right


def learned_clearance(tr):
    """The learned clearance at every trace sample: the ``clearance`` def of specs/loco/collision.stl
    (the verdict's ``no_leg_contact`` is ``always clearance >= 0``), on the trace's own swing height."""
    return leg_clearance_numpy(tr["swing_x"] - tr["foot_x"], tr["swing_y"] - tr["foot_y"], tr["swing_z"],
                               tr["com_x"] - tr["foot_x"], tr["com_y"] - tr["foot_y"], tr["pelvis_z"], tr["stance"])


def main(out="docs/img/cassie_crossed_step.png", video=None):
    view = model_settings(load_settings(), "cassie")
    force = confirmed_limit(DIRECTION, PHASE)
    rec = LegDistanceRecorder()
    r, gait = cassie_run(view, series_hash(view, "stl-mpc"), "stl-mpc", DIRECTION, PHASE, force,
                         record_frames=rec, frame_dt=1.0 / 60.0)
    verdict = judge_run(r, loco_doc(view, gait.w, dict(view["model_settings"]["region"])), 0.1)
    steps = r.steps
    # the first touchdown after the push that lands across the stance foot (a right foot left of the
    # left one, or the mirror), and the step after it, which uncrosses
    k = next(i for i in range(1, len(steps)) if steps[i]["time"] > r.push_time
             and (steps[i]["y"] - steps[i - 1]["y"]) * (1 if steps[i]["side"] == "left" else -1) < 0)
    t0, t1 = steps[k - 1]["time"], steps[k + 1]["time"]
    depth = -(steps[k]["y"] - steps[k - 1]["y"]) * (1 if steps[k]["side"] == "left" else -1)

    times = np.asarray(rec.times)
    pick = pick_frames(times, t0, t1, SNAPSHOTS)
    fig = plt.figure(figsize=(2.0 * SNAPSHOTS, 5.9), layout="constrained")
    grid = fig.add_gridspec(2, SNAPSHOTS, height_ratios=[1.45, 1.0])
    for j, i in enumerate(pick):
        ax = fig.add_subplot(grid[0, j])
        ax.imshow(rec.frames[i])
        ax.set_axis_off()
        ax.set_title(f"({chr(97 + j)}) {times[i] - r.push_time:+.2f} s", fontsize=9)
    ax = fig.add_subplot(grid[1, :])
    tr = r.trace
    t = tr["time"] - r.push_time
    left, right = feet_y(tr)
    window = (t >= t0 - r.push_time - 0.15) & (t <= t1 - r.push_time + 0.15)
    ax.plot(t[window], left[window], color="tab:green", lw=2, label="left foot y")
    ax.plot(t[window], right[window], color="tab:purple", lw=2, label="right foot y")
    ax.fill_between(t[window], left[window], right[window], where=right[window] > left[window], color="0.6",
                    alpha=0.4, label="crossed (right foot left of the left)")
    ax.axvspan(0.0, 0.1, color=PUSH_COLOR, alpha=0.25, label=f"push ({force:.0f} N)")
    for j, i in enumerate(pick):
        ax.axvline(times[i] - r.push_time, color="0.3", lw=0.6, ls=":")
        ax.text(times[i] - r.push_time, ax.get_ylim()[1], chr(97 + j), ha="center", va="bottom", fontsize=8)
    ax.set_xlabel("time after the push [s]")
    ax.set_ylabel("lateral position y [m]")
    ax.grid(alpha=0.3)
    ax2 = ax.twinx()
    fw = (times >= t0 - 0.15) & (times <= t1 + 0.15)
    ax2.plot(times[fw] - r.push_time, np.asarray(rec.distance)[fw], color="k", lw=1.5,
             label="leg distance, MuJoCo geometry")
    ax2.plot(t[window], learned_clearance(tr)[window], color="k", lw=1, ls="--",
             label="learned clearance (the verdict's, on the trace)")
    ax2.axhline(0.0, color="k", lw=0.6)
    ax2.set_ylabel("leg distance [m]")
    ax2.set_ylim(-0.02, 0.3)
    lines = ax.get_legend_handles_labels()
    lines2 = ax2.get_legend_handles_labels()
    ax.legend(lines[0] + lines2[0], lines[1] + lines2[1], loc="upper left", bbox_to_anchor=(1.06, 1.0), fontsize=8)
    dmin = float(np.min(np.asarray(rec.distance)[fw]))
    fig.suptitle(f"Cassie, STL-MPC: {force:.0f} N ({force / 10:.1f} N s) at {DIRECTION:.0f} deg, phase {PHASE:g} (the "
                 f"campaign's confirmed limit), {'recovered' if verdict.success else verdict.reason}\nthe right foot lands "
                 f"{100 * depth:.1f} cm across the left one; closest legs {100 * dmin:.1f} cm apart, {r.leg_contacts} MuJoCo "
                 "leg contacts; seen from the front (the robot's left is the image's right)", fontsize=10)
    fig.savefig(out, dpi=100)
    print(out, f"crossing {depth:.3f} m, min leg distance {dmin:.4f} m, contacts {r.leg_contacts}, {verdict.reason}")
    if video:
        sel = [i for i in range(len(times)) if r.push_time - 0.3 <= times[i] <= t1 + 0.5]
        print(write_video([rec.frames[i] for i in sel], video, fps=15.0))   # 4x slow motion
    rec.close()


if __name__ == "__main__":
    main(*sys.argv[1:])
