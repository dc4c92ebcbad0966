"""The diagram of the paper's Fig. 3, built from a scenario.

::

    TargetMotion ──► target plant (SceneGraph) ─┐
          │ p_WM                                 ▼
          ▼                              (rendered camera)
    camera (geometric | rendered) ◄── X_WC ── robot plant (multibody | reduced) ◄── v_ref
          │ features, valid                     │ q, v                              ▲
          ▼                                     ▼                                   │
    TargetReconstructor ─► AlphaBetaEstimator   RangeSensor ─► ObstacleAvoidance    │
          │ depths              │ ʷṗ̂                                │ u_obs, ω_obs   │
          └──────────────► KinematicController (eq. 9) ◄────────────┘               │
                                │ v_c                                               │
                                └──────────────► AdaptiveCompensator (eq. 16–24) ───┘

All controller-side blocks are discrete. Their updates are staggered by
``STAGE_DELAY_S`` = 2 ms (one step of the scenarios' multibody plant) after
each camera frame: camera at k·T, estimator at k·T + 2 ms, range sensor
+ 4 ms, obstacle avoidance + 6 ms, kinematic controller + 8 ms, compensator
at its own rate with offset 10 ms. So each block reads the output its upstream block produced
for the same frame (Drake's discrete updates at one instant all read the
pre-update state), and with a camera period that is a whole number of
plant steps (the scenarios use 25 Hz, a PAL camera's rate, and 2 ms) every
event falls on a plant step, which keeps the simulation fast.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.math import RigidTransform
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink, ZeroOrderHold

from mmvs_drake.checks import require_positive
from mmvs_drake.control.adaptive_compensator import AdaptiveCompensator
from mmvs_drake.control.kinematic_controller import KinematicController
from mmvs_drake.control.obstacle_avoidance import ObstacleAvoidance, RangeSensor
from mmvs_drake.experiments.target_motion import TargetMotion
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import CAMERA_FRAME, add_floor, add_obstacle
from mmvs_drake.robot.plants import RobotPorts, add_robot
from mmvs_drake.robot.reduced_plant import load_chi_file
from mmvs_drake.scenarios.placement import solve_target_placement
from mmvs_drake.scenarios.scenario import Scenario
from mmvs_drake.vision.camera import GeometricCamera
from mmvs_drake.vision.estimator import AlphaBetaEstimator
from mmvs_drake.vision.frame_recorder import FrameRecorder
from mmvs_drake.vision.reconstruction import TargetReconstructor
from mmvs_drake.vision.rendered_camera import add_kinematic_target, add_rendered_camera

#: Stagger of the controller-side discrete updates after each camera frame (s).
STAGE_DELAY_S = 2e-3


def reference_chi(scenario: Scenario) -> np.ndarray:
    """The platform's χ the scenario treats as true: the reduced plant's own, or the
    one identified for the multibody plant (``robot.reduced.chi_file``/``chi``)."""
    reduced = scenario.robot.reduced
    if reduced.chi_file:
        return load_chi_file(reduced.chi_file, "robot.reduced.chi_file")
    return np.asarray(reduced.chi, dtype=float)


def resolve_scenario(scenario: Scenario, kinematics: RobotKinematics | None = None) -> Scenario:
    """The scenario with its derived values filled in.

    - the target placed so that ξ(0) = ``xi0_px`` (when given);
    - χ̂(0) = (1 + ``initial_chi_error``)·χ for the platform parameters;
    - the controller-side rates staggered after the camera (see the module doc).
    """
    s = scenario
    if len(s.xi0_px) == 3:
        target = solve_target_placement(
            s.q0, s.xi0_px, s.target, s.camera.focal_px, kinematics=kinematics
        )
        s = dataclasses.replace(s, target=target)
    if s.initial_chi_error is not None:
        chi0 = np.array(s.adaptive.chi_hat0, dtype=float)
        chi0[:6] = (1.0 + s.initial_chi_error) * reference_chi(s)
        s = dataclasses.replace(s, adaptive=dataclasses.replace(s.adaptive, chi_hat0=list(chi0)))
    return s


@dataclass
class ExperimentDiagram:
    """The built diagram and the handles a run needs."""

    diagram: Diagram
    scenario: Scenario
    robot: RobotPorts
    loggers: dict[str, VectorLogSink]
    systems: dict[str, object] = field(default_factory=dict)
    meshcat_visualizer: MeshcatVisualizer | None = None
    #: The simulator and root context of the last :func:`~mmvs_drake.experiments.run.simulate`.
    last_simulator: object | None = None
    last_context: object | None = None

    def set_initial_conditions(self, root_context) -> None:
        """q(0) = scenario.q0, v(0) = 0, the target's geometry at its t = 0 pose."""
        self.robot.set_initial_state(root_context, np.asarray(self.scenario.q0), np.zeros(5))
        hold = self.systems["target_pose_hold"]
        motion = self.systems["target_motion"]
        positions = motion.GetOutputPort("target_positions").Eval(
            motion.GetMyContextFromRoot(root_context)
        )
        hold.GetMyMutableContextFromRoot(root_context).SetDiscreteState(positions)


