"""Offscreen video of a run (``MUJOCO_GL=egl``; never ``mujoco.viewer``, which kills a headless process).

Frames are rendered during the run by :class:`FrameRecorder` (called by the closed loop every
``frame_dt``) from the model's tracking camera, then written as ``.mp4`` (H.264 through the ffmpeg
binary of the ``imageio-ffmpeg`` package) or ``.gif`` (Pillow, always available); or picked as a strip
of snapshots (:func:`write_snapshots`) seen from the front, where the legs crossing and uncrossing show.
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["FrameRecorder", "write_video", "write_snapshots", "pick_frames", "VideoError", "add_push_arrows", "PUSH_ARROW_RGBA"]


class VideoError(RuntimeError):
    """The video could not be rendered or written (no EGL, no encoder, ...)."""


#: The push arrow: colour (RGBA), length per newton [m/N], longest arrow [m], shaft width [m].
from stlc.loco.style import PUSH_RGBA as PUSH_ARROW_RGBA  # noqa: E402  (magenta: the push in every figure)
PUSH_ARROW_M_PER_N = 0.004
PUSH_ARROW_MAX_M = 1.2
PUSH_ARROW_WIDTH = 0.04


def add_push_arrows(model, data, scene) -> int:
    """Draw every external force on a body (``data.xfrc_applied``, the push) as a red arrow into the
    scene (magenta, :data:`stlc.loco.style.PUSH_RGBA`): it ends at the body (the pelvis), points the way the force pushes, and its length is
    ``PUSH_ARROW_M_PER_N`` x force (at most ``PUSH_ARROW_MAX_M``); drawn only while the force acts,
    i.e. from the push's start to its end. Returns the number of arrows drawn."""
    import mujoco

    forces = np.asarray(data.xfrc_applied[:, :3])
    n = 0
    for b in np.flatnonzero(np.linalg.norm(forces, axis=1) > 1e-9):
        if scene.ngeom >= scene.maxgeom:
            break
        f = forces[b]
        mag = float(np.linalg.norm(f))
        length = min(PUSH_ARROW_M_PER_N * mag, PUSH_ARROW_MAX_M)
        head = np.asarray(data.xpos[b], dtype=float) - 0.12 * f / mag  # stop just short of the body
        tail = head - length * f / mag
        g = scene.geoms[scene.ngeom]
        mujoco.mjv_initGeom(g, mujoco.mjtGeom.mjGEOM_ARROW, np.zeros(3), np.zeros(3), np.zeros(9),
                            np.asarray(PUSH_ARROW_RGBA, dtype=np.float32))
        mujoco.mjv_connector(g, mujoco.mjtGeom.mjGEOM_ARROW, PUSH_ARROW_WIDTH, tail, head)
        g.emission = 0.7  # the colour reads the same in light and in shade
        scene.ngeom += 1
        n += 1
    return n


#: The ``front`` camera: a free camera on the pelvis, looking back along -x at the walking robot (its
#: left on the image's right), slightly from above, so the legs' lateral order reads directly.
FRONT_CAMERA = {"distance": 1.8, "azimuth": 180.0, "elevation": -10.0}


