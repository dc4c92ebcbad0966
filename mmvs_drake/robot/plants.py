"""The one factory of robot plants: the multibody robot or the reduced model, by name.

``add_robot(builder, scene_graph, robot, plant)`` builds the plant of ``robot`` that
``plant`` describes (:class:`~mmvs_drake.robot.plant_params.MultibodyRobotParams` or
:class:`~mmvs_drake.robot.plant_params.ReducedPlantParams`) and returns a
:class:`RobotPorts` with the same ports, sizes and units whichever plant it is, so that
nothing downstream knows which one it got:

==========  =========  =====  =================================================
port        direction  size   meaning
==========  =========  =====  =================================================
``v_ref``   input      num_v  references of v, e.g. ``[u, ω, θ̇1 … θ̇n]`` (m/s, rad/s)
``q``       output     num_q  ``[x, y, ψ, θ1 … θn]`` (P in W; joint angles)
``v``       output     num_v  ``[u, ω, θ̇1 … θ̇n]`` (``[u, v_y, ω, …]``: omni)
``X_WC``    output     abs.   camera pose :class:`~pydrake.math.RigidTransform`
overloaded  output     1      1.0 while an arm servo is stalled (reduced: 0.0)
==========  =========  =====  =================================================

(sizes from :class:`~mmvs_drake.robot.description.Robot`: num_q = 3 + n,
num_v = 2 + n for a differential platform, 3 + n for an omnidirectional one).

* ``"multibody"`` (:mod:`mmvs_drake.robot.multibody_plant`): a discrete MultibodyPlant
  driven by the robot's own velocity servos; scene obstacles collide with the platform.
* ``"reduced"`` (:mod:`mmvs_drake.robot.reduced_plant`): the paper's velocity-input
  model. Its geometry is a kinematic-only MultibodyPlant, not a system of the diagram,
  posed from ``q`` by ``MultibodyPositionToGeometryPose``; no contact.

``X_WC`` is :class:`CameraPoseFromQ` of ``q`` (``RobotKinematics(robot).X_WC``) for both.
"""

import copy
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Union

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
    InputPort,
    LeafSystem,
    OutputPort,
)
from pydrake.systems.primitives import ConstantVectorSource
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from mmvs_drake.checks import require_in, require_positive
from mmvs_drake.robot.description import DEFAULT_ROBOT, Robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import add_mobile_manipulator, check_robot_positions
from mmvs_drake.robot.multibody_plant import add_multibody_robot
from mmvs_drake.robot.plant_params import MultibodyRobotParams, ReducedPlantParams
from mmvs_drake.robot.reduced_plant import SymbolicReducedRobot

#: The plants by name (``--plant NAME``, ``robot.plant: NAME``) and their parameters' types.
PLANTS = {"multibody": MultibodyRobotParams, "reduced": ReducedPlantParams}
#: The plant names.
PLANT_NAMES = tuple(PLANTS)

SceneCallback = Callable[[MultibodyPlant], object]


def plant_name(params: MultibodyRobotParams | ReducedPlantParams) -> str:
    """``"multibody"`` or ``"reduced"``: the name of the plant ``params`` describe.

    Raises
    ------
    ValueError
        ``params`` of neither plant (a plant's name, for instance).
    """
    for name, kind in PLANTS.items():
        if isinstance(params, kind):
            return name
    raise ValueError(
        f"robot.plant must be a MultibodyRobotParams or a ReducedPlantParams (in a scenario: "
        f"!Multibody, !Reduced, or one of {list(PLANTS)}), got {params!r}"
    )


def robot_plant_params(robot: Robot, name: str) -> MultibodyRobotParams | ReducedPlantParams:
    """The robot's own parameters of its plant ``name`` (a copy of ``plants.<name>``)."""
    require_in("robot.plant", name, PLANT_NAMES)
    return copy.deepcopy(getattr(robot.description.plants, name))


