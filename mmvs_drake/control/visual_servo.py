"""The paper's controller of Fig. 3 as one Diagram, wired onto a station's ports.

:func:`add_visual_servo_controller` adds the controller to a builder that
holds a station and connects it by port name alone::

    station.features_px, .valid, .X_WC_frame ─► TargetReconstructor ─► AlphaBetaEstimator
    station.range_distance_m, .range_incidence_rad ─► ObstacleAvoidance (eqs. 11–12)
    station.q, reconstruction, estimate, avoidance ─► KinematicController (eq. 9) ─► v_c
    v_c, station.v ─► AdaptiveCompensator (eqs. 16–18, 24) ─► v_ref ─► station.v_ref
    KinematicController.stopped ─► AdaptiveCompensator.hold (freeze, ramp v_ref to 0)

Any system with those ports can stand in for the station (another robot, a
hardware interface). The controller Diagram (name ``visual_servo_controller``)
exports ``v_ref`` and the signals worth logging (:data:`CONTROLLER_OUTPUTS`);
its blocks are found by name (``controller.GetSubsystemByName("kinematic_controller")``).
The blocks' rates and offsets are in their parameters
(:class:`VisualServoParams`; a scenario fills them from its
:class:`~mmvs_drake.control.timing.LoopTiming`).
"""

from __future__ import annotations

from dataclasses import dataclass

from pydrake.systems.framework import Diagram, DiagramBuilder

from mmvs_drake.control.adaptive_compensator import AdaptiveCompensator, AdaptiveParams
from mmvs_drake.control.kinematic_controller import KinematicController, KinematicControllerParams
from mmvs_drake.control.obstacle_avoidance import ObstacleAvoidance, ObstacleAvoidanceParams
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.vision.estimator import AlphaBetaEstimator, AlphaBetaParams
from mmvs_drake.vision.reconstruction import ReconstructionParams, TargetReconstructor

#: The controller's inputs: the station's output of the same name feeds each.
CONTROLLER_INPUTS = (
    "q",
    "v",
    "X_WC_frame",
    "features_px",
    "valid",
    "range_distance_m",
    "range_incidence_rad",
)

#: Exported outputs of the controller: name → (block, port of the block).
CONTROLLER_OUTPUTS = {
    "v_ref": ("adaptive_compensator", "v_ref"),
    "chi_hat": ("adaptive_compensator", "chi_hat"),
    "v_c": ("kinematic_controller", "v_c"),
    "xi_px": ("kinematic_controller", "xi_px"),
    "arm_manipulability": ("kinematic_controller", "arm_manipulability"),
    "visual_manipulability": ("kinematic_controller", "manipulability"),
    "condition_number": ("kinematic_controller", "condition_number"),
    "stopped": ("kinematic_controller", "stopped"),
    "searching": ("kinematic_controller", "searching"),
    "v_c_scale": ("kinematic_controller", "v_c_scale"),
    "target_p_W_hat": ("alpha_beta_estimator", "p_W_hat"),
    "target_v_W_hat": ("alpha_beta_estimator", "v_W_hat"),
    "coasting": ("alpha_beta_estimator", "coasting"),
    "depths_m": ("target_reconstructor", "depths_m"),
    "obstacle_v": ("obstacle_avoidance", "obstacle_v"),
}


@dataclass
class VisualServoParams:
    """The parameters of the controller's blocks, each with its rate and offset.

    Attributes
    ----------
    reconstruction : marker geometry of the target (TargetReconstructor).
    estimator : the α-β estimator.
    kinematic : eq. (9); ``focal_px`` must be the camera's.
    avoidance : eqs. (11)–(12).
    adaptive : eqs. (16)–(18), (24).
    """

    reconstruction: ReconstructionParams
    estimator: AlphaBetaParams
    kinematic: KinematicControllerParams
    avoidance: ObstacleAvoidanceParams
    adaptive: AdaptiveParams


