"""The scenario's camera: Drake's ``CameraConfig`` plus what a real camera adds.

A scenario describes its eye-in-hand camera once, as a :class:`CameraSetup`:

- ``config``: a ``pydrake.systems.sensors.CameraConfig``, Drake's own type,
  which holds the intrinsics (``width``, ``height``, ``focal``, ``center_x``,
  ``center_y``), the frame rate ``fps``, the ``capture_offset`` and the
  renderer (``renderer_name``, ``renderer_class``). The rendered camera is
  built from it by ``ApplyCameraConfig``; the geometric camera reads the same
  intrinsics and rate, so both see the same image.
- the measurement model that ``CameraConfig`` has no field for: pixel noise,
  latency in whole frames, the seed of the noise, the nearest visible depth,
  and the camera's faults (all off by default): dropped frames in bursts,
  markers lost in time windows, occlusion by the obstacle (geometric camera).

:func:`camera_params` turns a setup into the :class:`CameraParams` of the
camera blocks. Conventions (``docs/architecture.md``): the camera frame C is
the robot model's ``camera`` frame (+z optical axis, +x right, +y down), the
principal point is the image centre ``(W/2, H/2)`` in ``CameraInfo``
coordinates, and features are pixels from it.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field
from typing import Union

from pydrake.geometry import LightParameter, RenderEngineGlParams, RenderEngineVtkParams
from pydrake.systems.sensors import CameraConfig

from mmvs_drake.checks import require_nonnegative
from mmvs_drake.vision.camera import CameraParams, MarkerLoss

#: Name of the camera (Drake's RgbdSensor is ``rgbd_sensor_<name>``).
CAMERA_NAME = "eye_in_hand"


def _lights() -> list[LightParameter]:
    """A white point light at the camera and a weak directional light from above."""
    light = LightParameter(
        type="point",
        frame="camera",
        position=[0.0, 0.0, 0.0],
        intensity=1.0,
        attenuation_values=[1.0, 0.0, 0.0],
    )
    sky = LightParameter(
        type="directional", frame="world", direction=[0.3, 0.2, -1.0], intensity=0.5
    )
    return [light, sky]


def default_render_engine() -> RenderEngineVtkParams:
    """RenderEngineVtk with a white point light at the camera and a weak sky light.

    The point light lights every pixel of a marker's image, which Drake's default
    headlight does not (docs/paper.md#detector-design); the sky light shows the floor.
    The engine's FXAA pass is the anti-aliasing the detector's sub-pixel edges use.
    """
    return RenderEngineVtkParams(lights=_lights())


def gl_render_engine() -> RenderEngineGlParams:
    """RenderEngineGl with the lights of :func:`default_render_engine`.

    It needs an X display (``DISPLAY``; on a headless machine e.g. Xvfb,
    ``Xvfb :99 &`` then ``DISPLAY=:99``). It has no anti-aliasing, so the detector's
    centroid is that of the binary blob (docs/paper.md#detector-design).
    """
    return RenderEngineGlParams(lights=_lights())


#: Render engines a scenario may name in ``camera.config.renderer_class`` (a bare
#: name, e.g. ``--set camera.config.renderer_class=RenderEngineGl``): our
#: parameters for each and the name of the renderer in SceneGraph.
RENDER_ENGINES = {
    "RenderEngineVtk": (default_render_engine, "mmvs_vtk"),
    "RenderEngineGl": (gl_render_engine, "mmvs_gl"),
}


def resolve_renderer(config: CameraConfig) -> CameraConfig:
    """``config`` with an engine named by its bare name given our parameters (lights).

    A ``renderer_class`` that is one of :data:`RENDER_ENGINES`' names becomes
    that engine's parameters, and the default ``renderer_name`` (``mmvs_vtk``)
    that engine's renderer name; any other value is left to Drake. ``config``
    is changed in place and returned.
    """
    if isinstance(config.renderer_class, str) and config.renderer_class in RENDER_ENGINES:
        make, renderer_name = RENDER_ENGINES[config.renderer_class]
        config.renderer_class = make()
        if config.renderer_name == RENDER_ENGINES["RenderEngineVtk"][1]:
            config.renderer_name = renderer_name
    return config


def default_camera_config() -> CameraConfig:
    """640×480, f = 550 px, 25 fps, principal point at the centre, VTK with our lights."""
    return CameraConfig(
        width=640,
        height=480,
        focal=CameraConfig.FocalLength(x=550.0, y=550.0),
        center_x=320.0,
        center_y=240.0,
        clipping_near=0.01,
        clipping_far=50.0,
        fps=25.0,
        name=CAMERA_NAME,
        renderer_name="mmvs_vtk",
        renderer_class=default_render_engine(),
        rgb=True,
        depth=False,
    )


@dataclass
class GeometricCameraModel:
    """The geometric camera: the projection of the markers' centres (``!Geometric``).

    Attributes
    ----------
    occlusion : test the line of sight to each marker against the scenario's obstacle
        (``obstacle_scene``) and the other markers.
    """

    occlusion: bool = False


@dataclass
class RenderedCameraModel:
    """The rendered camera: Drake's ``RgbdSensor`` and the marker detector
    (``!Rendered``); it sees occlusions by whatever is in the scene."""


#: The camera models by name (``--camera NAME``, ``camera.model: NAME``).
CAMERA_MODELS = {"geometric": GeometricCameraModel, "rendered": RenderedCameraModel}


def camera_model_name(model: GeometricCameraModel | RenderedCameraModel) -> str:
    """``"geometric"`` or ``"rendered"``."""
    return next(name for name, kind in CAMERA_MODELS.items() if isinstance(model, kind))


@dataclass
class CameraSetup:
    """The eye-in-hand camera of a scenario.

    Attributes
    ----------
    config : Drake's ``CameraConfig``: intrinsics, ``fps``, ``capture_offset``
        and renderer. The station places it on the robot's camera frame, so
        ``X_PB`` and ``X_BC`` must stay identity; ``output_delay`` must be 0
        (use ``latency_frames``); fx = fy and the principal point must be the
        image centre.
    noise_std_px : standard deviation (px) of the Gaussian noise of the
        pixel coordinates, of the geometric camera and of the rendered camera's
        detections.
    latency_frames : whole frames between an image and its features.
    seed : seed of the pixel noise and of the frame drops.
    min_depth_m : a marker nearer than this along the optical axis is not seen (m).
    drop_probability : probability that a drop of frames starts at a frame (0: off).
    drop_burst_frames : frames (>= 1) that each drop lasts; a dropped frame is
        invalid for every marker, with NaN features.
    marker_loss : time windows ``{marker, start_s, end_s}`` in which a marker
        (1 = upper) is not seen (:class:`~mmvs_drake.vision.camera.MarkerLoss`).
    model : the camera model, a tagged variant: ``!Geometric {occlusion: …}`` or
        ``!Rendered {}`` (or just the name, ``model: rendered``).
    calibration : the lens: an OpenCV or ROS ``camera_info`` calibration file (a path, a
        ``package://`` URL or a shipped name, ``webcam_640x480``;
        :mod:`~mmvs_drake.vision.calibration`). Empty (the default): the ideal pinhole
        of ``config``. With one, the rendered camera renders at its K and distorts the
        image by its D, the geometric camera projects through both, and the features are
        undistorted into the ideal camera of ``config`` (its focal and centre), the
        coordinates of the truth ``features_true_px``.
    undistort : undistort the features through the calibration (false: the lens's
        distortion reaches the controller, an ablation).
    """

    config: CameraConfig = field(default_factory=default_camera_config)
    noise_std_px: float = 0.5
    latency_frames: int = 0
    seed: int = 0
    min_depth_m: float = 0.05
    drop_probability: float = 0.0
    drop_burst_frames: int = 1
    marker_loss: list[MarkerLoss] = field(default_factory=list)
    model: Union[GeometricCameraModel, RenderedCameraModel] = field(
        default_factory=GeometricCameraModel
    )
    calibration: str = ""
    undistort: bool = True

    @property
    def rendered(self) -> bool:
        """True for the rendered camera."""
        return isinstance(self.model, RenderedCameraModel)

    def validate(self, prefix: str = "camera") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        camera_params(self, prefix)


def _check_config(config: CameraConfig, prefix: str) -> None:
    p = f"{prefix}.config"
    if config.width <= 0 or config.height <= 0:
        raise ValueError(f"{p}.width and .height must be > 0, got {config.width}×{config.height}")
    if abs(config.focal_x() - config.focal_y()) > 1e-9:
        raise ValueError(
            f"{p}.focal: fx ({config.focal_x():g}) and fy ({config.focal_y():g}) must be equal"
        )
    cx, cy = config.principal_point()
    if abs(cx - config.width / 2) > 1e-9 or abs(cy - config.height / 2) > 1e-9:
        raise ValueError(
            f"{p}.center_x, .center_y must be the image centre ({config.width / 2:g}, "
            f"{config.height / 2:g}): features are pixels from it; got ({cx:g}, {cy:g})"
        )
    if config.output_delay != 0:
        raise ValueError(
            f"{p}.output_delay is not supported (got {config.output_delay:g} s); "
            f"use {prefix}.latency_frames for a latency in whole frames"
        )
    for name in ("X_PB", "X_BC"):
        transform = getattr(config, name)
        if (
            transform.base_frame
            or not transform.IsDeterministic()
            or not (transform.GetDeterministicValue().IsExactlyIdentity())
        ):
            raise ValueError(
                f"{p}.{name} must be left unset: the camera sits on the robot model's camera "
                "frame (move that frame in the model instead)"
            )


def camera_params(setup: CameraSetup, prefix: str = "camera") -> CameraParams:
    """The :class:`CameraParams` of the camera blocks for ``setup`` (validated).

    Raises
    ------
    ValueError
        Naming the field (``camera.config.fps``, ``camera.noise_std_px``, …).
    """
    _check_config(setup.config, prefix)
    fps, offset = float(setup.config.fps), float(setup.config.capture_offset)
    if not fps > 0:
        raise ValueError(f"{prefix}.config.fps must be > 0, got {fps:g}")
    if not 0 <= offset < 1.0 / fps:
        raise ValueError(
            f"{prefix}.config.capture_offset must be in [0, 1/fps = {1.0 / fps:g}), got {offset:g}"
        )
    require_nonnegative(f"{prefix}.noise_std_px", setup.noise_std_px)
    # CameraParams validates the remaining fields under the same names (camera.seed, …).
    return CameraParams(
        width_px=int(setup.config.width),
        height_px=int(setup.config.height),
        focal_px=float(setup.config.focal_x()),
        rate_hz=fps,
        capture_offset_s=offset,
        noise_std_px=setup.noise_std_px,
        latency_frames=setup.latency_frames,
        seed=setup.seed,
        min_depth_m=setup.min_depth_m,
        drop_probability=setup.drop_probability,
        drop_burst_frames=setup.drop_burst_frames,
        marker_loss=list(setup.marker_loss),
        occlusion=getattr(setup.model, "occlusion", False),
        calibration=setup.calibration,
        undistort=setup.undistort,
    )