@dataclass
class RobotConfig:
    """Which robot, and which of its plants with what parameters.

    Attributes
    ----------
    name : str
        The robot: a description ``models/robots/<name>.yaml`` (or a path to one).
    plant : MultibodyRobotParams | ReducedPlantParams
        The plant and its parameters, a tagged variant in YAML: ``!Multibody`` (the robot
        as the real one behaves) or ``!Reduced`` (the paper's velocity-input model, fast),
        or just the name (``plant: reduced``). A scenario starts from the robot's own
        parameters of the plant it names (its description's ``plants``) and changes what
        it gives.
    """

    name: str = DEFAULT_ROBOT
    plant: Union[MultibodyRobotParams, ReducedPlantParams] = field(
        default_factory=MultibodyRobotParams
    )

    @property
    def plant_name(self) -> str:
        """``"multibody"`` or ``"reduced"``."""
        return plant_name(self.plant)

    def validate(self, robot: Robot, prefix: str = "robot") -> None:
        """Raise ``ValueError`` naming the field of a parameter missing or of the wrong
        size for ``robot``."""
        where = f"{prefix}.plant"
        plant_name(self.plant)  # a plant's parameters, not its name
        if isinstance(self.plant, MultibodyRobotParams):
            self.plant.require_complete(where, robot.num_platform_v, robot.num_arm_joints)
            if not robot.holonomic:  # the lateral tire force holds the unicycle constraint
                require_positive(f"{where}.tires.c_lat", self.plant.tires.c_lat)
        else:
            self.plant.require_complete(where, robot.kind, robot.num_arm_joints)

    def loop_stage_s(self, robot: Robot) -> float:
        """The loop's stage (s, :class:`~mmvs_drake.control.timing.LoopTiming`): one step of
        the multibody plant, its own or, on the reduced plant, the robot's."""
        multibody = self.plant if isinstance(self.plant, MultibodyRobotParams) else None
        multibody = multibody or robot.description.plants.multibody
        return multibody.time_step_s


@dataclass
class RobotPorts:
    """The robot's ports and handles, the same for every plant.

    Attributes
    ----------
    v_ref : InputPort (num_v)  references of v, m/s and rad/s.
    q : OutputPort (num_q)  ``[x, y, ψ, θ1 … θn]``, m and rad.
    v : OutputPort (num_v)  ``[u, ω, θ̇1 … θ̇n]`` (omnidirectional: ``[u, v_y, ω, …]``).
    X_WC : OutputPort (abstract RigidTransform)  pose of the camera frame C in W.
    overloaded : OutputPort (1)  1.0 while an arm servo is stalled against a load
        it cannot carry (multibody: ``MultibodyRobotDrive``; reduced: always 0.0).
    plant : MultibodyPlant  the plant that holds the robot's geometry (the
        dynamic plant for "multibody", the kinematic-only one for "reduced").
    instance : ModelInstanceIndex  the robot's model instance in ``plant``.
    kind : str  the plant's name, one of :data:`PLANT_NAMES`.
    robot : Robot  the robot (its description and sizes).
    """

    v_ref: InputPort
    q: OutputPort
    v: OutputPort
    X_WC: OutputPort
    overloaded: OutputPort
    plant: MultibodyPlant
    instance: ModelInstanceIndex
    kind: str
    robot: Robot
    _set_state: Callable[[Context, np.ndarray, np.ndarray], None] = field(repr=False)

    def set_initial_state(self, root_context: Context, q0: np.ndarray, v0: np.ndarray) -> None:
        """Set the robot's state to ``q0`` (num_q) and ``v0`` (num_v) in ``root_context``.

        ``root_context`` is any root context that contains the robot. On the multibody
        plant the velocities are ``N(q0) v0`` (no side slip) and the servo integrators
        hold the robot there (gravity on the arm, rolling resistance).
        """
        self._set_state(root_context, q0, v0)


class CameraPoseFromQ(LeafSystem):
    """``X_WC`` from ``q``: the camera pose of :class:`RobotKinematics` of the robot.

    Ports
    -----
    input ``q`` (num_q): ``[x, y, ψ, θ1 … θn]``.
    output ``X_WC`` (abstract RigidTransform): pose of the camera frame C in W.
    """

    def __init__(self, kinematics: RobotKinematics, keep_alive: object = None):
        super().__init__()
        robot = kinematics.robot
        self._kinematics = kinematics
        # An object whose lifetime must match this system's (the kinematic-only
        # geometry plant of the reduced robot, which is no system of the diagram).
        self._keep_alive = keep_alive
        self._q_port = self.DeclareVectorInputPort("q", robot.num_q)
        self.DeclareAbstractOutputPort(
            "X_WC",
            lambda: AbstractValue.Make(RigidTransform()),
            self._calc_X_WC,
            prerequisites_of_calc={self._q_port.ticket()},
        )

    def _calc_X_WC(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._kinematics.X_WC(self._q_port.Eval(context)))


