"""The lens: Drake's pinhole render distorted into the calibrated camera's image.

Drake's cameras are pinholes. :class:`LensDistortion` renders what a lens of the
calibration's K and D shows: the pinhole image of matrix K, grown by a margin on each side
(:func:`~mmvs_drake.vision.calibration.render_margin_px`, so that a barrel lens never looks
past its border), resampled by ``cv2.remap`` (bilinear) through the maps of
:func:`~mmvs_drake.vision.calibration.distortion_maps`. The maps are computed once.

:func:`render_camera_info` is the ``CameraInfo`` Drake renders with: K and the margin in
Drake's coordinates (principal point from the image corner: ``cx + 0.5 + margin``).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, LeafSystem
from pydrake.systems.sensors import CameraInfo, ImageRgba8U

from mmvs_drake.vision.calibration import CameraCalibration, distortion_maps, render_margin_px


def render_camera_info(calibration: CameraCalibration, margin_px: int) -> CameraInfo:
    """The pinhole ``CameraInfo`` of K grown by ``margin_px`` on each side."""
    c, m = calibration, int(margin_px)
    return CameraInfo(
        c.width_px + 2 * m, c.height_px + 2 * m, c.fx, c.fy, c.cx + 0.5 + m, c.cy + 0.5 + m
    )


def distort_image(rgba: np.ndarray, maps: tuple[np.ndarray, np.ndarray]) -> np.ndarray:
    """The lens's image (H, W, channels) of a pinhole render (``cv2.remap``, bilinear)."""
    import cv2

    return cv2.remap(rgba, maps[0], maps[1], cv2.INTER_LINEAR, borderMode=cv2.BORDER_REPLICATE)


class LensDistortion(LeafSystem):
    """Input ``pinhole_image`` (``ImageRgba8U`` of the render, :func:`render_camera_info`),
    output ``color_image`` (``ImageRgba8U``, the calibration's size): the lens's image.

    Direct feedthrough, no state; the output is cached like any port, so one frame is
    remapped once however many systems read it.
    """

    def __init__(self, calibration: CameraCalibration):
        super().__init__()
        self._calibration = calibration
        self.margin_px = render_margin_px(calibration)
        self._maps = distortion_maps(calibration, self.margin_px)
        info = render_camera_info(calibration, self.margin_px)
        self._input = self.DeclareAbstractInputPort(
            "pinhole_image", AbstractValue.Make(ImageRgba8U(info.width(), info.height()))
        )
        self.DeclareAbstractOutputPort(
            "color_image",
            lambda: AbstractValue.Make(ImageRgba8U(calibration.width_px, calibration.height_px)),
            self._calc,
        )

    @property
    def calibration(self) -> CameraCalibration:
        return self._calibration

    def _calc(self, context: Context, output: AbstractValue) -> None:
        image: ImageRgba8U = self._input.Eval(context)
        out = output.get_mutable_value()
        out.mutable_data[:] = distort_image(image.data, self._maps)