def _log(builder, loggers, name: str, port: OutputPort, period: float) -> None:
    logger = LogVectorOutput(port, builder, period)
    logger.set_name(f"log_{name}")
    loggers[name] = logger


def build_diagram(
    scenario: Scenario, meshcat: Meshcat | None = None, video_fps: float | None = None
) -> ExperimentDiagram:
    """Builds the diagram of Fig. 3 for a (validated) scenario.

    Parameters
    ----------
    scenario : the run's scenario; it is resolved here (:func:`resolve_scenario`).
    meshcat : when given, a MeshcatVisualizer draws the scene.
    video_fps : with the rendered camera, record what the robot saw at this rate
        (a :class:`~mmvs_drake.vision.frame_recorder.FrameRecorder`, in
        ``systems["frame_recorder"]``).
    """
    kin = RobotKinematics()
    s = resolve_scenario(scenario, kinematics=kin)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("scene_graph")

    obstacle = s.obstacle_scene

    def add_scene(plant) -> None:
        add_floor(plant)
        if obstacle.enabled:
            add_obstacle(plant, obstacle.center_xy, obstacle.radius_m, obstacle.height_m)

    robot = add_robot(builder, scene_graph, s.robot, add_scene=add_scene)

    target_motion = builder.AddSystem(TargetMotion(s.target))
    target_motion.set_name("target_motion")
    # The target's geometry is posed through a zero-order hold sampled just before each
    # frame: SceneGraph pulls poses at every plant step, the rendered camera needs them
    # only at frame times.
    _, target_positions = add_kinematic_target(builder, scene_graph)
    frame_period = 1.0 / s.camera.rate_hz
    target_hold = builder.AddSystem(
        ZeroOrderHold(frame_period, 4, offset_sec=frame_period - STAGE_DELAY_S)
    )
    target_hold.set_name("target_pose_hold")
    builder.Connect(target_motion.GetOutputPort("target_positions"), target_hold.get_input_port())
    builder.Connect(target_hold.get_output_port(), target_positions)

    # Camera.
    if s.camera_type == "geometric":
        camera = builder.AddSystem(GeometricCamera(s.camera))
        camera.set_name("geometric_camera")
        builder.Connect(robot.X_WC, camera.GetInputPort("X_WC"))
        builder.Connect(target_motion.GetOutputPort("p_WM"), camera.GetInputPort("p_WM"))
        features, valid = camera.GetOutputPort("features_px"), camera.GetOutputPort("valid")
    else:
        camera_frame = robot.plant.GetFrameByName(CAMERA_FRAME, robot.instance)
        rendered = add_rendered_camera(builder, scene_graph, robot.plant, camera_frame, s.camera)
        features, valid = rendered.features_px, rendered.valid
        camera = rendered
    if video_fps is not None:
        if s.camera_type != "rendered":
            raise ValueError(
                "--video-fps: recording needs the rendered camera (--camera rendered)"
            )
        require_positive("--video-fps", video_fps)
        recorder = builder.AddSystem(
            FrameRecorder(1.0 / video_fps, s.camera.width_px, s.camera.height_px)
        )
        recorder.set_name("frame_recorder")
        builder.Connect(rendered.color_image, recorder.get_input_port())

    # Vision: reconstruction and the α-β estimator (just after each frame).
    # The reconstruction uses the camera pose at the frame's exposure, held by a
    # zero-order hold updated with the camera (this also makes its outputs constant,
    # hence cached, between frames).
    frame_pose = builder.AddSystem(
        ZeroOrderHold(frame_period, AbstractValue.Make(RigidTransform()))
    )
    frame_pose.set_name("frame_pose_hold")
    builder.Connect(robot.X_WC, frame_pose.get_input_port())
    reconstructor = builder.AddSystem(TargetReconstructor(s.reconstruction, s.camera.focal_px))
    reconstructor.set_name("target_reconstructor")
    builder.Connect(features, reconstructor.GetInputPort("features_px"))
    builder.Connect(valid, reconstructor.GetInputPort("valid"))
    builder.Connect(frame_pose.get_output_port(), reconstructor.GetInputPort("X_WC"))
    estimator_params = dataclasses.replace(
        s.estimator, rate_hz=s.camera.rate_hz, offset_s=STAGE_DELAY_S
    )
    estimator = builder.AddSystem(AlphaBetaEstimator(estimator_params))
    estimator.set_name("alpha_beta_estimator")
    builder.Connect(
        reconstructor.GetOutputPort("target_p_W"), estimator.GetInputPort("p_W_measured")
    )
    builder.Connect(reconstructor.GetOutputPort("valid"), estimator.GetInputPort("valid"))

    # Obstacle avoidance: the laser and the impedance-filtered repulsion.
    range_sensor = builder.AddSystem(
        RangeSensor(dataclasses.replace(s.avoidance, offset_s=2 * STAGE_DELAY_S))
    )
    range_sensor.set_name("range_sensor")
    builder.Connect(
        scene_graph.get_query_output_port(), range_sensor.GetInputPort("geometry_query")
    )
    builder.Connect(robot.q, range_sensor.GetInputPort("q"))
    avoidance = builder.AddSystem(
        ObstacleAvoidance(dataclasses.replace(s.avoidance, offset_s=3 * STAGE_DELAY_S))
    )
    avoidance.set_name("obstacle_avoidance")
    builder.Connect(range_sensor.GetOutputPort("distance_m"), avoidance.GetInputPort("distance_m"))
    builder.Connect(
        range_sensor.GetOutputPort("incidence_rad"), avoidance.GetInputPort("incidence_rad")
    )

    # The kinematic controller (eq. 9).
    kinematic_params = dataclasses.replace(s.kinematic, offset_s=4 * STAGE_DELAY_S)
    controller = builder.AddSystem(KinematicController(kinematic_params, kin))
    controller.set_name("kinematic_controller")
    builder.Connect(robot.q, controller.GetInputPort("q"))
    builder.Connect(features, controller.GetInputPort("features_px"))
    builder.Connect(valid, controller.GetInputPort("valid"))
    builder.Connect(reconstructor.GetOutputPort("depths_m"), controller.GetInputPort("depths_m"))
    builder.Connect(estimator.GetOutputPort("v_W_hat"), controller.GetInputPort("target_v_W_hat"))
    builder.Connect(avoidance.GetOutputPort("obstacle_v"), controller.GetInputPort("obstacle_v"))

    # The adaptive dynamic compensator (eqs. 16-18, 24) closes the loop.
    # At its own rate, on the grid of the stages: its first sample after each new v_c
    # is at k·T + 5·STAGE_DELAY_S.
    offset = float(np.round(np.fmod(5 * STAGE_DELAY_S, 1.0 / s.adaptive.rate_hz), 9))
    adaptive_params = dataclasses.replace(s.adaptive, offset_s=offset)
    compensator = builder.AddSystem(AdaptiveCompensator(adaptive_params))
    compensator.set_name("adaptive_compensator")
    builder.Connect(controller.GetOutputPort("v_c"), compensator.GetInputPort("v_c"))
    builder.Connect(robot.v, compensator.GetInputPort("v"))
    builder.Connect(compensator.GetOutputPort("v_ref"), robot.v_ref)

    # Loggers at the control rate.
    period = 1.0 / s.kinematic.rate_hz
    loggers: dict[str, VectorLogSink] = {}
    for name, port in {
        "features": features,
        "valid": valid,
        "xi": controller.GetOutputPort("xi_px"),
        "v_c": controller.GetOutputPort("v_c"),
        "manipulability": controller.GetOutputPort("arm_manipulability"),
        "visual_manipulability": controller.GetOutputPort("manipulability"),
        "condition_number": controller.GetOutputPort("condition_number"),
        "stopped": controller.GetOutputPort("stopped"),
        "v_ref": compensator.GetOutputPort("v_ref"),
        "chi_hat": compensator.GetOutputPort("chi_hat"),
        "v": robot.v,
        "q": robot.q,
        "p_WM": target_motion.GetOutputPort("p_WM"),
        "target_positions": target_motion.GetOutputPort("target_positions"),
        "target_v": target_motion.GetOutputPort("v_W"),
        "target_p_hat": estimator.GetOutputPort("p_W_hat"),
        "target_v_hat": estimator.GetOutputPort("v_W_hat"),
        "coasting": estimator.GetOutputPort("coasting"),
        "depths": reconstructor.GetOutputPort("depths_m"),
        "laser_distance": range_sensor.GetOutputPort("distance_m"),
        "obstacle_v": avoidance.GetOutputPort("obstacle_v"),
    }.items():
        _log(builder, loggers, name, port, period)

    visualizer = None
    if meshcat is not None:
        visualizer = MeshcatVisualizer.AddToBuilder(
            builder, scene_graph, meshcat, MeshcatVisualizerParams(role=Role.kIllustration)
        )

    diagram = builder.Build()
    diagram.set_name(f"mmvs_{s.name}")
    systems = {
        "scene_graph": scene_graph,
        "target_motion": target_motion,
        "camera": camera,
        "reconstructor": reconstructor,
        "estimator": estimator,
        "range_sensor": range_sensor,
        "obstacle_avoidance": avoidance,
        "kinematic_controller": controller,
        "adaptive_compensator": compensator,
        "target_pose_hold": target_hold,
    }
    if video_fps is not None:
        systems["frame_recorder"] = recorder
    return ExperimentDiagram(diagram, s, robot, loggers, systems, visualizer)
