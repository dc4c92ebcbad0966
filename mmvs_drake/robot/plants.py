"""The one factory of robot plants: the multibody robot or the reduced model, by name.

``add_robot(builder, scene_graph, config)`` builds the plant named by
``config.plant`` of the robot named by ``config.name`` (its description,
``models/robots/<name>.yaml``) and returns a :class:`RobotPorts` with the same ports, sizes
and units whichever plant it is, so that nothing downstream knows which one
it got:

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

* ``"multibody"`` (:mod:`mmvs_drake.robot.multibody_plant`): the robot as the
  commercial one behaves: a discrete MultibodyPlant driven by its own
  velocity servos, with a tire model; its geometry is the dynamic plant's,
  so scene obstacles collide with the platform.
* ``"reduced"`` (:mod:`mmvs_drake.robot.reduced_plant`): the paper's
  velocity-input model (Martins platform, first-order joint servos). Its
  geometry is a kinematic-only MultibodyPlant of the same model that is *not*
  a system of the diagram: ``MultibodyPositionToGeometryPose`` places it in
  the SceneGraph from the reduced model's ``q``. No contact is simulated.

``X_WC`` is computed from ``q`` by :class:`CameraPoseFromQ`
(``RobotKinematics(robot).X_WC``), the same for both plants.
"""

from collections.abc import Callable
from dataclasses import dataclass, field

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
from pydrake.systems.rendering import MultibodyPositionToGeometryPose

from mmvs_drake.checks import require_in
from mmvs_drake.robot.description import DEFAULT_ROBOT, Robot, as_robot, load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import add_mobile_manipulator, check_robot_positions
from mmvs_drake.robot.multibody_plant import MultibodyRobotParams, add_multibody_robot
from mmvs_drake.robot.reduced_plant import ReducedPlantParams, SymbolicReducedRobot

#: The plant names ``RobotConfig.plant`` accepts.
PLANT_NAMES = ("multibody", "reduced")

SceneCallback = Callable[[MultibodyPlant], object]


@dataclass
class RobotConfig:
    """Which robot plant to build, and the parameters of each.

    Attributes
    ----------
    name : str
        The robot: a description ``models/robots/<name>.yaml`` (or a path to one);
        default :data:`~mmvs_drake.robot.description.DEFAULT_ROBOT`.
    plant : str
        ``"multibody"`` (default: the robot as the real one behaves) or
        ``"reduced"`` (the paper's velocity-input model, fast).
        Every empty parameter of either plant is the robot's.
    multibody : MultibodyRobotParams
        Parameters of the multibody robot (used when ``plant == "multibody"``).
    reduced : ReducedPlantParams
        Parameters of the reduced model (used when ``plant == "reduced"``).
    """

    name: str = DEFAULT_ROBOT
    plant: str = "multibody"
    multibody: MultibodyRobotParams = field(default_factory=MultibodyRobotParams)
    reduced: ReducedPlantParams = field(default_factory=ReducedPlantParams)

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "robot") -> None:
        """Raise ``ValueError`` naming the field (``robot.plant must be one of [...]``).

        Unknown robot: ``FileNotFoundError`` (listing the known ones); parameters
        of the wrong size for the robot: ``ValueError`` naming the field.
        """
        require_in(f"{prefix}.plant", self.plant, PLANT_NAMES)
        robot = self.robot()
        self.multibody.validate(f"{prefix}.multibody", robot)
        self.reduced.validate(f"{prefix}.reduced", robot)
        if self.plant == "reduced":
            ReducedPlantParams.check_robot(robot, f"{prefix}.reduced")

    def robot(self) -> Robot:
        """The robot :attr:`name` names (its loaded description)."""
        return load_robot(self.name)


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

        ``root_context`` is the context of the diagram that contains the robot
        (any root context that contains it). For the multibody robot the plant
        velocities are ``N(q0) v0`` (no side slip) and the servo integrators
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

    def __init__(
        self,
        kinematics: RobotKinematics | None = None,
        keep_alive: object = None,
        robot: Robot | str | None = None,
    ):
        super().__init__()
        robot = as_robot(robot)
        if kinematics is not None and kinematics.robot.name != robot.name:
            raise ValueError(
                f"kinematics of the robot {kinematics.robot.name!r} given for {robot.name!r}"
            )
        self._kinematics = kinematics if kinematics is not None else RobotKinematics(robot)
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


def add_robot(
    builder: DiagramBuilder,
    scene_graph: SceneGraph,
    config: RobotConfig | None = None,
    add_scene: SceneCallback | None = None,
    kinematics: RobotKinematics | None = None,
) -> RobotPorts:
    """Builds the plant named by ``config.plant`` in ``builder``; returns its ports.

    Parameters
    ----------
    builder : the diagram builder; ``scene_graph`` must already be one of its systems.
    scene_graph : receives the robot's geometry (and the scene's).
    config : which plant and its parameters (default: ``RobotConfig()``, multibody).
    add_scene : optional ``add_scene(plant)`` adding static scene models (e.g.
        :func:`~mmvs_drake.robot.models.add_floor`, ``add_obstacle``) to the
        robot's plant before ``Finalize``, so that in the multibody plant
        obstacles collide with the robot. It must add welded models only.
        Other plants sharing ``scene_graph`` must not have collision geometry
        that can touch the robot's: Drake's MultibodyPlant refuses contact
        results with geometry it does not own (visual geometry is fine).
    kinematics : the robot's kinematics for ``X_WC`` (e.g. the station's); default: its own.

    Raises
    ------
    FileNotFoundError
        If a model file is missing (named in the message).
    ValueError
        If the configuration is invalid (the field is named), ``add_scene``
        added degrees of freedom, or ``kinematics`` is another robot's.
    """
    config = config if config is not None else RobotConfig()
    config.validate()
    description = config.robot()
    if config.plant == "multibody":
        robot = add_multibody_robot(
            builder, scene_graph, config.multibody, add_scene, robot=description
        )
        source, plant, instance = robot.drive, robot.plant, robot.instance
        set_state = robot.set_state
    else:
        source, plant, instance = _add_reduced_robot(
            builder, scene_graph, config.reduced, add_scene, description
        )
        set_state = source.set_state
    pose = CameraPoseFromQ(kinematics, keep_alive=plant, robot=description)
    camera_pose = builder.AddNamedSystem("robot_camera_pose", pose)
    builder.Connect(source.GetOutputPort("q"), camera_pose.GetInputPort("q"))
    return RobotPorts(
        v_ref=source.GetInputPort("v_ref"),
        q=source.GetOutputPort("q"),
        v=source.GetOutputPort("v"),
        X_WC=camera_pose.GetOutputPort("X_WC"),
        overloaded=source.GetOutputPort("overloaded"),
        plant=plant,
        instance=instance,
        kind=config.plant,
        robot=description,
        _set_state=set_state,
    )


def make_robot_diagram(
    config: RobotConfig | None = None, add_scene: SceneCallback | None = None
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
    ports = add_robot(builder, scene_graph, config, add_scene)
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