def _robot_position_rows(
    plant: MultibodyPlant, instance: ModelInstanceIndex, robot: Robot
) -> np.ndarray:
    """Indices (num_q,) of the robot's ``[x, y, ψ, θ1 … θn]`` in the plant's positions."""
    joints = [plant.GetJointByName("platform_planar", instance)]
    joints += [plant.GetJointByName(name, instance) for name in robot.arm_joints]
    rows = [j.position_start() + k for j in joints for k in range(j.num_positions())]
    return np.asarray(rows, dtype=int)


def _check_static_scene(plant: MultibodyPlant, robot: Robot) -> None:
    if plant.num_positions() != robot.num_q or plant.num_velocities() != robot.num_q:
        raise ValueError(
            "add_scene must add only welded (static) models to the robot's plant; "
            f"the plant has {plant.num_positions()} positions, expected {robot.num_q}"
        )


def _add_reduced_robot(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    params: ReducedPlantParams,
    add_scene: SceneCallback | None,
    description: Robot,
) -> tuple[SymbolicReducedRobot, MultibodyPlant, ModelInstanceIndex]:
    """The reduced model and a kinematic-only plant that shows its geometry."""
    geometry_plant = MultibodyPlant(0.0)
    geometry_plant.RegisterAsSourceForSceneGraph(scene_graph)
    instance = add_mobile_manipulator(geometry_plant, description)
    if add_scene is not None:
        add_scene(geometry_plant)
    geometry_plant.Finalize()
    check_robot_positions(geometry_plant, instance, description)
    _check_static_scene(geometry_plant, description)

    robot = builder.AddSystem(SymbolicReducedRobot(params, description))
    robot.set_name("robot_reduced")
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(geometry_plant))
    to_pose.set_name("robot_geometry_pose")
    # The plant's positions are the robot's q, in q's order (the planar joint is
    # the root of the tree), so q feeds MultibodyPositionToGeometryPose as is.
    rows = _robot_position_rows(geometry_plant, instance, description)
    if not np.array_equal(rows, np.arange(description.num_q)):
        raise RuntimeError(f"unexpected order of the robot's positions in its plant: {rows}")
    builder.Connect(robot.GetOutputPort("q"), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(),
        scene_graph.get_source_pose_port(geometry_plant.get_source_id()),
    )
    return robot, geometry_plant, instance


def _checked(robot: Robot, plant, kinematics: RobotKinematics | None) -> RobotKinematics:
    """The robot's kinematics (``kinematics`` or new), once ``plant`` fits ``robot``."""
    RobotConfig(robot.name, plant).validate(robot)
    if kinematics is None:
        return RobotKinematics(robot)
    if kinematics.robot is not robot:
        raise ValueError(
            f"kinematics of the robot {kinematics.robot.name!r} given for {robot.name!r}"
        )
    return kinematics


