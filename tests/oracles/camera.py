"""The geometric camera's frame in numpy: the oracle of ``geometric_camera_frame_by_marker``."""

from collections.abc import Sequence

import numpy as np

from mmvs_drake.robot.models import MARKER_RADIUS_M
from mmvs_drake.vision.camera import DETECTOR_MIN_AREA_PX, CameraParams, pixel_noise
from mmvs_drake.vision.occlusion import Cylinder, occluded_markers
from mmvs_drake.vision.projection import project, visible


def marker_image_area_px(z_m: np.ndarray, f_px: float) -> np.ndarray:
    """Image area (px) of a marker of radius ``MARKER_RADIUS_M`` at depths ᶜz (m), π(f R/ᶜz)²;
    0 behind the camera."""
    z = np.asarray(z_m, dtype=float)
    with np.errstate(divide="ignore"):
        radius = np.where(z > 0, f_px * MARKER_RADIUS_M / np.where(z > 0, z, 1.0), 0.0)
    return np.pi * radius**2


def geometric_camera_frame(
    R_WC: np.ndarray,
    p_WC: np.ndarray,
    p_WM: np.ndarray,
    params: CameraParams,
    frame_index: int,
    occluders: Sequence[Cylinder] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Features and validity of one frame (before the faults of ``camera.frame_faults``).

    Parameters
    ----------
    R_WC, p_WC : orientation (3×3) and position (3,, m) of the camera frame C in W.
    p_WM : (r, 3) or (3r,) world positions of the markers (m), marker 1 first.
    params : camera parameters.
    frame_index : index k of the frame; with ``params.seed`` it fixes the noise.
    occluders : vertical cylinders on the floor (``occlusion.Cylinder``) that hide
        a marker when ``params.occlusion`` is true; the other markers (radius
        ``MARKER_RADIUS_M``) hide it too.

    Returns
    -------
    features_px : (2r,) ``[u1, v1, u2, v2, …]`` (px) with noise; NaN for an
        invalid marker.
    valid : (r,) 1.0 if the marker is seen, else 0.0. Validity is decided on the
        noise-free geometry: behind the camera (ᶜz <= min_depth_m), outside
        the image (|u| > width/2 or |v| > height/2), too far to be detected (its
        image smaller than the detector's ``min_area_px``), or, with ``params.occlusion``,
        hidden behind an occluder or another marker.
    """
    r = params.num_markers
    p_WM = np.asarray(p_WM, dtype=float).reshape(r, 3)
    R_WC = np.asarray(R_WC, dtype=float).reshape(3, 3)
    p_CM = (p_WM - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ R_WC  # rows R_CW (p_WM − p_WC)
    seen = visible(p_CM, params.focal_px, params.width_px, params.height_px, params.min_depth_m)
    seen &= marker_image_area_px(p_CM[:, 2], params.focal_px) >= DETECTOR_MIN_AREA_PX
    if params.occlusion:
        seen &= ~occluded_markers(p_WC, p_WM, occluders, MARKER_RADIUS_M)
    xi = np.full((r, 2), np.nan)
    xi[seen] = project(p_CM[seen], params.focal_px)
    # The noise of frame k does not depend on which markers are seen.
    return xi.reshape(-1) + pixel_noise(params, frame_index), seen.astype(float)
