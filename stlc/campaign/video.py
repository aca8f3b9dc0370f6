"""A video of each series' hardest recovered push: the cell with the largest confirmed limit, simulated
again at that force (the runs are deterministic, so it is the recorded success), with the push drawn as
a magenta arrow (:mod:`stlc.loco.style`).

* Cassie: MuJoCo's offscreen renderer from the tracking camera (:class:`stlc.sim.render.FrameRecorder`,
  the arrow at the pelvis while the force acts).
* Reduced model (a point mass on massless legs, nothing to render in 3-D): a top view drawn with
  matplotlib -- the CoM path so far, the stance foot and the footholds (left black, right grey), the
  treadmill's edges (``phi_foot``'s bounds), and the arrow at the CoM while the push acts, its length
  proportional to the force.

4x slow motion (``SLOW``) from ``SLOW_BEFORE`` before the push (on Cassie: from its start) to
``SLOW_AFTER`` after it. Written as ``OUT/hardest_<series>.mp4`` (``.gif`` when ``imageio-ffmpeg`` is missing), by
:func:`stlc.sim.render.write_video`.
"""
from __future__ import annotations

import math
import os

import numpy as np

__all__ = ["hardest_cells", "reduced_frames", "write_hardest_videos"]

FPS = 30.0
ARROW_M_PER_N = 0.002   # reduced top view: arrow length per newton [m]
#: slow motion around the push: from SLOW_BEFORE s before it to SLOW_AFTER s after it the video runs
#: SLOW x slower (a 0.1 s push would otherwise be three frames)
SLOW, SLOW_BEFORE, SLOW_AFTER = 4, 0.1, 0.3


def slow_span(push_window) -> tuple:
    """The simulated-time span shown in slow motion around a push (t_start, t_end)."""
    return push_window[0] - SLOW_BEFORE, push_window[1] + SLOW_AFTER


def frame_times(t0: float, t1: float, push_window, fps: float = FPS) -> np.ndarray:
    """Simulated times of the video's frames on [t0, t1]: 1/fps apart, 1/(SLOW fps) in :func:`slow_span`."""
    a, b = slow_span(push_window)
    fine = np.arange(t0, t1 + 1e-9, 1.0 / (SLOW * fps))
    slow = (fine >= a) & (fine <= b)
    keep = slow | (np.arange(len(fine)) % SLOW == 0)
    return fine[keep]


def hardest_cells(rows) -> dict:
    """series -> the row of its largest confirmed limit (N); series with no recovered push are left out.
    Ties go to the first row (the CSV's order: phase, then direction)."""
    best: dict = {}
    for r in rows:
        f = r.get("confirmed_N")
        if f is None or not (isinstance(f, (int, float)) and math.isfinite(f) and f > 0):
            continue
        if r["controller"] not in best or f > best[r["controller"]]["confirmed_N"]:
            best[r["controller"]] = r
    return best


def _video_path(out: str, series: str) -> str:
    try:
        import imageio_ffmpeg  # noqa: F401
        ext = ".mp4"
    except ImportError:
        ext = ".gif"
    return os.path.join(out, f"hardest_{series}{ext}")


