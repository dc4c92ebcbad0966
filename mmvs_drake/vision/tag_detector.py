"""Fiducial detector: the tags' corners and centres in a colour image, by ``cv2.aruco``.

The mathematics is plain functions (:func:`detect_tags`; steps 2–4 below are the camera's
measurement model of a tag, :func:`~mmvs_drake.vision.camera.tag_frame`, which the
geometric camera shares); :class:`TagDetector` is the thin Drake adapter with the ports
and timing of the other cameras (``features_px``, ``valid``, ``frame_index``) and the
tags' corners (``tag_corners_px``), so the controllers do not know whether their features
come from spheres or tags, from geometry or from images.

Why ``cv2.aruco`` (OpenCV's objdetect, ``opencv-python-headless``) rather than
``pupil-apriltags``: one library gives both families the scenarios offer (AprilTag
tag16h5 … tag36h11 and every ArUco dictionary) and also the calibration, undistortion and
IPPE pose estimation (``cv2.undistortPoints``, ``cv2.solvePnPGeneric``) the rest of the
pipeline needs; it is one wheel on every platform with no compiler, and its detections
come with OpenCV's corner order and pixel convention, which ``solvePnP`` expects.
``pupil-apriltags`` (the AprilTag 3 C library) detects AprilTags only and would add
a second pixel convention and corner order to keep in step.

One frame:

1. detect: ``ArucoDetector.detectMarkers`` on the grey image, the corners refined to
   sub-pixel (``DetectorParams.corner_refinement``); a marker is found when its id is
   detected exactly once;
2. the pixel noise of the camera (``camera.noise_std_px``, seeded per frame) is added to
   the corners, in the distorted image where a detector's errors are;
3. the corners are undistorted into the ideal camera's features
   (:func:`~mmvs_drake.vision.calibration.pixels_to_features`; without a calibration the
   image is the ideal pinhole's: pixels from the image centre);
4. a tag's centre is the intersection of its diagonals (the image of the square's centre
   under any pinhole view, :func:`~mmvs_drake.vision.camera.tag_centres`), marker 1's
   ``(u1, v1)``, marker 2's
   ``(u2, v2)``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, DiscreteValues
from pydrake.systems.sensors import ImageRgba8U

from mmvs_drake.vision.calibration import CameraCalibration
from mmvs_drake.vision.camera import CameraParams, FeatureCamera, tag_frame
from mmvs_drake.vision.markers import TagMarkers, dictionary_name

#: ``DetectorParams.corner_refinement`` → the ``cv2.aruco.CORNER_REFINE_*`` name.
CORNER_REFINEMENTS = {
    "none": "CORNER_REFINE_NONE",
    "subpix": "CORNER_REFINE_SUBPIX",
    "contour": "CORNER_REFINE_CONTOUR",
    "apriltag": "CORNER_REFINE_APRILTAG",
}


@dataclass
class TagDetectorParams:
    """Settings of ``cv2.aruco``'s detector (the others are OpenCV's defaults).

    Attributes
    ----------
    corner_refinement : ``subpix`` (``cornerSubPix`` on the corners, the default),
        ``contour``, ``apriltag`` or ``none`` (docs/vision.md#detection).
    """

    corner_refinement: str = "subpix"

    def validate(self, prefix: str = "detector") -> None:
        if self.corner_refinement not in CORNER_REFINEMENTS:
            raise ValueError(
                f"{prefix}.corner_refinement must be one of {list(CORNER_REFINEMENTS)}, "
                f"got {self.corner_refinement!r}"
            )


def make_aruco_detector(markers: TagMarkers, params: TagDetectorParams | None = None):
    """A ``cv2.aruco.ArucoDetector`` for the markers' dictionary."""
    import cv2

    params = params if params is not None else TagDetectorParams()
    params.validate()
    dictionary = cv2.aruco.getPredefinedDictionary(getattr(cv2.aruco, dictionary_name(markers)))
    settings = cv2.aruco.DetectorParameters()
    settings.cornerRefinementMethod = getattr(
        cv2.aruco, CORNER_REFINEMENTS[params.corner_refinement]
    )
    return cv2.aruco.ArucoDetector(dictionary, settings)


def detect_tags(rgba: np.ndarray, detector, ids) -> tuple[np.ndarray, np.ndarray]:
    """The corners of the tags ``ids`` in one image.

    Parameters
    ----------
    rgba : (H, W, 4) or (H, W, 3) uint8 image, or (H, W) grey.
    detector : a ``cv2.aruco.ArucoDetector`` (:func:`make_aruco_detector`).
    ids : the ids of markers 1 … r.

    Returns
    -------
    corners_px : (r, 4, 2) pixels in OpenCV's coordinates (the centre of pixel (i, j) at
        (j, i)), top-left, top-right, bottom-right, bottom-left; NaN where not found.
    found : (r,) bool, the ids detected exactly once.
    """
    import cv2

    image = np.asarray(rgba)
    if image.ndim == 3:
        code = cv2.COLOR_RGBA2GRAY if image.shape[2] == 4 else cv2.COLOR_RGB2GRAY
        image = cv2.cvtColor(image, code)
    detected, detected_ids, _ = detector.detectMarkers(image)
    flat = [] if detected_ids is None else [int(i) for i in np.asarray(detected_ids).ravel()]
    corners = np.full((len(ids), 4, 2), np.nan)
    found = np.zeros(len(ids), dtype=bool)
    for k, tag_id in enumerate(ids):
        if flat.count(int(tag_id)) == 1:
            corners[k] = np.asarray(detected[flat.index(int(tag_id))], dtype=float).reshape(4, 2)
            found[k] = True
    return corners, found


class TagDetector(FeatureCamera):
    """Detects the tags in the camera's colour image, discrete at ``camera.rate_hz``.

    The timing, the latency buffer and the faults are those of the other cameras
    (:class:`~mmvs_drake.vision.camera.FeatureCamera`); the buffer holds the corners too.

    Input ports
    -----------
    color_image : abstract ``ImageRgba8U`` (the lens's image with a calibration).

    Output ports (functions of the discrete state only)
    ------------
    features_px : (2r) the tags' centres ``[u1, v1, u2, v2]`` (ideal camera, px).
    valid : (r) 1.0 / 0.0 per marker.
    frame_index : (1) index of the frame on the outputs, −1 before the first.
    tag_corners_px : (8r) the corners (ideal camera, px), NaN where not valid.
    """

    def __init__(
        self,
        camera: CameraParams,
        markers: TagMarkers,
        calibration: CameraCalibration | None = None,
        params: TagDetectorParams | None = None,
    ):
        super().__init__()
        camera.validate()
        self._camera, self._markers, self._calibration = camera, markers, calibration
        self._detector = make_aruco_detector(markers, params)
        self._image_port = self.DeclareAbstractInputPort(
            "color_image", AbstractValue.Make(ImageRgba8U(camera.width_px, camera.height_px))
        )
        self._declare_frames(camera, corners=True)

    @property
    def camera_params(self) -> CameraParams:
        return self._camera

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        image: ImageRgba8U = self._image_port.Eval(context)
        if image.width() != self._camera.width_px or image.height() != self._camera.height_px:
            raise ValueError(
                f"color_image must be {self._camera.width_px}×{self._camera.height_px} px, "
                f"got {image.width()}×{image.height()}"
            )
        corners, found = detect_tags(image.data, self._detector, self._markers.ids)
        k = self._frame_count(context)
        features, valid, corners_px = tag_frame(corners, found, self._camera, self._calibration, k)
        self._push_frame(context, discrete_state, features, valid, corners_px)
