"""Rendered camera: Drake's ``RgbdSensor`` (RenderEngineVtk or Gl) + the marker detector.

:func:`add_rendered_camera` adds to a diagram a colour camera rigidly attached to the
robot's ``camera`` frame C and a :class:`MarkerDetector` fed by its images; the result
has the output ports of ``GeometricCamera`` (``features_px``, ``valid``,
``frame_index``) plus the colour image. :func:`add_kinematic_target` registers the
target in its own MultibodyPlant whose poses come from an input port, the way the full
diagram moves the target.

Frames and pixels:

- The sensor is built by ``ApplyCameraConfig`` from a ``CameraConfig`` (LCM opted out)
  whose ``X_PB`` is the ``camera`` frame, so the sensor's body frame B is C and ``X_BC``
  is the identity: Drake's render cameras and C share +z optical axis, +x right, +y down.
- Intrinsics: ``f = camera.focal_px`` on both axes and the principal point at
  ``(W/2, H/2)`` in ``CameraInfo``'s coordinates (from the image corner, pixel
  ``(i, j)`` covering ``[j, j + 1] × [i, i + 1]``), i.e. ``((W − 1)/2, (H − 1)/2)`` in
  pixel indices: ``u = j − (W − 1)/2``, ``v = i − (H − 1)/2``, the detector's
  convention (docs/paper.md#detector-design).
- Lighting: :func:`~mmvs_drake.vision.camera_config.default_render_engine`.

Timing: the ``RgbdSensor`` renders on demand; the ``MarkerDetector`` samples its image
with a periodic discrete update at ``capture_offset + k / fps``, so one image is
rendered per frame (a ``FrameRecorder`` on ``color_image`` with the same period reuses
the cached image). Only the colour image is rendered.

Renderer: RenderEngineVtk by default (headless, EGL); a config whose ``renderer_class``
is the bare name ``RenderEngineGl`` gets RenderEngineGl with the same lights (it needs
an X display), see :func:`~mmvs_drake.vision.camera_config.resolve_renderer`.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass

import numpy as np
from pydrake.common.schema import Transform
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import Frame
from pydrake.systems.framework import DiagramBuilder, InputPort, OutputPort
from pydrake.systems.lcm import ApplyLcmBusConfig
from pydrake.systems.rendering import MultibodyPositionToGeometryPose
from pydrake.systems.sensors import ApplyCameraConfig, CameraConfig, CameraInfo, RgbdSensor

from mmvs_drake.robot.models import MARKER_BODIES, add_target
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.camera_config import default_camera_config, resolve_renderer
from mmvs_drake.vision.detector import DetectorParams, MarkerDetector
from mmvs_drake.vision.markers import Markers, is_tag


def camera_info(params: CameraParams) -> CameraInfo:
    """Pinhole intrinsics of ``params``: focal ``focal_px``, principal point at the image centre.

    The centre is ``(W/2, H/2)`` in Drake's ``CameraInfo`` coordinates (from
    the image corner), i.e. ``((W − 1)/2, (H − 1)/2)`` in pixel indices; see
    the module docstring. It is the ``CameraInfo`` that :func:`camera_config`
    gives Drake.
    """
    params.validate()
    w, h, f = int(params.width_px), int(params.height_px), float(params.focal_px)
    return CameraInfo(w, h, f, f, 0.5 * w, 0.5 * h)


def camera_config(params: CameraParams, base: CameraConfig | None = None) -> CameraConfig:
    """A ``CameraConfig`` with the intrinsics and timing of ``params``.

    ``base`` (default :func:`~mmvs_drake.vision.camera_config.default_camera_config`)
    gives the rest: renderer, lights, clipping, name. A renderer named by its
    engine alone (``renderer_class: RenderEngineGl``) gets our lights
    (:func:`~mmvs_drake.vision.camera_config.resolve_renderer`).
    """
    config = resolve_renderer(copy.deepcopy(base if base is not None else default_camera_config()))
    info = camera_info(params)
    config.width, config.height = info.width(), info.height()
    config.focal = CameraConfig.FocalLength(x=info.focal_x(), y=info.focal_y())
    config.center_x, config.center_y = info.center_x(), info.center_y()
    config.fps = params.rate_hz
    config.capture_offset = params.capture_offset_s
    lens = params.lens
    if lens is not None:  # the lens's K, grown by the margin the distortion maps need
        from mmvs_drake.vision.calibration import render_margin_px
        from mmvs_drake.vision.lens import render_camera_info

        info = render_camera_info(lens, render_margin_px(lens))
        config.width, config.height = info.width(), info.height()
        config.focal = CameraConfig.FocalLength(x=info.focal_x(), y=info.focal_y())
        config.center_x, config.center_y = info.center_x(), info.center_y()
    return config


def _scoped_name(plant: MultibodyPlant, frame: Frame) -> str:
    return f"{plant.GetModelInstanceName(frame.model_instance())}::{frame.name()}"


@dataclass
class RenderedCameraPorts:
    """Ports and systems of a rendered camera added by :func:`add_rendered_camera`.

    Attributes
    ----------
    features_px : output port (2r) ``[u1, v1, u2, v2, …]`` (px), NaN when invalid.
    valid : output port (r), 1.0 / 0.0 per marker.
    frame_index : output port (1), index of the frame on the outputs (−1 before the first).
    color_image : output port (abstract ``ImageRgba8U``) of the sensor, rendered
        on demand (the detector samples it at ``k / rate_hz``); through the lens
        (``LensDistortion``) when the camera has a calibration.
    sensor : the ``RgbdSensor``.
    detector : the ``MarkerDetector`` (spheres) or ``TagDetector`` (tags).
    tag_corners_px : output port (8r) of the tags' corners (tags only, else None).
    lens : the ``LensDistortion`` (with a calibration, else None).
    """

    features_px: OutputPort
    valid: OutputPort
    frame_index: OutputPort
    color_image: OutputPort
    sensor: RgbdSensor
    detector: object
    tag_corners_px: OutputPort | None = None
    lens: object = None


def add_rendered_camera(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    plant: MultibodyPlant,
    camera_frame: Frame | str,
    params: CameraParams,
    *,
    config: CameraConfig | None = None,
    detector_params: DetectorParams | None = None,
    name: str = "rendered_camera",
    markers: Markers | None = None,
) -> RenderedCameraPorts:
    """Adds an ``RgbdSensor`` on ``camera_frame`` (``ApplyCameraConfig``) and a detector: a
    ``MarkerDetector`` for spheres, a ``TagDetector`` for ``markers`` that are tags; with
    a calibration (``params.calibration``) the sensor renders at its K and a
    ``LensDistortion`` distorts the image the detector sees.

    Parameters
    ----------
    builder, scene_graph : the diagram under construction and its SceneGraph;
        ``plant`` must be registered with ``scene_graph`` and finalized (it
        need not be a system of the diagram: it is only used to find the frame).
    plant : the plant that holds ``camera_frame`` (the robot's).
    camera_frame : the frame C of the camera (Drake's camera convention), or
        its name in ``plant`` (e.g. ``"camera"``).
    params : intrinsics and timing of the detector: it runs at ``params.rate_hz``
        from ``params.capture_offset_s`` with ``params.latency_frames`` of latency
        (``noise_std_px`` is added to the detections, see ``MarkerDetector``).
    config : Drake's camera config for the renderer, lights, clipping and
        name (default :func:`~mmvs_drake.vision.camera_config.default_camera_config`);
        its intrinsics and timing are set from ``params`` (:func:`camera_config`),
        its ``X_PB`` to ``camera_frame``, and LCM publishing is opted out.
    detector_params : the spheres' detector thresholds (defaults if None).
    name : name of the detector system (``<name>_detector``).
    markers : the target's markers (default: the paper's spheres).
    """
    params.validate()
    if isinstance(camera_frame, str):
        camera_frame = plant.GetFrameByName(camera_frame)
    config = camera_config(params, base=config)
    config.X_PB = Transform(base_frame=_scoped_name(plant, camera_frame))
    config.lcm_bus = "opt_out"
    buses = ApplyLcmBusConfig({"opt_out": None}, builder)
    ApplyCameraConfig(config=config, builder=builder, lcm_buses=buses, plant=plant,
                      scene_graph=scene_graph)  # fmt: skip
    sensor = builder.GetMutableSubsystemByName(f"rgbd_sensor_{config.name}")
    image, lens = _add_lens(builder, sensor.color_image_output_port(), params, name)
    detector = builder.AddSystem(_detector(params, markers, detector_params))
    detector.set_name(f"{name}_detector")
    builder.Connect(image, detector.GetInputPort("color_image"))
    return RenderedCameraPorts(
        features_px=detector.GetOutputPort("features_px"),
        valid=detector.GetOutputPort("valid"),
        frame_index=detector.GetOutputPort("frame_index"),
        color_image=image,
        sensor=sensor,
        detector=detector,
        tag_corners_px=detector.GetOutputPort("tag_corners_px") if is_tag(markers) else None,
        lens=lens,
    )


def _detector(params: CameraParams, markers, detector_params: DetectorParams | None):
    """A ``TagDetector`` for tags, else the spheres' ``MarkerDetector``."""
    if is_tag(markers):
        from mmvs_drake.vision.tag_detector import TagDetector

        return TagDetector(params, markers, params.lens)
    return MarkerDetector(params, detector_params)


def _add_lens(builder: DiagramBuilder, image: OutputPort, params: CameraParams, name: str):
    """The lens's image port and its ``LensDistortion`` (with a calibration), else the
    render's port and None."""
    if params.lens is None:
        return image, None
    from mmvs_drake.vision.lens import LensDistortion

    lens = builder.AddSystem(LensDistortion(params.lens))
    lens.set_name(f"{name}_lens")
    builder.Connect(image, lens.GetInputPort("pinhole_image"))
    return lens.GetOutputPort("color_image"), lens


def add_kinematic_target(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    name: str = "target_plant",
    markers: Markers | None = None,
) -> tuple[MultibodyPlant, InputPort]:
    """Registers the target in its own (kinematic) MultibodyPlant with ``scene_graph``.

    The plant is not added to the diagram: a
    ``MultibodyPositionToGeometryPose`` turns the target's positions into the
    poses of its geometry and feeds them to the SceneGraph.

    Parameters
    ----------
    builder, scene_graph : the diagram under construction and its SceneGraph.
    name : name of the plant (also its SceneGraph source name: must be unique).
    markers : the target's markers: tags replace the spheres
        (:func:`~mmvs_drake.vision.fiducials.tag_target_sdf`); default the spheres.

    Returns
    -------
    target_plant : the finalized plant of the target (use it, with its own
        context, to compute marker positions).
    positions : the input port (4) taking the target's positions
        ``[x, y, ψ, mast_height]`` (m, m, rad, m; see ``add_target``).
    """
    target_plant = MultibodyPlant(0.0)
    target_plant.set_name(name)
    target_plant.RegisterAsSourceForSceneGraph(scene_graph)
    if is_tag(markers):
        from mmvs_drake.vision.fiducials import tag_target_sdf

        add_target(target_plant, tag_target_sdf(markers))
    else:
        add_target(target_plant)
    target_plant.Finalize()
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(target_plant))
    to_pose.set_name(f"{name}_to_pose")
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(target_plant.get_source_id())
    )
    return target_plant, to_pose.get_input_port()


def marker_positions_W(target_plant: MultibodyPlant, positions: np.ndarray) -> np.ndarray:
    """World positions p_WM (r, 3, m) of the marker centres, marker 1 first.

    ``positions`` are the target's ``[x, y, ψ, mast_height]``; ``target_plant``
    is the plant returned by :func:`add_kinematic_target` (a fresh context of
    it is used).
    """
    context = target_plant.CreateDefaultContext()
    target_plant.SetPositions(context, np.asarray(positions, dtype=float))
    return np.array(
        [
            target_plant.EvalBodyPoseInWorld(context, target_plant.GetBodyByName(b)).translation()
            for b in MARKER_BODIES
        ]
    )
