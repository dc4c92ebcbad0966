"""The functions that add the robot, the target, the floor and the obstacle to a plant.

The model files are those of the package :mod:`mmvs_drake.robot.package` (their frames:
``docs/architecture.md``) or, for a robot, its description's model file as its vendor
publishes it (:mod:`mmvs_drake.robot.model_file` fixes its meshes and packages at load;
:func:`add_mobile_manipulator` locks joints, mounts the camera and creates actuators in
code: docs/robots.md#bring-your-own-robot). Every function raises ``FileNotFoundError``
naming the file when a model is missing, before Drake's parser sees it. The obstacle is
built with Drake's API, not from a file.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.geometry import CollisionFilterDeclaration, Cylinder, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import (
    FixedOffsetFrame,
    JointActuator,
    ModelInstanceIndex,
    PlanarJoint,
    SpatialInertia,
    WeldJoint,
)

from mmvs_drake.checks import require_positive
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.model_file import model_package_map, prepared_urdf
from mmvs_drake.robot.package import make_parser, model_path, model_url, package_map

TARGET_MODEL = "target.sdf"
FLOOR_MODEL = "floor.sdf"

#: Diffuse colour (RGBA, 0..1) of the obstacles.
OBSTACLE_COLOR_RGBA = (0.95, 0.6, 0.1, 1.0)
#: Coulomb friction (static, dynamic) of the obstacles: the SDF parser's default.
OBSTACLE_FRICTION = (1.0, 1.0)
#: Mass (kg) of an obstacle's body (welded, so it only enters total masses).
OBSTACLE_MASS_KG = 1.0

#: Vertical distance (m) from the centre of marker_2 up to the centre of marker_1.
MARKER_SEPARATION_M = 0.30
#: Radius (m) of each spherical marker.
MARKER_RADIUS_M = 0.03
#: Diffuse RGB colours of the markers (marker_1 red, marker_2 blue), 0..1.
MARKER_COLORS_RGB = ((1.0, 0.0, 0.0), (0.0, 0.0, 1.0))
#: Names of the marker bodies in the target model, marker 1 first.
MARKER_BODIES = ("marker_1", "marker_2")


def _add_model_file(plant: MultibodyPlant, name: str) -> ModelInstanceIndex:
    """Parses the model file ``name`` of the package into ``plant``; its one instance."""
    model_path(name)  # FileNotFoundError naming the path, before the parser.
    (instance,) = make_parser(plant).AddModels(url=model_url(name))
    return instance


def _add_planar_base(plant: MultibodyPlant, instance: ModelInstanceIndex, body: str, name: str):
    """Joins ``body`` of ``instance`` to the world with a planar joint (x, y, yaw) in W."""
    joint = PlanarJoint(name, plant.world_frame(), plant.GetFrameByName(body, instance))
    return plant.AddJoint(joint)


def add_mobile_manipulator(plant: MultibodyPlant, robot: Robot) -> ModelInstanceIndex:
    """Adds the robot and the planar joint ``platform_planar`` world → its platform body.

    The model file is parsed as its vendor publishes it (:func:`parse_robot_model`); then
    the description's ``locked_joints`` are welded at their positions, its
    ``camera_mount`` adds the camera frame, and each arm joint without an actuator gets
    one named after the joint, with the model's effort limit (:func:`arm_actuators`).
    The generalized positions of the returned instance are, in this order,
    ``[x, y, ψ, θ1 … θn]`` (the planar joint first, then the arm's joints as the
    description lists them), and the generalized velocities ``[ẋ, ẏ, ψ̇, θ̇1 … θ̇n]``
    with ẋ, ẏ in W.

    Raises
    ------
    ValueError
        If the model's joints are not, in order, the planar joint and the
        description's arm joints, or a named joint, body or frame is missing (the
        message names the description's field and the model).
    """
    instance, efforts = parse_robot_model(plant, robot)
    _lock_joints(plant, instance, robot)
    _mount_camera(plant, instance, robot)
    _check_robot_names(plant, instance, robot)
    _add_missing_actuators(plant, instance, robot, efforts)
    _add_planar_base(plant, instance, robot.description.platform_body, "platform_planar")
    _check_robot_coordinates(plant, instance, robot)
    return instance


def parse_robot_model(plant: MultibodyPlant, robot: Robot) -> tuple[ModelInstanceIndex, dict]:
    """Parses the robot's model file into ``plant``: its instance and the ``<limit effort>``
    of each joint (N or N·m) a URDF gives (an SDF's are on the actuators Drake makes).

    A URDF is read through :func:`~mmvs_drake.robot.model_file.prepared_urdf` (its meshes
    and ``package://`` URLs resolved and converted in memory); an SDF as it is.
    """
    path = robot.model_file
    if not path.is_file():
        raise FileNotFoundError(
            f"{robot.path}: model {robot.description.model}: no such file {path}"
        )
    parser = make_parser(plant)
    if path.suffix.lower() == ".urdf":
        packages = model_package_map(path, package_map())
        names = tuple(sorted(packages.GetPackageNames()))
        prepared = prepared_urdf(
            str(path.resolve()), names, tuple(packages.GetPath(n) for n in names)
        )
        (instance,) = parser.AddModelsFromString(prepared.text, "urdf")
        return instance, dict(prepared.effort_limits)
    (instance,) = parser.AddModels(file_name=str(path))
    return instance, {}


def _lock_joints(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """Weld each of ``locked_joints`` at its position (rad or m): its actuators removed,
    the joint replaced by a weld of the same name and the same frames, at the pose the
    joint has at that position."""
    for name, value in robot.description.locked_joints.items():
        field_name = f"{robot.path}: locked_joints.{name}"
        if not plant.HasJointNamed(name, instance):
            raise ValueError(
                f"{field_name}: the model {robot.description.model} has no such joint"
            )
        joint = plant.GetJointByName(name, instance)
        kind = joint.type_name()
        if kind == "revolute":
            X_FM = RigidTransform(AngleAxis(float(value), joint.revolute_axis()), np.zeros(3))
        elif kind == "prismatic":
            X_FM = RigidTransform(float(value) * np.asarray(joint.translation_axis()))
        else:
            raise ValueError(
                f"{field_name}: only revolute, continuous and prismatic joints can be locked, "
                f"the model's is {kind!r}"
            )
        lower, upper = joint.position_lower_limits()[0], joint.position_upper_limits()[0]
        if not lower <= value <= upper:
            raise ValueError(
                f"{field_name}: {value!r} is outside the joint's limits [{lower:g}, {upper:g}] "
                f"({joint_units(joint)[0]})"
            )
        for actuator in joint_actuators(plant, instance).get(name, ()):
            plant.RemoveJointActuator(actuator)
        parent, child = joint.frame_on_parent(), joint.frame_on_child()
        plant.RemoveJoint(joint)
        plant.AddJoint(WeldJoint(name, parent, child, X_FM))


def _mount_camera(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """Add ``camera_frame`` on ``camera_mount.parent`` at ``camera_mount.X_PC``, if given."""
    d = robot.description
    mount = d.camera_mount
    if not mount.parent:
        return
    if not plant.HasFrameNamed(mount.parent, instance):
        raise ValueError(
            f"{robot.path}: camera_mount.parent: the model {d.model} has no body or frame "
            f"named {mount.parent!r}"
        )
    if plant.HasFrameNamed(d.camera_frame, instance):
        raise ValueError(
            f"{robot.path}: camera_frame: the model {d.model} has a frame {d.camera_frame!r} "
            "already; give camera_mount's frame another name, or drop camera_mount"
        )
    parent = plant.GetFrameByName(mount.parent, instance)
    X_PC = mount.X_PC.GetDeterministicValue()
    plant.AddFrame(FixedOffsetFrame(d.camera_frame, parent, X_PC, instance))


def joint_units(joint) -> tuple[str, str]:
    """(position, effort) units of a joint: ``("m", "N")`` for a prismatic joint,
    ``("rad", "N·m")`` otherwise."""
    return ("m", "N") if joint.type_name() == "prismatic" else ("rad", "N·m")


def joint_actuators(plant: MultibodyPlant, instance) -> dict[str, list[JointActuator]]:
    """The actuators of ``instance``'s joints, by joint name (whatever their own names)."""
    actuators: dict[str, list[JointActuator]] = {}
    for index in plant.GetJointActuatorIndices():  # (per instance: only once finalized)
        actuator = plant.get_joint_actuator(index)
        if actuator.model_instance() != instance:
            continue
        actuators.setdefault(actuator.joint().name(), []).append(actuator)
    return actuators


def arm_actuators(plant: MultibodyPlant, instance, robot: Robot) -> list[JointActuator]:
    """The actuator of each arm joint (n), in the order of ``arm_joints``."""
    actuators = joint_actuators(plant, instance)
    out = []
    for name in robot.arm_joints:
        found = actuators.get(name, [])
        if len(found) != 1:
            raise ValueError(
                f"{robot.description.model}: arm joint {name!r} must have one actuator, "
                f"has {len(found)}"
            )
        out.append(found[0])
    return out


def _add_missing_actuators(plant: MultibodyPlant, instance, robot: Robot, efforts: dict) -> None:
    """An actuator named after its joint, with the model's ``<limit effort>``, for each arm
    joint the model gives none (a URDF without ``<transmission>``)."""
    actuated = joint_actuators(plant, instance)
    for name in robot.arm_joints:
        if name in actuated:
            continue
        joint = plant.GetJointByName(name, instance)
        effort = float(efforts.get(name, 0.0))
        if not (np.isfinite(effort) and effort > 0):
            raise ValueError(
                f"{robot.description.model}: arm joint {name!r} has no actuator and no "
                f"effort limit > 0 (<limit effort=...> in {joint_units(joint)[1]}) to make one "
                f"from; got {efforts.get(name)!r}"
            )
        plant.AddJointActuator(name, joint, effort)


def _check_robot_names(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """The bodies, frame and joints the description names must be in its model."""
    d = robot.description
    checks = [
        ("platform_body", d.platform_body, plant.HasBodyNamed),
        ("camera_body", d.camera_body, plant.HasBodyNamed),
        ("camera_frame", d.camera_frame, plant.HasFrameNamed),
        *(("arm_joints", joint, plant.HasJointNamed) for joint in d.arm_joints),
    ]
    for field_name, name, has in checks:
        if not has(name, instance):
            raise ValueError(
                f"{robot.path}: {field_name}: the model {d.model} has no "
                f"{field_name.split('_')[-1].rstrip('s')} named {name!r}"
            )


def _check_robot_coordinates(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """The robot must move by the planar joint and its arm joints only (the others welded);
    the order of q (the arm's joints base to tip) is checked once the plant is finalized
    (:func:`check_robot_positions`)."""
    moving = {
        plant.get_joint(i).name()
        for i in plant.GetJointIndices(instance)
        if plant.get_joint(i).type_name() != "weld"
    }
    expected = {"platform_planar", *robot.arm_joints}
    if moving != expected:
        others = sorted(moving - expected)
        raise ValueError(
            f"{robot.path}: the robot {robot.name!r} must move by the planar joint and its "
            f"arm_joints {list(robot.arm_joints)} only; the model {robot.description.model} "
            f"also moves by {others} (list them in locked_joints with the position to weld "
            f"them at, or in arm_joints)"
            if others
            else f"{robot.path}: arm_joints: the model's moving joints are {sorted(moving)}"
        )


def filter_self_collisions(plant: MultibodyPlant, scene_graph, instance, robot: Robot) -> None:
    """Apply the description's ``self_collision_filter`` to the finalized ``plant``.

    ``all_pairs``: no two geometries of the robot collide (Drake's
    ``CollisionFilterDeclaration().ExcludeWithin`` of all its bodies' geometries); the
    robot still collides with the scene. ``adjacent``: Drake's own filter (a body and its
    parent, bodies welded together); a robot whose other links touch at its home pose
    is then refused, the pairs named (:func:`self_contacts`).
    """
    if robot.description.self_collision_filter == "adjacent":
        touching = self_contacts(robot)
        if touching:
            raise ValueError(
                f"{robot.path}: self_collision_filter: with 'adjacent', the robot's links "
                f"touch at the home pose ({'; '.join(touching)}): their contact would jam "
                "the joints; use all_pairs, or move home_arm_angles"
            )
        return
    bodies = [plant.get_body(index) for index in plant.GetBodyIndices(instance)]
    geometries = plant.CollectRegisteredGeometries(bodies)
    scene_graph.collision_filter_manager().Apply(
        CollisionFilterDeclaration().ExcludeWithin(geometries)
    )


_SELF_CONTACTS: dict[tuple[str, tuple[float, ...]], list[str]] = {}


def self_contacts(robot: Robot, q: np.ndarray | None = None) -> list[str]:
    """The pairs of the robot's links in contact at ``q`` (default: the home pose) under
    Drake's own filter only (adjacent bodies and welded bodies never collide), as
    ``"body_a–body_b (depth d mm)"``; cached per robot and q."""
    q = robot.home_q() if q is None else np.asarray(q, dtype=float)
    key = (robot.name, tuple(float(x) for x in q))
    if key in _SELF_CONTACTS:
        return list(_SELF_CONTACTS[key])
    from pydrake.multibody.plant import AddMultibodyPlantSceneGraph
    from pydrake.systems.framework import DiagramBuilder

    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    instance = add_mobile_manipulator(plant, robot)
    plant.Finalize()
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), instance, q)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    inspector = query.inspector()
    pairs = []
    for pair in query.ComputePointPairPenetration():
        names = sorted(
            plant.GetBodyFromFrameId(inspector.GetFrameId(g)).name()
            for g in (pair.id_A, pair.id_B)
        )
        pairs.append(f"{names[0]}–{names[1]} (depth {1e3 * pair.depth:.1f} mm)")
    _SELF_CONTACTS[key] = sorted(pairs)
    return list(_SELF_CONTACTS[key])


def check_robot_positions(plant: MultibodyPlant, instance, robot: Robot) -> None:
    """After ``Finalize``: q of ``instance`` is ``[x, y, ψ, θ1 … θn]``, in the given order."""
    starts = [plant.GetJointByName(name, instance).position_start() for name in robot.arm_joints]
    planar = plant.GetJointByName("platform_planar", instance).position_start()
    offsets = [s - planar for s in starts]
    if offsets != list(range(3, 3 + robot.num_arm_joints)):
        raise ValueError(
            f"{robot.description.model}: arm_joints {list(robot.arm_joints)} must be listed base "
            f"to tip (their positions are at offsets {offsets} after the planar joint)"
        )


def add_target(plant: MultibodyPlant, sdf_text: str | None = None) -> ModelInstanceIndex:
    """Adds the target and the planar joint ``target_planar`` world→``target_base``.

    Positions of the instance: ``[x, y, ψ, mast_height]``; ``mast_height`` is
    the height (m) of marker_2's centre above the floor. ``sdf_text``: the target's SDF
    with other markers (``vision.fiducials.tag_target_sdf``), default ``TARGET_MODEL``.
    """
    if sdf_text is None:
        instance = _add_model_file(plant, TARGET_MODEL)
    else:
        (instance,) = make_parser(plant).AddModelsFromString(sdf_text, "sdf")
    _add_planar_base(plant, instance, "target_base", "target_planar")
    return instance


def add_obstacle(
    plant: MultibodyPlant,
    center_xy: tuple[float, float] | np.ndarray,
    radius: float,
    height: float,
    name: str = "obstacle",
) -> ModelInstanceIndex:
    """Adds a vertical cylinder (``radius``, ``height`` in m) with its base at ``center_xy``.

    The model instance ``name`` holds one body ``obstacle`` whose frame is at the
    centre of the cylinder's base, welded to the world at ``(x, y, 0)``; its
    geometries ``obstacle_visual`` (:data:`OBSTACLE_COLOR_RGBA`, illustration and
    perception) and ``obstacle_collision`` (Coulomb friction
    :data:`OBSTACLE_FRICTION`) are the cylinder.
    """
    require_positive("obstacle.radius", radius)
    require_positive("obstacle.height", height)
    x, y = np.asarray(center_xy, dtype=float).reshape(2)
    instance = plant.AddModelInstance(name)
    body = plant.AddRigidBody(
        "obstacle",
        instance,
        SpatialInertia.SolidCylinderWithMassAboutEnd(
            OBSTACLE_MASS_KG, radius, height, np.array([0.0, 0.0, 1.0])
        ),
    )
    shape = Cylinder(radius, height)
    X_BG = RigidTransform([0.0, 0.0, height / 2.0])
    if plant.geometry_source_is_registered():
        plant.RegisterVisualGeometry(
            body, X_BG, shape, "obstacle_visual", np.array(OBSTACLE_COLOR_RGBA)
        )
        proximity = ProximityProperties()
        proximity.AddProperty("material", "coulomb_friction", CoulombFriction(*OBSTACLE_FRICTION))
        plant.RegisterCollisionGeometry(body, X_BG, shape, "obstacle_collision", proximity)
    plant.WeldFrames(plant.world_frame(), body.body_frame(), RigidTransform([x, y, 0.0]))
    return instance


def add_floor(plant: MultibodyPlant) -> ModelInstanceIndex:
    """Adds the floor (visual only; its top face is z = 0) welded to the world."""
    instance = _add_model_file(plant, FLOOR_MODEL)
    plant.WeldFrames(plant.world_frame(), plant.GetFrameByName("floor", instance))
    return instance