def reduced_frames(trace, push_window, force_xy, bounds: dict, title: str, fps: float = FPS) -> list:
    """RGB frames (360 x 640) of a reduced-model trace seen from above at :func:`frame_times` (module docstring).
    ``trace``: :class:`stlc.loco.reduced_sim.Trace`; ``push_window``: (t_start, t_end); ``force_xy``: the
    push force [N]; ``bounds``: the treadmill's tm_y_lo / tm_y_hi [m]."""
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg
    from matplotlib.figure import Figure

    from stlc.loco.style import PUSH_COLOR

    t = np.asarray(trace.time, float)
    s = trace.signals
    cx, cy, fx, fy, side = (np.asarray(s[k], float) for k in ("com_x", "com_y", "foot_x", "foot_y", "stance"))
    kf = np.flatnonzero(np.asarray(s["keyframe"]) > 0.5)
    fig = Figure(figsize=(6.4, 3.6), dpi=100)
    canvas = FigureCanvasAgg(fig)
    ax = fig.add_subplot(111)
    x_lo, x_hi = min(cx.min(), fx.min()) - 0.3, max(cx.max(), fx.max()) + 0.3
    y_lo, y_hi = bounds["tm_y_lo"], bounds["tm_y_hi"]
    frames = []
    f_mag = float(np.hypot(*force_xy))
    slow_a, slow_b = slow_span(push_window)
    for tk in frame_times(t[0], t[-1], push_window, fps):
        k = int(np.searchsorted(t, tk + 1e-9, side="right")) - 1
        ax.clear()
        ax.axhspan(y_lo, y_hi, color="0.93", zorder=0)
        for y in (y_lo, y_hi):
            ax.axhline(y, color="0.5", lw=1)
        ax.plot(cx[:k + 1], cy[:k + 1], color="tab:blue", lw=1.5, label="CoM")
        on = (t[:k + 1] >= push_window[0]) & (t[:k + 1] <= push_window[1])
        if on.any():
            ax.plot(cx[:k + 1][on], cy[:k + 1][on], color=PUSH_COLOR, lw=2.5)
        done = kf[kf <= k]
        for i in done:
            ax.plot(fx[i], fy[i], "s", ms=6, color="black" if side[i] > 0 else "0.55")
        ax.plot(fx[k], fy[k], "o", ms=9, mfc="none", mec="black" if side[k] > 0 else "0.55", mew=2)
        ax.plot(cx[k], cy[k], "o", ms=8, color="tab:blue")
        if push_window[0] <= t[k] <= push_window[1] and f_mag > 0:
            L = ARROW_M_PER_N * f_mag
            ux, uy = force_xy[0] / f_mag, force_xy[1] / f_mag
            ax.annotate("", xy=(cx[k] - 0.03 * ux, cy[k] - 0.03 * uy),
                        xytext=(cx[k] - (L + 0.03) * ux, cy[k] - (L + 0.03) * uy),
                        arrowprops=dict(arrowstyle="-|>", color=PUSH_COLOR, lw=3))
        ax.set_xlim(x_lo, x_hi)
        ax.set_ylim(y_lo - 0.25, y_hi + 0.25)
        ax.set_aspect("equal")
        ax.set_xlabel("x [m] (forward)")
        ax.set_ylabel("y [m]")
        slow = f"   (slow motion {SLOW}x)" if slow_a <= tk <= slow_b else ""
        ax.set_title(f"{title}\nt = {t[k]:.2f} s{slow}", fontsize=9)
        ax.text(0.01, 0.01, "CoM (blue), stance foot (circle), footholds: left black, right grey; push magenta",
                transform=ax.transAxes, fontsize=7, color="0.3")
        fig.tight_layout()
        canvas.draw()
        frames.append(np.asarray(canvas.buffer_rgba())[..., :3].copy())
    return frames


def _reduced_video(view, series, row, path):
    from stlc.loco.reduced_sim import Push, simulate
    from stlc.loco.style import controller_label

    from .settings import series_hash
    from .trials import loco_doc, reduced_controller

    ctrl, gait = reduced_controller(view, series, series_hash(view, series))
    if hasattr(ctrl, "reset"):
        ctrl.reset()
    proto, ms = view["protocol"], view["model_settings"]
    f, d, ph = float(row["confirmed_N"]), float(row["direction_deg"]), float(row["phase"])
    res = simulate(ctrl, gait, Push(f, d, ph, proto["push_duration"]),
                   steps_after_push=int(ms["steps_after_push"]), max_time=float(ms["max_time"]))
    env = loco_doc(view, gait.w).param_env()
    a = math.radians(d)
    title = (f"{controller_label(view['series'][series]['controller'])} ({series}): {f:g} N x "
             f"{proto['push_duration']:g} s at {d:g} deg, phase {ph:g}")
    frames = reduced_frames(res.trace, res.push_window, (f * math.cos(a), f * math.sin(a)),
                            {k: float(env[k]) for k in ("tm_y_lo", "tm_y_hi")}, title)
    from stlc.sim.render import write_video

    return write_video(frames, path, FPS)


class _TimedRecorder:
    """A :class:`stlc.sim.render.FrameRecorder` called every 1/(SLOW fps) s that keeps the frames of
    :func:`frame_times` (every SLOW-th away from the push)."""

    def __init__(self, recorder, push_duration: float):
        self.rec, self.dur, self.n = recorder, push_duration, 0
        self.slow = None    # the simulated-time span of slow motion, once the push is known

    def __call__(self, model, data):
        f = data.xfrc_applied
        if self.slow is None and np.any(f[:, :3] != 0):
            # the frames before the push went by at the coarse rate (a run cannot be rendered backwards):
            # on Cassie the slow span starts at the push itself
            self.slow = (data.time, data.time + self.dur + SLOW_AFTER)
        slow = self.slow is not None and self.slow[0] <= data.time <= self.slow[1]
        if slow or self.n % SLOW == 0:
            self.rec(model, data)
        self.n += 1


def _cassie_video(view, series, row, path):
    from stlc.sim.render import FrameRecorder, write_video

    from .cassie import cassie_run
    from .settings import series_hash

    rec = FrameRecorder()
    try:
        cassie_run(view, series_hash(view, series), series, float(row["direction_deg"]), float(row["phase"]),
                   float(row["confirmed_N"]), record_frames=_TimedRecorder(rec, float(view["protocol"]["push_duration"])),
                   frame_dt=1.0 / (SLOW * FPS))
        return write_video(rec.frames, path, FPS)
    finally:
        rec.close()


def write_hardest_videos(view: dict, rows, out: str) -> list:
    """Write the video of each series' hardest recovered push into ``out``; returns the paths."""
    paths = []
    for series, row in hardest_cells(rows).items():
        path = _video_path(out, series)
        make = _cassie_video if view["model"] == "cassie" else _reduced_video
        paths.append(make(view, series, row, path))
    return paths
