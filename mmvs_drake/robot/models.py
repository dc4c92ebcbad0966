"""The functions that add the robot, the target, the floor and the obstacle to a plant.

The model files are those of the package :mod:`mmvs_drake.robot.package` (their frames:
``docs/architecture.md``). Every function raises ``FileNotFoundError`` naming the file
when a model is missing, before Drake's parser sees it. The obstacle is built with
Drake's API, not from a file.
"""

from __future__ import annotations

import numpy as np
from pydrake.geometry import Cylinder, ProximityProperties
from pydrake.math import RigidTransform
from pydrake.multibody.plant import CoulombFriction, MultibodyPlant
from pydrake.multibody.tree import ModelInstanceIndex, PlanarJoint, SpatialInertia

from mmvs_drake.checks import require_positive
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.package import make_parser, model_path, model_url, resolve_url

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

    The generalized positions of the returned instance are, in this order,
    ``[x, y, ψ, θ1 … θn]`` (the planar joint first, then the arm's joints as the
    description lists them), and the generalized velocities ``[ẋ, ẏ, ψ̇, θ̇1 … θ̇n]``
    with ẋ, ẏ in W.

    Raises
    ------
    ValueError
        If the model's joints are not, in order, the planar joint and the
        description's arm joints (the message names the model and the joints).
    """
    url = robot.description.model
    resolve_url(url)  # FileNotFoundError naming the URL and path, before the parser.
    (instance,) = make_parser(plant).AddModels(url=url)
    _check_robot_names(plant, instance, robot)
    _add_planar_base(plant, instance, robot.description.platform_body, "platform_planar")
    _check_robot_coordinates(plant, instance, robot)
    return instance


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
        raise ValueError(
            f"{robot.description.model}: the robot {robot.name!r} must move by the planar "
            f"joint and its arm_joints {list(robot.arm_joints)} only; the model's moving joints "
            f"are {sorted(moving)} (make the others fixed, or list them in arm_joints)"
        )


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
