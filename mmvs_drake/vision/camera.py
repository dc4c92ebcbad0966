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

    def __post_init__(self) -> None:
        self.validate()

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

    def frame_time_s(self, frame_index: int) -> float:
        """Time (s) at which frame ``frame_index`` is taken."""
        return self.capture_offset_s + frame_index / self.rate_hz


def pixel_noise(params: CameraParams, frame_index: int) -> np.ndarray:
    """The pixel noise (2r, px) of frame k: ``default_rng([seed, k])``, std ``noise_std_px``."""
    rng = np.random.default_rng([int(params.seed), int(frame_index)])
    return (rng.normal(0.0, 1.0, (params.num_markers, 2)) * params.noise_std_px).reshape(-1)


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

    def _declare_frames(self, camera: CameraParams) -> None:
        r = camera.num_markers
        self._r = r
        self._fault_params = camera
        self._slot = 3 * r
        self._slots = camera.latency_frames + 1
        self._counter = self.DeclareDiscreteState(1)
        empty_slot = np.concatenate([np.full(2 * r, np.nan), np.zeros(r)])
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

    def _frame_count(self, context: Context) -> int:
        """Index k of the frame being taken now (frames taken so far)."""
        return int(context.get_discrete_state(self._counter).GetAtIndex(0))

    def _push_frame(
        self, context: Context, discrete_state: DiscreteValues, features, valid
    ) -> None:
        state = context.get_discrete_state()  # both groups, each read by one call
        k = int(state.get_value(self._counter)[0])
        features, valid = frame_faults(features, valid, self._fault_params, k)
        old = state.get_value(self._buffer)
        new = np.concatenate([features, valid, old[: -self._slot]])
        discrete_state.set_value(self._buffer, new)
        discrete_state.set_value(self._counter, np.array([k + 1.0]))

    def _oldest(self, context: Context) -> np.ndarray:
        return context.get_discrete_state(self._buffer).get_value()[-self._slot :]

    def _calc_features(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._oldest(context)[: 2 * self._r])

    def _calc_valid(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._oldest(context)[2 * self._r :])

    def _calc_frame_index(self, context: Context, output: BasicVector) -> None:
        shown = self._frame_count(context) - self._slots
        output.SetAtIndex(0, shown if shown >= 0 else -1.0)


class GeometricCamera(FeatureCamera):
    """Pinhole camera of the markers, discrete at ``params.rate_hz``.

    Input ports
    -----------
    X_WC : abstract ``RigidTransform``, pose of the camera frame C in W.
    p_WM : (3r) world positions of the markers (m), marker 1 first.

    Output ports ``features_px``, ``valid``, ``frame_index`` and the frame
    buffer (latency) are those of :class:`FeatureCamera`; frame k is
    :func:`geometric_camera_frame_by_marker` at ``k / rate_hz``.

    Parameters
    ----------
    params : the camera's parameters (defaults if None).
    occluders : vertical cylinders on the floor (``occlusion.Cylinder``: centre
        (x, y) in W, radius, height, m) that hide markers when ``params.occlusion``.
    """

    def __init__(self, params: CameraParams | None = None, occluders: Sequence[Cylinder] = ()):
        super().__init__()
        self._params = params if params is not None else CameraParams()
        self._params.validate()
        self._occluders = tuple((tuple(c), float(r), float(h)) for c, r, h in occluders)
        r = self._params.num_markers
        self._X_WC_port = self.DeclareAbstractInputPort(
            "X_WC", AbstractValue.Make(RigidTransform())
        )
        self._p_WM_port = self.DeclareVectorInputPort("p_WM", 3 * r)
        self._declare_frames(self._params)

    @property
    def params(self) -> CameraParams:
        return self._params

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        X_WC: RigidTransform = self._X_WC_port.Eval(context)
        features, valid = geometric_camera_frame_by_marker(
            X_WC.rotation().matrix(),
            X_WC.translation(),
            self._p_WM_port.Eval(context),
            self._params,
            self._frame_count(context),
            self._occluders,
        )
        self._push_frame(context, discrete_state, features, valid)
