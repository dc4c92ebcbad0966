"""Saving what the robot saw: a recorder of colour frames and GIF/MP4 writers.

:class:`FrameRecorder` samples its ``color_image`` input with a periodic
*publish* event (a side effect, not state) and appends a copy of the image to
a log kept in the Context (a cache entry that never goes out of date, the way
Drake's ``VectorLogSink`` keeps its log), so the System itself holds no
mutable data and several contexts can record independently.

Timing: the Simulator handles the publish events at time t before the
discrete updates at t, on the same state, so a recorder with the camera's
period and offset 0 records at ``k / rate_hz`` the image that the
``MarkerDetector`` processes at that instant (a rendered image is cached in
the Context, so it is rendered only once). A run from 0 to T records the
frames ``k = 0 … ⌊T·rate⌋`` — one more than the detector has processed when the
run stops exactly on a frame instant.
"""

from __future__ import annotations

from collections.abc import Sequence
from pathlib import Path

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, EventStatus, LeafSystem, ValueProducer
from pydrake.systems.sensors import ImageRgba8U

from mmvs_drake.checks import require_nonnegative, require_positive


class _FrameLog:
    """Times (s) and RGB frames (H, W, 3) uint8 recorded in one Context."""

    def __init__(self) -> None:
        self.times: list[float] = []
        self.frames: list[np.ndarray] = []


class FrameRecorder(LeafSystem):
    """Records the colour frames of a camera at a fixed period.

    Input ports
    -----------
    color_image : abstract ``ImageRgba8U`` (``width_px × height_px``).

    Parameters
    ----------
    period_s : time between recorded frames (s), e.g. ``1 / camera.rate_hz``.
    width_px, height_px : image size (px), for the input port's model value.
    offset_s : time of the first recorded frame (s).

    Use :meth:`frames` and :meth:`times` with the recorder's context after a
    simulation; :meth:`clear` empties the log.
    """

    def __init__(
        self, period_s: float, width_px: int, height_px: int, offset_s: float = 0.0
    ) -> None:
        super().__init__()
        require_positive("recorder.period_s", period_s)
        require_nonnegative("recorder.offset_s", offset_s)
        require_positive("recorder.width_px", width_px)
        require_positive("recorder.height_px", height_px)
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(int(width_px), int(height_px)))
        )
        self._log_entry = self.DeclareCacheEntry(
            "frame_log",
            ValueProducer(allocate=lambda: AbstractValue.Make(_FrameLog()), calc=_no_calc),
            prerequisites_of_calc={self.nothing_ticket()},
        )
        self.DeclarePeriodicPublishEvent(float(period_s), float(offset_s), self._record)

    def _log(self, context: Context) -> _FrameLog:
        entry_value = self._log_entry.get_mutable_cache_entry_value(context)
        return entry_value.GetMutableValueOrThrow()

    def _record(self, context: Context) -> EventStatus:
        image: ImageRgba8U = self._image_port.Eval(context)
        log = self._log(context)
        log.times.append(float(context.get_time()))
        log.frames.append(np.array(image.data[:, :, :3], dtype=np.uint8, copy=True))
        return EventStatus.Succeeded()

    def frames(self, context: Context) -> list[np.ndarray]:
        """The recorded RGB frames (H, W, 3) uint8, oldest first (the log's own list)."""
        return self._log(context).frames

    def times(self, context: Context) -> np.ndarray:
        """The times (s) of the recorded frames."""
        return np.asarray(self._log(context).times, dtype=float)

    def clear(self, context: Context) -> None:
        """Empties the log of ``context``."""
        log = self._log(context)
        log.times.clear()
        log.frames.clear()


def _no_calc(context: Context, value: AbstractValue) -> None:
    """The log is written by the publish event, never computed."""


def _as_rgb_frames(frames: Sequence[np.ndarray]) -> list[np.ndarray]:
    if len(frames) == 0:
        raise ValueError("frames must not be empty")
    out = []
    for k, frame in enumerate(frames):
        a = np.asarray(frame)
        if a.ndim != 3 or a.shape[2] not in (3, 4) or a.dtype != np.uint8:
            raise ValueError(f"frames[{k}] must be (H, W, 3|4) uint8, got {a.shape} {a.dtype}")
        out.append(a[:, :, :3])
    if len({a.shape for a in out}) != 1:
        raise ValueError("frames must all have the same size")
    return out


def save_gif(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Writes the frames (H, W, 3|4) uint8 to an animated GIF (Pillow), looping.

    GIF stores frame durations in hundredths of a second, so the duration is
    rounded (30 fps plays at 1/0.03 s ≈ 33 fps). Pillow merges a frame that is
    identical to the previous one into it (adding the durations), so the
    GIF of a still scene has fewer frames than ``frames``.

    Returns
    -------
    The path written.
    """
    from PIL import Image  # here: a run without a video does not load Pillow

    require_positive("fps", fps)
    rgb = _as_rgb_frames(frames)
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    images = [Image.fromarray(a) for a in rgb]
    duration_ms = max(10, round(100.0 / fps) * 10)
    images[0].save(
        path,
        save_all=True,
        append_images=images[1:],
        duration=duration_ms,
        loop=0,
        optimize=False,
    )
    return path


def save_mp4(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Writes the frames to an MP4 (H.264) with ``imageio`` + ffmpeg.

    Raises
    ------
    ImportError
        If ``imageio`` (with its ffmpeg plugin) is not installed; use
        :func:`save_gif` then.
    """
    require_positive("fps", fps)
    rgb = _as_rgb_frames(frames)
    import imageio.v2 as imageio  # optional dependency

    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with imageio.get_writer(path, fps=fps, codec="libx264", macro_block_size=1) as writer:
        for a in rgb:
            writer.append_data(a)
    return path


def save_video(frames: Sequence[np.ndarray], path: str | Path, fps: float) -> Path:
    """Writes an MP4 if ``path`` ends in ``.mp4`` and imageio is available, else a GIF.

    Returns the path written (its suffix is ``.gif`` when it fell back to GIF).
    """
    path = Path(path)
    if path.suffix.lower() == ".mp4":
        try:
            return save_mp4(frames, path, fps)
        except ImportError:
            path = path.with_suffix(".gif")
    return save_gif(frames, path, fps)
