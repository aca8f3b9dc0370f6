"""Offscreen video of a run (``MUJOCO_GL=egl``; never ``mujoco.viewer``, which kills a headless process).

Frames are rendered during the run by :class:`FrameRecorder` (called by the closed loop every
``frame_dt``) from the model's tracking camera, then written as ``.mp4`` (H.264 through the ffmpeg
binary of the ``imageio-ffmpeg`` package) or ``.gif`` (Pillow, always available).
"""
from __future__ import annotations

import os

import numpy as np

__all__ = ["FrameRecorder", "write_video", "VideoError"]


class VideoError(RuntimeError):
    """The video could not be rendered or written (no EGL, no encoder, ...)."""


class FrameRecorder:
    """Collects RGB frames; call it as ``recorder(model, data)``."""

    def __init__(self, width: int = 640, height: int = 360, camera: str = "track"):
        os.environ.setdefault("MUJOCO_GL", "egl")
        self.width, self.height, self.camera = width, height, camera
        self.frames: list = []
        self._renderer = None

    def __call__(self, model, data) -> None:
        import mujoco

        if self._renderer is None:
            try:
                self._renderer = mujoco.Renderer(model, self.height, self.width)
            except Exception as exc:
                raise VideoError(f"offscreen rendering failed (MUJOCO_GL={os.environ.get('MUJOCO_GL')}): {exc}") from exc
        self._renderer.update_scene(data, camera=self.camera)
        self.frames.append(self._renderer.render().copy())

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