class FrameRecorder:
    """Collects RGB frames and their simulated times; call it as ``recorder(model, data)``. ``camera``:
    a camera of the model by name (``track``: Cassie's tracking camera) or ``front``
    (:data:`FRONT_CAMERA`). A push (``data.xfrc_applied``) is drawn as a magenta arrow
    (:func:`add_push_arrows`). ``render_time`` is the wall time spent rendering [s]."""

    def __init__(self, width: int = 640, height: int = 360, camera: str = "track", draw_push: bool = True):
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.width, self.height, self.camera = width, height, camera
        self.draw_push = draw_push
        self.frames: list = []
        self.times: list = []
        self.render_time = 0.0
        self._renderer = None
        self._free = None

    def _camera(self, model, data):
        if self.camera != "front":
            return self.camera
        import mujoco

        if self._free is None:
            self._free = mujoco.MjvCamera()
            self._free.type = mujoco.mjtCamera.mjCAMERA_FREE
            for k, v in FRONT_CAMERA.items():
                setattr(self._free, k, v)
            self._pelvis = mujoco.mj_name2id(model, mujoco.mjtObj.mjOBJ_BODY, "cassie-pelvis")
        pelvis = self._pelvis
        self._free.lookat[:] = data.xpos[pelvis] if pelvis >= 0 else data.subtree_com[0]
        self._free.lookat[2] = 0.55   # a steady horizon: the camera follows the pelvis in x and y only
        return self._free

    def __call__(self, model, data) -> None:
        import time

        import mujoco

        t0 = time.perf_counter()
        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(model, self.height, self.width)
            except Exception as exc:
                raise VideoError(f"offscreen rendering failed (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}") from exc
        self._renderer.update_scene(data, camera=self._camera(model, data))
        if self.draw_push:
            add_push_arrows(model, data, self._renderer.scene)
        self.frames.append(self._renderer.render().copy())
        self.times.append(float(data.time))
        self.render_time += time.perf_counter() - t0

    def close(self) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def write_video(frames, path: str, fps: float = 30.0) -> str:
    """Write ``frames`` (list of HxWx3 uint8) to ``path`` (.mp4 or .gif); returns the path."""
    if not frames:
        raise VideoError("no frames were recorded")
    ext = os.path.splitext(path)[1].lower()
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    if ext == ".gif":
        from PIL import Image

        imgs = [Image.fromarray(np.asarray(f)) for f in frames]
        imgs[0].save(path, save_all=True, append_images=imgs[1:], duration=int(round(1000.0 / fps)), loop=0)
        return path
    if ext in (".mp4", ".m4v", ".mov"):
        try:
            import imageio_ffmpeg
        except ImportError:
            raise VideoError("writing .mp4 needs the imageio-ffmpeg package (pip install imageio-ffmpeg); "
                             "or ask for a .gif") from None
        h, w = frames[0].shape[:2]
        writer = imageio_ffmpeg.write_frames(path, (w, h), fps=fps, codec="libx264", pix_fmt_out="yuv420p",
                                             macro_block_size=8, quality=7)
        writer.send(None)
        for f in frames:
            writer.send(np.ascontiguousarray(f))
        writer.close()
        return path
    raise VideoError(f"unsupported video format {ext!r}: use .mp4 or .gif")


def pick_frames(times, t0: float, t1: float, n: int) -> list:
    """Indices of the recorded frames nearest to ``n`` times evenly spaced over [t0, t1]."""
    times = np.asarray(times, dtype=float)
    return [int(np.argmin(np.abs(times - t))) for t in np.linspace(t0, t1, n)]


def write_snapshots(frames, times, path: str, t0: float, t1: float, n: int = 6, label_from: float | None = None,
                    title: str = "") -> str:
    """A strip of ``n`` frames evenly spaced in simulated time over [t0, t1] (the nearest recorded
    ones), each labelled with its time after ``label_from`` (default ``t0``); written as an image
    (.png, .pdf, .svg). For a crossed step: ``t0`` the push, ``t1`` two steps later."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    if not len(frames) or len(frames) != len(times):
        raise VideoError("no frames with times were recorded")
    times = np.asarray(times, dtype=float)
    pick = pick_frames(times, t0, t1, n)
    ref = t0 if label_from is None else label_from
    h, w = frames[0].shape[:2]
    panel = 1.8   # inches per snapshot's width
    fig, axes = plt.subplots(1, n, figsize=(panel * n, panel * h / w + (0.75 if title else 0.35)), squeeze=False)
    for ax, i in zip(axes[0], pick):
        ax.imshow(frames[i])
        ax.set_axis_off()
        ax.set_title(f"{times[i] - ref:+.2f} s", fontsize=9)
    if title:
        fig.suptitle(title, fontsize=10)
    fig.tight_layout(pad=0.3, w_pad=0.2)
    os.makedirs(os.path.dirname(os.path.abspath(path)), exist_ok=True)
    try:
        fig.savefig(path, dpi=110)
    finally:
        plt.close(fig)
    return path