def _add_blocks(builder: DiagramBuilder, params: VisualServoParams, kinematics) -> dict:
    """The five blocks of the controller, named, sized by the robot of ``kinematics`` and
    bounded by its limits (``robot_limits(robot)``)."""
    robot = kinematics.robot
    limits = robot_limits(robot)
    blocks = {
        "target_reconstructor": TargetReconstructor(
            params.reconstruction, params.kinematic.focal_px
        ),
        "alpha_beta_estimator": AlphaBetaEstimator(params.estimator),
        "obstacle_avoidance": ObstacleAvoidance(params.avoidance),
        "kinematic_controller": KinematicController(
            params.kinematic,
            kinematics,
            velocity_limits=limits.velocity,
            marker_separation_m=params.reconstruction.marker_separation_m,
        ),
        "adaptive_compensator": AdaptiveCompensator(
            params.adaptive,
            velocity_limits=limits.velocity,
            acceleration_limits=limits.acceleration,
            robot=robot,
        ),
    }
    return {name: builder.AddNamedSystem(name, block) for name, block in blocks.items()}


def make_visual_servo_controller(
    params: VisualServoParams, kinematics: RobotKinematics | None = None
) -> Diagram:
    """The controller Diagram (ports :data:`CONTROLLER_INPUTS`, ``v_ref`` and
    :data:`CONTROLLER_OUTPUTS`)."""
    kinematics = kinematics if kinematics is not None else RobotKinematics()
    builder = DiagramBuilder()
    b = _add_blocks(builder, params, kinematics)
    reconstructor, estimator = b["target_reconstructor"], b["alpha_beta_estimator"]
    avoidance, controller = b["obstacle_avoidance"], b["kinematic_controller"]
    compensator = b["adaptive_compensator"]
    inputs = {
        "q": [controller.GetInputPort("q")],
        "v": [compensator.GetInputPort("v")],
        "X_WC_frame": [reconstructor.GetInputPort("X_WC")],
        "features_px": [
            reconstructor.GetInputPort("features_px"),
            controller.GetInputPort("features_px"),
        ],
        "valid": [reconstructor.GetInputPort("valid"), controller.GetInputPort("valid")],
        "range_distance_m": [avoidance.GetInputPort("distance_m")],
        "range_incidence_rad": [avoidance.GetInputPort("incidence_rad")],
    }
    for name in CONTROLLER_INPUTS:
        first, *others = inputs[name]
        builder.ExportInput(first, name)
        for port in others:
            builder.ConnectInput(name, port)
    connect = builder.Connect
    connect(reconstructor.GetOutputPort("target_p_W"), estimator.GetInputPort("p_W_measured"))
    connect(reconstructor.GetOutputPort("valid"), estimator.GetInputPort("valid"))
    connect(reconstructor.GetOutputPort("depths_m"), controller.GetInputPort("depths_m"))
    connect(estimator.GetOutputPort("v_W_hat"), controller.GetInputPort("target_v_W_hat"))
    connect(estimator.GetOutputPort("p_W_hat"), controller.GetInputPort("target_p_W_hat"))
    connect(avoidance.GetOutputPort("obstacle_v"), controller.GetInputPort("obstacle_v"))
    connect(controller.GetOutputPort("v_c"), compensator.GetInputPort("v_c"))
    # The safe stop (features invalid) holds the compensator: no wind-up on v_c = 0.
    connect(controller.GetOutputPort("stopped"), compensator.GetInputPort("hold"))
    for name, (block, port) in CONTROLLER_OUTPUTS.items():
        builder.ExportOutput(b[block].GetOutputPort(port), name)
    diagram = builder.Build()
    diagram.set_name("visual_servo_controller")
    return diagram


def add_visual_servo_controller(
    builder: DiagramBuilder,
    station,
    params: VisualServoParams,
    kinematics: RobotKinematics | None = None,
) -> Diagram:
    """Adds the controller to ``builder`` and closes the loop on ``station`` by port name.

    Parameters
    ----------
    builder : a builder that already holds ``station``.
    station : a System with the outputs :data:`CONTROLLER_INPUTS` and the input
        ``v_ref`` (e.g. :func:`mmvs_drake.scenarios.station.make_station`).
    params : the blocks' parameters.
    kinematics : the robot's kinematics (default: the station's ``kinematics``
        attribute, or a new :class:`RobotKinematics`).

    Returns
    -------
    The controller Diagram, a subsystem of ``builder``.
    """
    if kinematics is None:
        kinematics = getattr(station, "kinematics", None)
    controller = builder.AddSystem(make_visual_servo_controller(params, kinematics))
    for name in CONTROLLER_INPUTS:
        builder.Connect(station.GetOutputPort(name), controller.GetInputPort(name))
    builder.Connect(controller.GetOutputPort("v_ref"), station.GetInputPort("v_ref"))
    return controller
