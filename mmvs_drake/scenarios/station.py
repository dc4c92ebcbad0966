"""The station: the world of a scenario as one Diagram with named ports.

``make_station(scenario)`` builds, after manipulation's ``MakeHardwareStation``,
everything that is not the controller: the robot plant (multibody or reduced),
the scene and its obstacle, the moving target, the eye-in-hand camera
(geometric, or rendered by ``RgbdSensor`` with the marker detector) and the
laser range sensor, the odometry, and the safety filter on its input. A controller
(:class:`~mmvs_drake.control.interface.Controller`) drives it through its sensor ports
alone and knows of it what :attr:`Station.info` tells (docs/controllers.md)::

                ┌──────────────────────────── station ──────────────────────────────┐
    v_ref ─────►│ SafetyFilter ─► robot plant ─► camera (geometric | rendered) ─► … │─► …
                │   ▲ q, v, range_*, frame_index  Odometry ─► q, v ─► X_WC_frame    │
                │ TargetMotion ─► target geometry    RangeSensor ─► range_*         │
                └───────────────────────────────────────────────────────────────────┘

==========================  =====  ====================================================
port                        size   meaning
==========================  =====  ====================================================
``v_ref`` (input)           num_v  ``[u, ω, θ̇1 … θ̇n]`` references (m/s, rad/s;
                                   ``[u, v_y, ω, …]`` on an omnidirectional base),
                                   through the safety filter to the servos
``v_cmd``                   num_v  what the servos get: v_ref after the safety filter
``safety_active``           1      the bits of the filter's constraints that changed
                                   v_ref (0: none; ``control/safety_filter.py``)
``safety_amount``           1      its change, max |Δv|/limit
``safety_stale``            1      the bits of the inputs its watchdog finds stale
``q``                       num_q  ``[x, y, ψ, θ1 … θn]`` (m, rad) from the odometry
                                   (``robot_faults.odometry``: the truth by default)
``v``                       num_v  measured, in the order of ``v_ref`` (m/s, rad/s), idem
``q_true``, ``v_true``      num_q, the plant's own q and v (for metrics and logs)
                            num_v
``X_WC``                    abs.   pose of the camera frame C in W (``RigidTransform``)
``X_WC_frame``              abs.   the camera's pose from the odometry's q (the robot's
                                   kinematics), held at the last capture
``features_px``             4      ``[u1, v1, u2, v2]`` (px from the principal point),
                                   NaN where invalid
``valid``                   2      1.0 / 0.0 per marker
``features_true_px``        4      the true ``[u1, v1, u2, v2]`` (px): the true markers
                                   projected from the true camera pose, no noise,
                                   latency or view test (ground truth, for judging)
``frame_index``             1      index of the frame on ``features_px`` (−1 before it)
``tag_corners_px``          8      the tags' corners (ideal camera, px; tags only)
``tag_poses_true``          24     the true poses of the tags' frames in C (truth):
                                   ``[R_CG (9), p_CG (3)]`` per marker
``range_distance_m``        1      the laser's nearest distance d (m; its max range: none)
``range_incidence_rad``     1      its incidence angle α (rad)
``target_p_WM``             6      true marker positions in W (m), for logging
``target_v_W``              3      true velocity of the target point in W (m/s)
``target_positions``        4      the target's ``[x, y, ψ, mast height]``
``query_object``            abs.   the SceneGraph's query object
``color_image``             abs.   the rendered camera's ``ImageRgba8U`` (rendered only)
==========================  =====  ====================================================

Every discrete block of the station reads its rate and offset from the
scenario's :class:`~mmvs_drake.control.timing.LoopTiming`.

Faults (all off by default) are the scenario's data: the camera's
(``camera.drop_probability``, ``camera.marker_loss``, ``camera.model.occlusion``, …)
act in the camera blocks, the laser's noise in the ``RangeSensor``
(``range_sensor.range_noise_std_m``), the odometry's in the ``Odometry`` block
before ``q`` and ``v``; a stale sensor (``robot_faults.outage``) is a
``SensorOutage`` block after it. A payload (``robot_faults.payload``) changes a body's
mass parameter in the plant's context, which no system of the diagram can do
from its own event: :meth:`Station.apply_faults` does it on a root context,
and :meth:`Station.fault_monitor` is the simulator monitor that calls it after
every step (``simulator.set_monitor(station.fault_monitor)``).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    EventStatus,
    OutputPort,
    System,
)
from pydrake.systems.primitives import ZeroOrderHold

from mmvs_drake.control.interface import StationInfo
from mmvs_drake.control.safety_filter import SafetyFilter
from mmvs_drake.control.timing import LoopTiming
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.models import MARKER_SEPARATION_M, add_floor, add_obstacle
from mmvs_drake.robot.odometry import Odometry
from mmvs_drake.robot.plants import CameraPoseFromQ, RobotPorts, add_robot
from mmvs_drake.robot.range_sensor import RangeSensor
from mmvs_drake.scenarios.faults import apply_payload
from mmvs_drake.scenarios.outage import Outage, SensorOutage
from mmvs_drake.scenarios.scenario import Scenario, loop_timing, place_target, reference_chi
from mmvs_drake.scenarios.target_motion import TargetMotion, max_acceleration_mps2
from mmvs_drake.vision.camera import GeometricCamera
from mmvs_drake.vision.markers import is_tag
from mmvs_drake.vision.rendered_camera import add_kinematic_target, add_rendered_camera
from mmvs_drake.vision.true_features import TrueFeatures, TrueTagPoses


class Station(Diagram):
    """The world of a scenario (see the module docstring for its ports).

    Build it with :func:`make_station`. Its subsystems are found by name
    (``station.GetSubsystemByName("target_motion")``); :meth:`set_initial_state`
    puts it at the scenario's initial conditions.

    Attributes
    ----------
    scenario : the scenario it was built from, with the target placed (``place_target``).
    timing : its loop timing.
    kinematics : the robot's kinematics (``X_WC(q)``, ``J_g(q)``); ``kinematics.robot``
        is the robot (:class:`~mmvs_drake.robot.description.Robot`).
    robot : the robot's ports and plant handles.
    """

    def __init__(self, scenario: Scenario, meshcat: Meshcat | None = None):
        super().__init__()
        self.kinematics = RobotKinematics(scenario.robot_model())
        self.scenario = place_target(scenario, self.kinematics)
        self.timing = loop_timing(self.scenario)
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        scene_graph.set_name("scene_graph")
        self.robot = _add_robot_and_scene(builder, scene_graph, self.scenario, self.kinematics)
        _add_target(builder, scene_graph, self.scenario, self.timing)
        camera, camera_ports = _add_camera(builder, scene_graph, self.scenario, self.robot)
        _add_true_features(builder, self.scenario, self.robot)
        laser = _add_range_sensor(builder, scene_graph, self.scenario, self.timing, self.robot)
        odometry = _add_odometry(builder, self.scenario, self.robot)
        self.sensors = [
            camera,
            laser["range_distance_m"].get_system(),
            odometry["q"].get_system(),
        ]
        outage = self.scenario.robot_faults.outage
        ports = {
            **_with_outage(builder, "camera", camera_ports, outage.camera),
            **_with_outage(builder, "laser", laser, outage.laser),
            **_with_outage(builder, "odometry", odometry, outage.odometry),
        }
        for name, port in ports.items():
            builder.ExportOutput(port, name)
        _add_camera_pose_at_frame(builder, self.kinematics, self.timing, ports["q"])
        _add_safety_filter(builder, self.scenario, self.timing, self.robot, ports)
        _export_truth(builder, scene_graph, self.robot)
        if meshcat is not None:
            MeshcatVisualizer.AddToBuilder(
                builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
            )
        builder.BuildInto(self)
        self.set_name("station")

    @property
    def info(self) -> StationInfo:
        """What a controller may know of this station (no ground truth)."""
        return station_info(self.scenario, self.kinematics)

    def set_initial_state(self, root_context: Context) -> None:
        """q(0) = scenario.q0, v(0) = 0, the target's geometry at its t = 0 pose.

        ``root_context`` is the context of any diagram that contains the station.
        """
        num_v = self.kinematics.robot.num_v
        self.robot.set_initial_state(root_context, np.asarray(self.scenario.q0), np.zeros(num_v))
        motion = self.GetSubsystemByName("target_motion")
        positions = motion.GetOutputPort("target_positions").Eval(
            motion.GetMyContextFromRoot(root_context)
        )
        hold = self.GetSubsystemByName("target_pose_hold")
        hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState(positions)
        self.apply_faults(root_context)

    def apply_faults(self, root_context: Context) -> None:
        """Put the faults due at the context's time into ``root_context``: the payload's
        mass (``robot_faults.payload``) once t >= its ``time_s``. Idempotent."""
        payload = self.scenario.robot_faults.payload
        if payload is not None:
            plant_context = self.robot.plant.GetMyMutableContextFromRoot(root_context)
            apply_payload(self.robot.plant, self.robot.instance, plant_context, payload)

    def fault_monitor(self, root_context: Context) -> EventStatus:
        """A simulator monitor (``Simulator.set_monitor``) that applies the faults after each
        step: a payload is on from the first step that ends at or after its ``time_s``."""
        self.apply_faults(root_context)
        return EventStatus.Succeeded()


def station_info(scenario: Scenario, kinematics: RobotKinematics | None = None) -> StationInfo:
    """The :class:`StationInfo` of ``scenario``'s station, without building it (a
    controller in a process of its own knows the same)."""
    kinematics = kinematics or RobotKinematics(scenario.robot_model())
    robot, timing = kinematics.robot, loop_timing(scenario)
    return StationInfo(
        robot=robot,
        kinematics=kinematics,
        limits=robot_limits(robot),
        timing=timing,
        camera=scenario.camera_params,
        range_sensor=_range_params(scenario, timing),
        xi_d_px=np.array(scenario.xi_d_px, dtype=float),
        marker_separation_m=MARKER_SEPARATION_M,
        chi_reference=reference_chi(scenario),
        target_max_accel_mps2=max_acceleration_mps2(scenario.target),
        seed=scenario.seed,
        markers=scenario.target.markers,
    )


def make_station(scenario: Scenario, meshcat: Meshcat | None = None) -> Station:
    """The :class:`Station` of a loaded ``scenario`` (its target placed here); Meshcat
    draws it if given."""
    return Station(scenario, meshcat)


def _add_robot_and_scene(
    builder: DiagramBuilder, scene_graph: SceneGraph, s: Scenario, kinematics: RobotKinematics
) -> RobotPorts:
    obstacle = s.obstacle_scene

    def add_scene(plant) -> None:
        add_floor(plant)
        if obstacle.enabled:
            add_obstacle(plant, obstacle.center_xy, obstacle.radius_m, obstacle.height_m)

    return add_robot(
        builder, scene_graph, kinematics.robot, s.robot.plant, add_scene, kinematics=kinematics
    )


def _add_target(
    builder: DiagramBuilder, scene_graph: SceneGraph, s: Scenario, timing: LoopTiming
) -> None:
    """The target's motion and its geometry, posed through a hold sampled once per
    frame (:meth:`~mmvs_drake.control.timing.LoopTiming.target_hold_offset_s`):
    SceneGraph pulls poses at every plant step, the cameras and the range sensor
    need them only at frame times."""
    motion = builder.AddSystem(TargetMotion(s.target))
    motion.set_name("target_motion")
    _, positions = add_kinematic_target(builder, scene_graph, markers=s.target.markers)
    hold = builder.AddSystem(
        ZeroOrderHold(
            timing.frame_period_s,
            4,
            offset_sec=timing.target_hold_offset_s(rendered=s.camera.rendered),
        )
    )
    hold.set_name("target_pose_hold")
    builder.Connect(motion.GetOutputPort("target_positions"), hold.get_input_port())
    builder.Connect(hold.get_output_port(), positions)
    builder.ExportOutput(motion.GetOutputPort("p_WM"), "target_p_WM")
    builder.ExportOutput(motion.GetOutputPort("v_W"), "target_v_W")
    builder.ExportOutput(motion.GetOutputPort("target_positions"), "target_positions")


def _add_camera(
    builder: DiagramBuilder, scene_graph: SceneGraph, s: Scenario, robot: RobotPorts
) -> tuple[System, dict[str, OutputPort]]:
    """The camera (geometric, or rendered: an image sensor and the marker detector): the
    sensor and its ``features_px``, ``valid``, ``frame_index`` (and, with tags,
    ``tag_corners_px``) ports (a rendered camera's ``color_image`` is exported here)."""
    params, tags = s.camera_params, is_tag(s.target.markers)
    if not s.camera.rendered:
        obstacle = s.obstacle_scene
        occluders = [(obstacle.center_xy, obstacle.radius_m, obstacle.height_m)]
        camera = builder.AddSystem(
            GeometricCamera(params, occluders if obstacle.enabled else (), tags=tags)
        )
        camera.set_name("geometric_camera")
        builder.Connect(robot.X_WC, camera.GetInputPort("X_WC"))
        motion = builder.GetSubsystemByName("target_motion")
        target = "tag_corners_W" if tags else "p_WM"
        builder.Connect(motion.GetOutputPort(target), camera.GetInputPort(target))
        names = ("features_px", "valid", "frame_index", *(("tag_corners_px",) if tags else ()))
        return camera, {name: camera.GetOutputPort(name) for name in names}
    frame = robot.plant.GetFrameByName(robot.robot.description.camera_frame, robot.instance)
    rendered = add_rendered_camera(
        builder,
        scene_graph,
        robot.plant,
        frame,
        params,
        config=s.camera.config,
        markers=s.target.markers,
    )
    builder.ExportOutput(rendered.color_image, "color_image")
    ports = {
        "features_px": rendered.features_px,
        "valid": rendered.valid,
        "frame_index": rendered.frame_index,
    }
    if tags:
        ports["tag_corners_px"] = rendered.tag_corners_px
    return rendered.color_image.get_system(), ports


def _with_outage(
    builder: DiagramBuilder, sensor: str, ports: dict[str, OutputPort], outage: Outage | None
) -> dict[str, OutputPort]:
    """The sensor's ports, through a :class:`SensorOutage` named ``<sensor>_outage`` when
    the scenario gives one (``robot_faults.outage.<sensor>``)."""
    if outage is None:
        return ports
    block = builder.AddNamedSystem(
        f"{sensor}_outage", SensorOutage({n: p.size() for n, p in ports.items()}, outage)
    )
    for name, port in ports.items():
        builder.Connect(port, block.GetInputPort(name))
    return {name: block.GetOutputPort(name) for name in ports}


def _add_true_features(builder: DiagramBuilder, s: Scenario, robot: RobotPorts) -> None:
    """The features a noise-free, latency-free camera would see now: the truth a run is
    judged on (``features_true_px``)."""
    truth = builder.AddSystem(TrueFeatures(s.camera_params.focal_px))
    truth.set_name("true_features")
    builder.Connect(robot.X_WC, truth.GetInputPort("X_WC"))
    motion = builder.GetSubsystemByName("target_motion")
    builder.Connect(motion.GetOutputPort("p_WM"), truth.GetInputPort("p_WM"))
    builder.ExportOutput(truth.GetOutputPort("features_true_px"), "features_true_px")
    poses = builder.AddSystem(TrueTagPoses())
    poses.set_name("true_tag_poses")
    builder.Connect(robot.X_WC, poses.GetInputPort("X_WC"))
    builder.Connect(motion.GetOutputPort("p_WM"), poses.GetInputPort("p_WM"))
    builder.Connect(
        motion.GetOutputPort("target_positions"), poses.GetInputPort("target_positions")
    )
    builder.ExportOutput(poses.GetOutputPort("tag_poses_true"), "tag_poses_true")


def _range_params(s: Scenario, timing: LoopTiming):
    """The range sensor's parameters at its stage of the loop (once per frame)."""
    return dataclasses.replace(
        s.range_sensor, rate_hz=timing.rate_hz, offset_s=timing.offset_s("range_sensor")
    )


def _add_range_sensor(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    s: Scenario,
    timing: LoopTiming,
    robot: RobotPorts,
) -> dict[str, OutputPort]:
    """The laser (at the robot's true pose): its ``range_distance_m``, ``range_incidence_rad``."""
    sensor = builder.AddSystem(RangeSensor(_range_params(s, timing), robot.robot, seed=s.seed))
    sensor.set_name("range_sensor")
    builder.Connect(scene_graph.get_query_output_port(), sensor.GetInputPort("geometry_query"))
    builder.Connect(robot.q, sensor.GetInputPort("q"))
    return {
        "range_distance_m": sensor.GetOutputPort("distance_m"),
        "range_incidence_rad": sensor.GetOutputPort("incidence_rad"),
    }


def _add_odometry(
    builder: DiagramBuilder, s: Scenario, robot: RobotPorts
) -> dict[str, OutputPort]:
    """The odometry (``robot_faults.odometry``; the truth exactly when inactive): q, v."""
    step = s.robot.loop_stage_s(robot.robot)
    odometry = builder.AddSystem(
        Odometry(s.robot_faults.odometry, s.seed, step, robot=robot.robot)
    )
    odometry.set_name("odometry")
    builder.Connect(robot.q, odometry.GetInputPort("q_true"))
    builder.Connect(robot.v, odometry.GetInputPort("v_true"))
    return {"q": odometry.GetOutputPort("q"), "v": odometry.GetOutputPort("v")}


def _add_camera_pose_at_frame(
    builder: DiagramBuilder, kinematics: RobotKinematics, timing: LoopTiming, q: OutputPort
) -> None:
    """``X_WC_frame``: the camera's pose from the odometry's q (the robot's kinematics),
    held at each capture. The physical camera keeps the true pose (``X_WC``)."""
    pose = builder.AddNamedSystem("camera_pose_from_odometry", _OdometryCameraPose(kinematics))
    builder.Connect(q, pose.GetInputPort("q"))
    hold = builder.AddSystem(
        ZeroOrderHold(
            timing.frame_period_s,
            AbstractValue.Make(RigidTransform()),
            offset_sec=timing.capture_offset_s,
        )
    )
    hold.set_name("camera_pose_at_frame")
    builder.Connect(pose.GetOutputPort("X_WC"), hold.get_input_port())
    builder.ExportOutput(hold.get_output_port(), "X_WC_frame")


class _OdometryCameraPose(CameraPoseFromQ):
    """:class:`CameraPoseFromQ` of the odometry's q: a non-finite q (a failed odometry)
    gives a pose of NaN, not an error (the safety filter's watchdog stops the robot)."""

    def _calc_X_WC(self, context, output) -> None:
        if np.all(np.isfinite(self._q_port.Eval(context))):
            super()._calc_X_WC(context, output)
        else:
            output.set_value(_NAN_POSE)


_NAN_POSE = RigidTransform(RotationMatrix(np.full((3, 3), np.nan)), np.full(3, np.nan))


def _add_safety_filter(
    builder: DiagramBuilder,
    s: Scenario,
    timing: LoopTiming,
    robot: RobotPorts,
    ports: dict[str, OutputPort],
) -> None:
    """The station's input ``v_ref`` through the :class:`SafetyFilter` to the servos; its
    command and reports are the outputs ``v_cmd``, ``safety_active``, ``safety_amount``,
    ``safety_stale``."""
    params = s.safety_filter
    sensor = _range_params(s, timing)
    block = builder.AddNamedSystem(
        "safety_filter",
        SafetyFilter(
            params,
            robot.robot,
            robot_limits(robot.robot),
            timing.frame_period_s,
            sensor.max_range_m,
            offset_s=timing.compensator_offset_s(params.rate_hz),
        ),
    )
    builder.ExportInput(block.GetInputPort("v_ref"), "v_ref")
    for name in ("q", "v", "range_distance_m", "range_incidence_rad", "frame_index"):
        builder.Connect(ports[name], block.GetInputPort(name))
    builder.Connect(block.GetOutputPort("v_cmd"), robot.v_ref)
    builder.ExportOutput(block.GetOutputPort("v_cmd"), "v_cmd")
    for name in ("active", "amount", "stale"):
        builder.ExportOutput(block.GetOutputPort(name), f"safety_{name}")


def _export_truth(builder: DiagramBuilder, scene_graph: SceneGraph, robot: RobotPorts) -> None:
    builder.ExportOutput(robot.q, "q_true")
    builder.ExportOutput(robot.v, "v_true")
    builder.ExportOutput(robot.X_WC, "X_WC")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