def add_robot(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    robot: Robot,
    plant: MultibodyRobotParams | ReducedPlantParams,
    add_scene: SceneCallback | None = None,
    kinematics: RobotKinematics | None = None,
) -> RobotPorts:
    """Builds ``robot``'s plant that ``plant`` describes in ``builder``; returns its ports.

    Parameters
    ----------
    builder : the diagram builder; ``scene_graph`` must already be one of its systems.
    scene_graph : receives the robot's geometry (and the scene's).
    robot : the robot.
    plant : the plant and its parameters, complete (``robot_plant_params(robot, name)``
        or a loaded scenario's ``robot.plant``).
    add_scene : optional ``add_scene(plant)`` adding welded scene models (floor,
        obstacles) to the robot's plant before ``Finalize``, so that obstacles collide with
        the multibody robot; other plants of ``scene_graph`` must not have collision
        geometry that can touch the robot's (Drake refuses contact with geometry a plant
        does not own).
    kinematics : the robot's kinematics for ``X_WC`` (e.g. the station's); default: its own.

    Raises
    ------
    FileNotFoundError
        If a model file is missing (named in the message).
    ValueError
        A parameter missing or of the wrong size (named), ``add_scene`` adding degrees of
        freedom, or ``kinematics`` of another robot.
    """
    kinematics = _checked(robot, plant, kinematics)
    if isinstance(plant, MultibodyRobotParams):
        multibody = add_multibody_robot(builder, scene_graph, plant, robot, add_scene)
        source, geometry_plant, instance = multibody.drive, multibody.plant, multibody.instance
        set_state = multibody.set_state
    else:
        source, geometry_plant, instance = _add_reduced_robot(
            builder, scene_graph, plant, add_scene, robot
        )
        set_state = source.set_state
    pose = CameraPoseFromQ(kinematics, keep_alive=geometry_plant)
    camera_pose = builder.AddNamedSystem("robot_camera_pose", pose)
    builder.Connect(source.GetOutputPort("q"), camera_pose.GetInputPort("q"))
    return RobotPorts(
        v_ref=source.GetInputPort("v_ref"),
        q=source.GetOutputPort("q"),
        v=source.GetOutputPort("v"),
        X_WC=camera_pose.GetOutputPort("X_WC"),
        overloaded=source.GetOutputPort("overloaded"),
        plant=geometry_plant,
        instance=instance,
        kind=plant_name(plant),
        robot=robot,
        _set_state=set_state,
    )


def add_posed_robot(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    robot: Robot,
    q: np.ndarray,
    add_scene: SceneCallback | None = None,
) -> tuple[MultibodyPlant, ConstantVectorSource]:
    """``robot``'s geometry held at the positions ``q`` (num_q: x, y in m, ψ and the arm's
    joints in rad or m), with no dynamics: a scene for a camera's tests and benchmarks.

    Returns the finalized kinematic-only plant ``robot_plant`` (with what ``add_scene``
    adds to it, e.g. the floor) and the constant source of q, whose value may be changed
    in a context.
    """
    plant = MultibodyPlant(0.0)
    plant.set_name("robot_plant")
    plant.RegisterAsSourceForSceneGraph(scene_graph)
    add_mobile_manipulator(plant, robot)
    if add_scene is not None:
        add_scene(plant)
    plant.Finalize()
    source = builder.AddSystem(ConstantVectorSource(np.asarray(q, dtype=float)))
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(plant))
    builder.Connect(source.get_output_port(), to_pose.get_input_port())
    builder.Connect(
        to_pose.get_output_port(), scene_graph.get_source_pose_port(plant.get_source_id())
    )
    return plant, source


def make_robot_diagram(
    robot: Robot,
    plant: MultibodyRobotParams | ReducedPlantParams,
    add_scene: SceneCallback | None = None,
) -> tuple[Diagram, RobotPorts]:
    """A diagram of the robot alone (and a SceneGraph), for tests and users.

    The diagram exports the input ``v_ref`` and the outputs ``q``, ``v``,
    ``X_WC``, ``overloaded`` and ``query_object`` (the SceneGraph's). The returned
    :class:`RobotPorts` holds the *diagram's* exported ports, and its
    ``set_initial_state`` takes the diagram's (or an enclosing) root context.
    """
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    scene_graph.set_name("scene_graph")
    ports = add_robot(builder, scene_graph, robot, plant, add_scene)
    builder.ExportInput(ports.v_ref, "v_ref")
    builder.ExportOutput(ports.q, "q")
    builder.ExportOutput(ports.v, "v")
    builder.ExportOutput(ports.X_WC, "X_WC")
    builder.ExportOutput(ports.overloaded, "overloaded")
    builder.ExportOutput(scene_graph.get_query_output_port(), "query_object")
    diagram = builder.Build()
    diagram.set_name(f"robot_{ports.kind}")
    return diagram, RobotPorts(
        v_ref=diagram.GetInputPort("v_ref"),
        q=diagram.GetOutputPort("q"),
        v=diagram.GetOutputPort("v"),
        X_WC=diagram.GetOutputPort("X_WC"),
        overloaded=diagram.GetOutputPort("overloaded"),
        plant=ports.plant,
        instance=ports.instance,
        kind=ports.kind,
        robot=ports.robot,
        _set_state=ports._set_state,
    )
