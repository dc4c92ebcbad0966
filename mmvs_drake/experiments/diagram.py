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

All controller-side blocks are discrete. Their updates are staggered by a
millisecond after each camera frame (camera at k·T, estimator at k·T + 1 ms,
range sensor/avoidance/controller at k·T + 2 ms, compensator at k·T + 3 ms),
so each block reads the output its upstream block produced for the same
frame: Drake's discrete updates at one instant all read the pre-update state.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np
from pydrake.geometry import Meshcat, MeshcatVisualizer, MeshcatVisualizerParams, Role, SceneGraph
from pydrake.systems.framework import Diagram, DiagramBuilder, OutputPort
from pydrake.systems.primitives import LogVectorOutput, VectorLogSink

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
from mmvs_drake.vision.reconstruction import TargetReconstructor
from mmvs_drake.vision.rendered_camera import add_kinematic_target, add_rendered_camera

#: Stagger of the controller-side discrete updates after each camera frame (s).
STAGE_DELAY_S = 1e-3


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

    def set_initial_conditions(self, root_context) -> None:
        """q(0) = scenario.q0, v(0) = 0."""
        self.robot.set_initial_state(root_context, np.asarray(self.scenario.q0), np.zeros(5))


def _log(builder, loggers, name: str, port: OutputPort, period: float) -> None:
    logger = LogVectorOutput(port, builder, period)
    logger.set_name(f"log_{name}")
    loggers[name] = logger


def build_diagram(scenario: Scenario, meshcat: Meshcat | None = None) -> ExperimentDiagram:
    """Builds the diagram of Fig. 3 for a (validated) scenario.

    Parameters
    ----------
    scenario : the run's scenario; it is resolved here (:func:`resolve_scenario`).
    meshcat : when given, a MeshcatVisualizer draws the scene.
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
    _, target_positions = add_kinematic_target(builder, scene_graph)
    builder.Connect(target_motion.GetOutputPort("target_positions"), target_positions)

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

    # Vision: reconstruction and the α-β estimator (just after each frame).
    reconstructor = builder.AddSystem(TargetReconstructor(s.reconstruction, s.camera.focal_px))
    reconstructor.set_name("target_reconstructor")
    builder.Connect(features, reconstructor.GetInputPort("features_px"))
    builder.Connect(valid, reconstructor.GetInputPort("valid"))
    builder.Connect(robot.X_WC, reconstructor.GetInputPort("X_WC"))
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
        ObstacleAvoidance(dataclasses.replace(s.avoidance, offset_s=2 * STAGE_DELAY_S + 1e-4))
    )
    avoidance.set_name("obstacle_avoidance")
    builder.Connect(range_sensor.GetOutputPort("distance_m"), avoidance.GetInputPort("distance_m"))
    builder.Connect(
        range_sensor.GetOutputPort("incidence_rad"), avoidance.GetInputPort("incidence_rad")
    )

    # The kinematic controller (eq. 9).
    kinematic_params = dataclasses.replace(s.kinematic, offset_s=2 * STAGE_DELAY_S + 2e-4)
    controller = builder.AddSystem(KinematicController(kinematic_params, kin))
    controller.set_name("kinematic_controller")
    builder.Connect(robot.q, controller.GetInputPort("q"))
    builder.Connect(features, controller.GetInputPort("features_px"))
    builder.Connect(valid, controller.GetInputPort("valid"))
    builder.Connect(reconstructor.GetOutputPort("depths_m"), controller.GetInputPort("depths_m"))
    builder.Connect(estimator.GetOutputPort("v_W_hat"), controller.GetInputPort("target_v_W_hat"))
    builder.Connect(avoidance.GetOutputPort("obstacle_v"), controller.GetInputPort("obstacle_v"))

    # The adaptive dynamic compensator (eqs. 16-18, 24) closes the loop.
    adaptive_params = dataclasses.replace(
        s.adaptive, rate_hz=s.kinematic.rate_hz, offset_s=3 * STAGE_DELAY_S
    )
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
    }
    return ExperimentDiagram(diagram, s, robot, loggers, systems, visualizer)
