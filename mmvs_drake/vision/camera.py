"""A geometric camera: projected marker pixels with noise, frame rate and latency.

Faults of a camera are data of its :class:`CameraParams`, all off by default:
pixel noise (``noise_std_px``, also applied to the rendered camera's
detections), latency (``latency_frames``), dropped frames in bursts
(``drop_probability``, ``drop_burst_frames``: :func:`frame_dropped`), markers
lost in time windows (``marker_loss``, :class:`MarkerLoss`) and, for the
geometric camera, occlusion of the line of sight by the scene's obstacle and
by the other markers (``occlusion``, ``occlusion.py``). A dropped frame or a
lost marker is invalid (``valid`` = 0) with NaN features, like a marker out of
view. Every random draw is seeded by ``seed`` and the frame index.

The mathematics is :func:`geometric_camera_frame_by_marker`;
:class:`GeometricCamera` is the thin Drake adapter. The rendered camera plus
marker detector (``rendered_camera.py``, ``detector.py``) has the same output
ports, so the rest of the diagram does not know which one it got.

Conventions: pixels from the principal point, u right, v down,
``ξ_i = f·[ᶜx/ᶜz, ᶜy/ᶜz]`` (``projection.py``); markers are ordered marker 1
(upper) first.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.
import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, DiscreteValues, LeafSystem

from mmvs_drake.checks import require_nonnegative, require_offset, require_positive
from mmvs_drake.robot.models import MARKER_RADIUS_M
from mmvs_drake.vision.occlusion import Cylinder, occluded_markers
from mmvs_drake.vision.projection import NUM_MARKERS

#: Third entry of the seed of the drop draws (the pixel noise of frame k uses ``[seed, k]``).
DROP_STREAM = 1


def _require_int(name: str, value: int, minimum: int) -> None:
    """Raise ``ValueError`` unless ``value`` is an integer >= ``minimum``."""
    if isinstance(value, bool) or not isinstance(value, (int, np.integer)):
        raise ValueError(f"{name} must be an integer, got {value!r}")
    if value < minimum:
        raise ValueError(f"{name} must be >= {minimum}, got {value!r}")


@dataclass
class MarkerLoss:
    """A marker that the camera does not see during a time window (a fault).

    Attributes
    ----------
    marker : the marker's number, 1 (upper) … r.
    start_s, end_s : frames taken at start_s <= t < end_s (s) lose it.
    """

    marker: int = 1
    start_s: float = 0.0
    end_s: float = 0.0

    def validate(self, prefix: str = "camera.marker_loss[0]", num_markers: int = NUM_MARKERS):
        """Raise ``ValueError`` naming the first invalid field."""
        _require_int(f"{prefix}.marker", self.marker, 1)
        if self.marker > num_markers:
            raise ValueError(f"{prefix}.marker must be <= {num_markers}, got {self.marker}")
        require_nonnegative(f"{prefix}.start_s", self.start_s)
        if not np.isfinite(self.end_s) or self.end_s <= self.start_s:
            raise ValueError(
                f"{prefix}.end_s must be > {prefix}.start_s ({self.start_s!r}), got {self.end_s!r}"
            )


@dataclass
class CameraParams:
    """Intrinsics and timing of the (geometric or rendered) camera.

    Attributes
    ----------
    width_px, height_px : image size (px); the principal point is its centre.
    focal_px : focal length f (px); 640×480 and f = 550 px are our choice
        (docs/paper.md#our-choices).
    rate_hz : frame rate (Hz); frames are taken at t = capture_offset_s + k / rate_hz.
    capture_offset_s : time of the first frame (s), 0 <= capture_offset_s < 1/rate_hz.
    noise_std_px : standard deviation of the Gaussian noise added to every
        pixel coordinate (px), independent per coordinate and frame.
    latency_frames : whole frames between taking an image and its features
        appearing on the outputs (0: the output at frame k is image k).
    seed : seed of the pixel noise; the noise of frame k is drawn from
        ``np.random.default_rng([seed, k])``, so runs are reproducible.
    min_depth_m : a marker with ᶜz <= min_depth_m is not seen (m).
    num_markers : number r of markers (the paper uses 2).
    drop_probability : probability p (0…1) that a drop of frames starts at a frame
        (:func:`frame_dropped`); 0: no drops.
    drop_burst_frames : length B (frames, >= 1) of a drop.
    marker_loss : time windows in which a marker is not seen (:class:`MarkerLoss`).
    occlusion : whether the geometric camera tests the line of sight to each
        marker against the occluders it is given and the other markers.
    calibration : the camera's calibration file (:mod:`~mmvs_drake.vision.calibration`:
        a path, a package URL or a shipped name); empty: the ideal pinhole, no lens.
    undistort : whether the features are undistorted through the calibration before
        they leave the camera (false: the lens's distortion stays in, an ablation).
    """

    width_px: int = 640
    height_px: int = 480
    focal_px: float = 550.0
    rate_hz: float = 30.0
    capture_offset_s: float = 0.0
    noise_std_px: float = 0.5
    latency_frames: int = 0
    seed: int = 0
    min_depth_m: float = 0.05
    num_markers: int = NUM_MARKERS
    drop_probability: float = 0.0
    drop_burst_frames: int = 1
    marker_loss: list[MarkerLoss] = field(default_factory=list)
    occlusion: bool = False
    calibration: str = ""
    undistort: bool = True

    def __post_init__(self) -> None:
        self.validate()

    @property
    def lens(self):
        """The :class:`~mmvs_drake.vision.calibration.CameraCalibration` of
        :attr:`calibration`, or None for the ideal pinhole."""
        if not self.calibration:
            return None
        from mmvs_drake.vision.calibration import load_calibration

        return load_calibration(self.calibration)

    def validate(self, prefix: str = "camera") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_positive(f"{prefix}.width_px", self.width_px)
        require_positive(f"{prefix}.height_px", self.height_px)
        require_positive(f"{prefix}.focal_px", self.focal_px)
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_offset(f"{prefix}.capture_offset_s", self.capture_offset_s, self.rate_hz)
        require_nonnegative(f"{prefix}.noise_std_px", self.noise_std_px)
        _require_int(f"{prefix}.latency_frames", self.latency_frames, 0)
        _require_int(f"{prefix}.seed", self.seed, 0)
        require_nonnegative(f"{prefix}.min_depth_m", self.min_depth_m)
        _require_int(f"{prefix}.num_markers", self.num_markers, 1)
        p = self.drop_probability
        if not (np.isfinite(p) and 0.0 <= p <= 1.0):
            raise ValueError(f"{prefix}.drop_probability must be in [0, 1], got {p!r}")
        _require_int(f"{prefix}.drop_burst_frames", self.drop_burst_frames, 1)
        for i, loss in enumerate(self.marker_loss):
            loss.validate(f"{prefix}.marker_loss[{i}]", self.num_markers)
        if not isinstance(self.occlusion, bool):
            raise ValueError(f"{prefix}.occlusion must be true or false, got {self.occlusion!r}")
        if not isinstance(self.undistort, bool):
            raise ValueError(f"{prefix}.undistort must be true or false, got {self.undistort!r}")
        if self.calibration:
            try:
                lens = self.lens
            except (FileNotFoundError, ValueError) as err:
                raise ValueError(f"{prefix}.calibration: {err}") from None
            if (lens.width_px, lens.height_px) != (self.width_px, self.height_px):
                raise ValueError(
                    f"{prefix}.calibration {self.calibration!r} is for {lens.width_px}×"
                    f"{lens.height_px} px images; the camera's are {self.width_px}×"
                    f"{self.height_px} (camera.config.width, height)"
                )

    def frame_time_s(self, frame_index: int) -> float:
        """Time (s) at which frame ``frame_index`` is taken."""
        return self.capture_offset_s + frame_index / self.rate_hz


def pixel_noise(params: CameraParams, frame_index: int) -> np.ndarray:
    """The pixel noise (2r, px) of frame k: ``default_rng([seed, k])``, std ``noise_std_px``."""
    rng = np.random.default_rng([int(params.seed), int(frame_index)])
    return (rng.normal(0.0, 1.0, (params.num_markers, 2)) * params.noise_std_px).reshape(-1)


def corner_noise(params: CameraParams, frame_index: int) -> np.ndarray:
    """The pixel noise (8r, px) of the tags' corners in frame k: ``default_rng([seed, k])``,
    std ``noise_std_px``, independent per corner and coordinate."""
    rng = np.random.default_rng([int(params.seed), int(frame_index)])
    return (rng.normal(0.0, 1.0, (4 * params.num_markers, 2)) * params.noise_std_px).reshape(-1)


def frame_dropped(params: CameraParams, frame_index: int) -> bool:
    """Whether frame k is dropped: a drop started at one of the last ``drop_burst_frames`` frames.

    A drop starts at frame j with probability p = ``drop_probability``, drawn from
    ``default_rng([seed, j, DROP_STREAM])``: a pure function of the seed and
    the frame index (no state), so runs are reproducible. A fraction
    1 − (1 − p)^B of the frames is dropped (B = ``drop_burst_frames``).
    """
    if params.drop_probability <= 0.0:
        return False
    first = max(0, int(frame_index) - params.drop_burst_frames + 1)
    return any(
        np.random.default_rng([int(params.seed), j, DROP_STREAM]).random()
        < params.drop_probability
        for j in range(first, int(frame_index) + 1)
    )


def frame_faults(
    features_px: np.ndarray, valid: np.ndarray, params: CameraParams, frame_index: int
) -> tuple[np.ndarray, np.ndarray]:
    """Frame k after its drop and marker-loss faults: lost markers invalid with NaN features.

    Parameters
    ----------
    features_px : (2r,) ``[u1, v1, u2, v2, …]`` (px) of the frame.
    valid : (r,) 1.0 / 0.0 per marker.
    params : the camera's parameters (``drop_*``, ``marker_loss``, ``seed``).
    frame_index : index k of the frame, taken at :meth:`CameraParams.frame_time_s`.
    """
    if params.drop_probability <= 0.0 and not params.marker_loss:  # no fault of this kind
        return np.array(features_px, dtype=float).reshape(-1), np.array(valid, dtype=float)
    features = np.array(features_px, dtype=float).reshape(-1, 2)
    valid = np.array(valid, dtype=float)
    lost = np.zeros(params.num_markers, dtype=bool)
    if frame_dropped(params, frame_index):
        lost[:] = True
    t = params.frame_time_s(frame_index)
    for loss in params.marker_loss:
        if loss.start_s <= t < loss.end_s:
            lost[loss.marker - 1] = True
    features[lost] = np.nan
    valid[lost] = 0.0
    return features.reshape(-1), valid


#: Smallest image area (px) of a detectable marker: the default of the rendered
#: camera's ``DetectorParams.min_area_px``, and the geometric camera does not see a
#: marker it could not detect (beyond about 8.5 m at f = 550 px).
DETECTOR_MIN_AREA_PX = 12


def geometric_camera_frame_by_marker(
    R_WC: np.ndarray,
    p_WC: np.ndarray,
    p_WM: np.ndarray,
    params: CameraParams,
    frame_index: int,
    occluders: Sequence[Cylinder] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """Features and validity of one frame (before the faults of :func:`frame_faults`).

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
        image ``π (f R/ᶜz)²`` smaller than the detector's ``min_area_px``), or, with
        ``params.occlusion``, hidden behind an occluder or another marker.

    One marker at a time in floats: the pinhole ``f·x/z`` of
    :func:`~mmvs_drake.vision.projection.project` and the image test of
    :func:`~mmvs_drake.vision.projection.visible`, written out.
    """
    r = params.num_markers
    p_WM = np.asarray(p_WM, dtype=float).reshape(r, 3)
    p_CM = (p_WM - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ R_WC  # rows R_CW (p_WM − p_WC)
    f, half_w, half_h = float(params.focal_px), 0.5 * params.width_px, 0.5 * params.height_px
    xi, seen = [], []
    for x, y, z in p_CM.tolist():
        u = v = math.nan
        ok = math.isfinite(x) and math.isfinite(y) and math.isfinite(z) and z > params.min_depth_m
        if ok:
            u, v = f * x / z, f * y / z
            area = math.pi * (f * MARKER_RADIUS_M / z) ** 2
            ok = abs(u) <= half_w and abs(v) <= half_h and area >= DETECTOR_MIN_AREA_PX
        xi += [u, v] if ok else [math.nan, math.nan]
        seen.append(ok)
    features, seen = np.array(xi), np.array(seen)
    if params.occlusion:  # (a marker out of view has NaN features already)
        seen &= ~occluded_markers(p_WC, p_WM, occluders, MARKER_RADIUS_M)
        features[np.repeat(~seen, 2)] = np.nan
    return features + pixel_noise(params, frame_index), seen.astype(float)


#: The geometric camera's model of a tag detector: a tag is seen when each side of its
#: image is at least ``TAG_MIN_SIDE_PX`` long and its normal makes at most
#: ``TAG_MAX_VIEW_ANGLE_DEG`` with the line of sight (docs/vision.md#the-geometric-camera).
TAG_MIN_SIDE_PX = 16.0
TAG_MAX_VIEW_ANGLE_DEG = 75.0


def _inside_image(pixels: np.ndarray, params: CameraParams) -> np.ndarray:
    """Which pixels (N, 2, OpenCV's coordinates) lie on the image (its border included)."""
    x, y = pixels[:, 0], pixels[:, 1]
    return (
        np.isfinite(x)
        & np.isfinite(y)
        & (x >= -0.5)
        & (x <= params.width_px - 0.5)
        & (y >= -0.5)
        & (y <= params.height_px - 0.5)
    )


def geometric_camera_frame_lens(
    R_WC: np.ndarray,
    p_WC: np.ndarray,
    p_WM: np.ndarray,
    params: CameraParams,
    frame_index: int,
    occluders: Sequence[Cylinder] = (),
) -> tuple[np.ndarray, np.ndarray]:
    """:func:`geometric_camera_frame_by_marker` through the calibrated lens of ``params``.

    A marker's centre is projected through K and D (``cv2.projectPoints``), seen when
    that pixel is on the image, gets the pixel noise there (where a detector's errors
    are), and is taken to the ideal camera's features by ``cv2.undistortPoints``
    (``params.undistort``; without it the distortion stays in): what the rendered
    camera's detector does.
    """
    from mmvs_drake.vision.calibration import pixels_to_features, project_pixels

    lens = params.lens
    r = params.num_markers
    p_WM = np.asarray(p_WM, dtype=float).reshape(r, 3)
    p_CM = (p_WM - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ R_WC
    seen = np.all(np.isfinite(p_CM), axis=1) & (p_CM[:, 2] > params.min_depth_m)
    pixels = np.full((r, 2), np.nan)
    if np.any(seen):
        pixels[seen] = project_pixels(p_CM[seen], lens)
        area = np.pi * (lens.fx * MARKER_RADIUS_M / p_CM[seen, 2]) ** 2
        seen[seen] = _inside_image(pixels[seen], params) & (area >= DETECTOR_MIN_AREA_PX)
    if params.occlusion:
        seen &= ~occluded_markers(p_WC, p_WM, occluders, MARKER_RADIUS_M)
    pixels[~seen] = np.nan
    noisy = pixels + pixel_noise(params, frame_index).reshape(r, 2)
    features = pixels_to_features(noisy, lens, params.focal_px, params.undistort)
    return features.reshape(-1), seen.astype(float)


def tag_corner_pixels(p_CP: np.ndarray, params: CameraParams) -> np.ndarray:
    """(N, 2) pixels (OpenCV's coordinates) of points of C (N, 3, in front): through the
    lens of ``params``, or the ideal pinhole ``f·[x/z, y/z]`` + the image centre."""
    p = np.asarray(p_CP, dtype=float).reshape(-1, 3)
    lens = params.lens
    if lens is not None:
        from mmvs_drake.vision.calibration import project_pixels

        return project_pixels(p, lens)
    centre = 0.5 * (np.array([params.width_px, params.height_px]) - 1.0)
    return params.focal_px * p[:, :2] / p[:, 2:3] + centre


def tag_centres(corners: np.ndarray) -> np.ndarray:
    """(r, 2) intersections of the diagonals 0–2 and 1–3 of each tag's corners (r, 4, 2):
    the image of the square's centre under a pinhole (NaN when the corners are)."""
    c = np.asarray(corners, dtype=float).reshape(-1, 4, 2)
    a, b = c[:, 0], c[:, 2]
    p, q = c[:, 1], c[:, 3]
    d1, d2 = b - a, q - p
    denominator = d1[:, 0] * d2[:, 1] - d1[:, 1] * d2[:, 0]
    w = p - a
    with np.errstate(divide="ignore", invalid="ignore"):
        s = (w[:, 0] * d2[:, 1] - w[:, 1] * d2[:, 0]) / denominator
    return a + s[:, None] * d1


def image_to_features(
    pixels: np.ndarray,
    camera: CameraParams,
    calibration,
) -> np.ndarray:
    """(N, 2) features of the ideal camera of pixels (N, 2, OpenCV's coordinates): through
    the calibration (``camera.undistort``), or from the image centre without one."""
    x = np.asarray(pixels, dtype=float).reshape(-1, 2)
    if calibration is None:
        centre = 0.5 * (np.array([camera.width_px, camera.height_px]) - 1.0)
        return x - centre
    from mmvs_drake.vision.calibration import pixels_to_features

    return pixels_to_features(x, calibration, camera.focal_px, camera.undistort)


def tag_frame(
    corners_px: np.ndarray,
    found: np.ndarray,
    camera: CameraParams,
    calibration,
    frame_index: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Steps 2–4 of the module docstring for one frame of detected corners.

    Returns
    -------
    features_px : (2r,) ``[u1, v1, u2, v2]`` of the tags' centres (ideal camera, px),
        NaN where not found.
    valid : (r,) 1.0 / 0.0.
    corners_features_px : (8r,) the corners in the ideal camera (px), marker by marker,
        corner by corner ``[u, v]``; NaN where not found.
    """
    r = len(found)
    noisy = np.asarray(corners_px, dtype=float).reshape(-1, 2) + corner_noise(
        camera, frame_index
    ).reshape(-1, 2)
    corners = image_to_features(noisy, camera, calibration).reshape(r, 4, 2)
    corners[~np.asarray(found, dtype=bool)] = np.nan
    return tag_centres(corners).reshape(-1), np.asarray(found, dtype=float), corners.reshape(-1)


def geometric_tag_frame(
    R_WC: np.ndarray,
    p_WC: np.ndarray,
    corners_W: np.ndarray,
    params: CameraParams,
    frame_index: int,
    occluders: Sequence[Cylinder] = (),
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One frame of the tags' corners and centres, as the rendered camera's tag detector
    gives them (``vision/tag_detector.py``): projected (through the lens, if any), noise
    on each corner's pixel, undistorted into the ideal camera, the centre the
    intersection of the diagonals.

    Parameters
    ----------
    R_WC, p_WC : the camera frame C in W (3×3, 3 m).
    corners_W : (r, 4, 3) or (12r,) the tags' corners in W (m), marker 1 first, in the
        order of :func:`~mmvs_drake.vision.markers.tag_corners_G`.
    params : the camera (its lens: ``params.calibration``).
    frame_index : k, the noise's draw (:func:`corner_noise`).
    occluders : cylinders that hide a tag when ``params.occlusion`` (any corner's line of
        sight blocked).

    Returns
    -------
    features_px : (2r,) ``[u1, v1, u2, v2]`` of the centres (px), NaN where not seen.
    valid : (r,) 1.0 where seen: every corner in front (ᶜz > ``min_depth_m``) and on the
        image, the tag facing the camera within ``TAG_MAX_VIEW_ANGLE_DEG``, each side of its
        image at least ``TAG_MIN_SIDE_PX``, and (``params.occlusion``) not occluded.
    corners_px : (8r,) the corners in the ideal camera (px), NaN where not seen.
    """
    r = params.num_markers
    corners_W = np.asarray(corners_W, dtype=float).reshape(r, 4, 3)
    p_CP = (corners_W.reshape(-1, 3) - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ R_WC
    p_CP = p_CP.reshape(r, 4, 3)
    seen = np.all(np.isfinite(p_CP), axis=(1, 2)) & np.all(
        p_CP[:, :, 2] > params.min_depth_m, axis=1
    )
    pixels = np.full((r, 4, 2), np.nan)
    cos_max = np.cos(np.radians(TAG_MAX_VIEW_ANGLE_DEG))
    for k in np.flatnonzero(seen):
        pixels[k] = tag_corner_pixels(p_CP[k], params)
        centre = p_CP[k].mean(axis=0)
        away = np.cross(p_CP[k, 1] - p_CP[k, 0], p_CP[k, 3] - p_CP[k, 0])  # along −z_G
        facing = away @ centre / (np.linalg.norm(away) * np.linalg.norm(centre))
        sides = np.linalg.norm(pixels[k] - np.roll(pixels[k], -1, axis=0), axis=1)
        seen[k] = (
            bool(np.all(_inside_image(pixels[k], params)))
            and facing >= cos_max
            and float(np.min(sides)) >= TAG_MIN_SIDE_PX
        )
    if params.occlusion:
        blocked = occluded_markers(p_WC, corners_W.reshape(-1, 3), occluders, 0.0)
        seen &= ~blocked.reshape(r, 4).any(axis=1)
    return tag_frame(pixels, seen, params, params.lens, frame_index)


class FeatureCamera(LeafSystem):
    """Base of the cameras: a latency buffer of frames and the feature output ports.

    Subclasses declare their input ports, then call :meth:`_declare_frames`,
    which schedules their ``_update(context, discrete_state)`` at
    ``capture_offset_s + k / rate_hz``; there they compute one frame and
    :meth:`_push_frame` it. State: discrete group ``frame_counter``
    (frames taken so far) and a buffer of ``latency_frames + 1`` frames
    ``[features (2r), valid (r)]``, newest first; the outputs show the oldest
    frame of the buffer, so a latency of L frames delays the features by
    exactly L frames. As with every Drake discrete update, the new values are
    seen just after the frame instant.

    Output ports (functions of the discrete state only: no direct feedthrough)
    ------------
    features_px : (2r) ``[u1, v1, u2, v2, …]`` (px), NaN for invalid markers
        and before the first frame reaches the output.
    valid : (r) 1.0 / 0.0 per marker.
    frame_index : (1) index k of the frame on the outputs (taken at k/rate_hz),
        −1 before the first one.
    """

    def _declare_frames(self, camera: CameraParams, corners: bool = False) -> None:
        """``corners``: the frames carry the tags' corners too (8r), on ``tag_corners_px``."""
        r = camera.num_markers
        self._r = r
        self._fault_params = camera
        self._corners = 8 * r if corners else 0
        self._slot = 3 * r + self._corners
        self._slots = camera.latency_frames + 1
        self._counter = self.DeclareDiscreteState(1)
        empty_slot = np.concatenate([np.full(2 * r, np.nan), np.zeros(r)])
        if corners:
            empty_slot = np.concatenate([empty_slot, np.full(8 * r, np.nan)])
        self._buffer = self.DeclareDiscreteState(np.tile(empty_slot, self._slots))
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / camera.rate_hz, camera.capture_offset_s, self._update
        )
        state_only = {self.xd_ticket()}
        self.DeclareVectorOutputPort(
            "features_px", 2 * r, self._calc_features, prerequisites_of_calc=state_only
        )
        self.DeclareVectorOutputPort(
            "valid", r, self._calc_valid, prerequisites_of_calc=state_only
        )
        self.DeclareVectorOutputPort(
            "frame_index", 1, self._calc_frame_index, prerequisites_of_calc=state_only
        )
        if corners:
            self.DeclareVectorOutputPort(
                "tag_corners_px", 8 * r, self._calc_corners, prerequisites_of_calc=state_only
            )

    def _frame_count(self, context: Context) -> int:
        """Index k of the frame being taken now (frames taken so far)."""
        return int(context.get_discrete_state(self._counter).GetAtIndex(0))

    def _push_frame(
        self, context: Context, discrete_state: DiscreteValues, features, valid, corners=None
    ) -> None:
        """Pushes one frame; ``corners`` (8r) with a camera declared with corners (NaN for
        the markers the frame's faults lose)."""
        state = context.get_discrete_state()  # both groups, each read by one call
        k = int(state.get_value(self._counter)[0])
        features, valid = frame_faults(features, valid, self._fault_params, k)
        old = state.get_value(self._buffer)
        if self._corners:
            corners = np.array(corners, dtype=float).reshape(self._r, 8)
            corners[valid < 0.5] = np.nan
            new = np.concatenate([features, valid, corners.reshape(-1), old[: -self._slot]])
        else:
            new = np.concatenate([features, valid, old[: -self._slot]])
        discrete_state.set_value(self._buffer, new)
        discrete_state.set_value(self._counter, np.array([k + 1.0]))

    def _oldest(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._buffer).get_value()[-self._slot :]

    def _calc_features(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._oldest(context)[: 2 * self._r])

    def _calc_valid(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._oldest(context)[2 * self._r : 3 * self._r])

    def _calc_corners(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._oldest(context)[3 * self._r :])

    def _calc_frame_index(self, context: Context, output: BasicVector) -> None:
        shown = self._frame_count(context) - self._slots
        output.SetAtIndex(0, shown if shown >= 0 else -1.0)


class GeometricCamera(FeatureCamera):
    """Pinhole camera of the markers, discrete at ``params.rate_hz``.

    Input ports
    -----------
    X_WC : abstract ``RigidTransform``, pose of the camera frame C in W.
    p_WM : (3r) world positions of the markers (m), marker 1 first (spheres).
    tag_corners_W : (12r) world positions of the tags' corners (m), marker 1 first, in
        the order of ``markers.tag_corners_G`` (tags, instead of ``p_WM``).

    Output ports ``features_px``, ``valid``, ``frame_index`` and the frame
    buffer (latency) are those of :class:`FeatureCamera`; frame k is
    :func:`geometric_camera_frame_by_marker` at ``k / rate_hz`` (through the lens:
    :func:`geometric_camera_frame_lens`; tags: :func:`geometric_tag_frame`, with the
    output ``tag_corners_px`` (8r)).

    Parameters
    ----------
    params : the camera's parameters (defaults if None).
    occluders : vertical cylinders on the floor (``occlusion.Cylinder``: centre
        (x, y) in W, radius, height, m) that hide markers when ``params.occlusion``.
    tags : whether the markers are tags (their corners are projected).
    """

    def __init__(
        self,
        params: CameraParams | None = None,
        occluders: Sequence[Cylinder] = (),
        tags: bool = False,
    ):
        super().__init__()
        self._params = params if params is not None else CameraParams()
        self._params.validate()
        self._occluders = tuple((tuple(c), float(r), float(h)) for c, r, h in occluders)
        self._tags = bool(tags)
        r = self._params.num_markers
        self._X_WC_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform())
        )
        if self._tags:
            self._corners_port = self.DeclareVectorInputPort("tag_corners_W", 12 * r)
        else:
            self._p_WM_port = self.DeclareVectorInputPort("p_WM", 3 * r)
        self._declare_frames(self._params, corners=self._tags)

    @property
    def params(self) -> CameraParams:
        return self._params

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        X_WC: RigidTransform = self._X_WC_port.Eval(context)
        R_WC, p_WC, k = X_WC.rotation().matrix(), X_WC.translation(), self._frame_count(context)
        if self._tags:
            corners_W = self._corners_port.Eval(context)
            frame = geometric_tag_frame(R_WC, p_WC, corners_W, self._params, k, self._occluders)
            self._push_frame(context, discrete_state, *frame)
            return
        frame_by = (
            geometric_camera_frame_by_marker
            if not self._params.calibration
            else geometric_camera_frame_lens
        )
        features, valid = frame_by(
            R_WC, p_WC, self._p_WM_port.Eval(context), self._params, k, self._occluders
        )
        self._push_frame(context, discrete_state, features, valid)
