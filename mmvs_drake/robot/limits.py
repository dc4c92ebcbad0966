"""The robot's limits, given once: its description (``models/robots/<name>.yaml``)
and its model file (the arm's joint limits, e.g. in ``mobile_manipulator.sdf``).

Every block that bounds a command or a state reads :func:`robot_limits` of its robot; no
other module holds a limit of the robot. :func:`joint_rate_clamp` is the law both plants'
joint servos use to stop at the position limits; :func:`check_payload` refuses a payload
above a body's rating, and :func:`arm_payload_capacity_kg` computes the camera link's
(docs/paper.md#payload-rating).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import functools
from dataclasses import dataclass

import numpy as np
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.models import add_mobile_manipulator, arm_actuators, joint_units

#: Standard gravity, m/s² (Drake's default).
GRAVITY_M_S2 = 9.81


@dataclass(frozen=True)
class RobotLimits:
    """The robot's limits.

    Attributes
    ----------
    velocity : (num_v) bounds of ``|v|`` (m/s, rad/s): the platform's from the
        description, the joints' from the model file.
    joint_lower_rad, joint_upper_rad : (n) position limits of θ1..θn (rad; m for a
        prismatic joint; ∓inf for a continuous joint).
    joint_effort_Nm : (n) effort limits of the arm's joints (N·m; N for a prismatic
        joint), the model file's.
    platform_effort : (num_platform_v) stall efforts of the platform's drive (N, N·m),
        the description's.
    no_load_speed : (num_v) speeds (m/s, rad/s) at which each channel's available
        effort falls to 0: ``no_load_speed_ratio × velocity``.
    payload_rating_kg : rated payload of the camera body and the platform body (kg).
    acceleration : (num_v) bounds of the rate of change of the velocity references
        (m/s², rad/s²), the description's.
    """

    velocity: np.ndarray
    joint_lower_rad: np.ndarray
    joint_upper_rad: np.ndarray
    joint_effort_Nm: np.ndarray
    platform_effort: np.ndarray
    no_load_speed: np.ndarray
    payload_rating_kg: dict
    acceleration: np.ndarray
    joint_types: tuple[str, ...] = ()

    @property
    def joint_position_units(self) -> tuple[str, ...]:
        """Unit of each joint's position: ``"m"`` (prismatic) or ``"rad"``."""
        return tuple("m" if kind == "prismatic" else "rad" for kind in self.joint_types)

    @property
    def joint_effort_units(self) -> tuple[str, ...]:
        """Unit of each joint's effort: ``"N"`` (prismatic) or ``"N·m"``."""
        return tuple("N" if kind == "prismatic" else "N·m" for kind in self.joint_types)

    @property
    def effort(self) -> np.ndarray:
        """Stall efforts (num_v) in the order of v: the platform's (N, N·m), then τ1..τn (N·m)."""
        return np.concatenate([self.platform_effort, self.joint_effort_Nm])


def _arm_joints(plant: MultibodyPlant, instance, robot: Robot) -> list:
    return [plant.GetJointByName(name, instance) for name in robot.arm_joints]


@functools.cache
def robot_limits(robot: Robot) -> RobotLimits:
    """The limits of ``robot``, read once per robot."""
    description = robot.description
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant, robot)
    plant.Finalize()
    joints = _arm_joints(plant, instance, robot)
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    rate = np.array([j.velocity_upper_limits()[0] for j in joints])
    effort = np.array([a.effort_limit() for a in arm_actuators(plant, instance, robot)])
    where = f"{description.model} (robot {robot.name!r})"
    for label, values, unit in (("velocity", rate, "/s"), ("effort", effort, "")):
        bad = [
            f"{j.name()} {v!r} {joint_units(j)[0 if unit else 1]}{unit}"
            for j, v in zip(joints, values, strict=True)
            if not (np.isfinite(v) and v > 0)
        ]
        if bad:
            raise ValueError(
                f"{where}: the arm joints' {label} limits must be finite and > 0 "
                f"(<limit {label}=...>), got {', '.join(bad)}"
            )
    for joint, lo, hi in zip(joints, lower, upper, strict=True):
        continuous = joint.type_name() == "revolute" and lo == -np.inf and hi == np.inf
        if not continuous and not (np.isfinite(lo) and np.isfinite(hi) and lo < hi):
            raise ValueError(
                f"{where}: arm joint {joint.name()!r}: its position limits must be finite, "
                f"lower < upper ({joint_units(joint)[0]}; only a continuous joint has none), "
                f"got [{lo!r}, {hi!r}]"
            )
    velocity = np.concatenate([description.platform_velocity_limits, rate])
    for array in (velocity, lower, upper, effort):
        array.setflags(write=False)  # shared by every block: read-only
    return RobotLimits(
        velocity=velocity,
        joint_lower_rad=lower,
        joint_upper_rad=upper,
        joint_effort_Nm=effort,
        platform_effort=_read_only(description.platform_effort_limits),
        no_load_speed=_read_only(description.no_load_speed_ratio * velocity),
        payload_rating_kg=dict(description.payload_rating_kg),
        acceleration=_read_only(description.acceleration_limits),
        joint_types=tuple(j.type_name() for j in joints),
    )


def _read_only(values) -> np.ndarray:
    array = np.array(values, dtype=float)
    array.setflags(write=False)
    return array


def joint_rate_clamp(
    theta: np.ndarray,
    rate_ref: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    gain: float,
) -> np.ndarray:
    """Joint rate references (n, rad/s) that stop each joint at its position limits.

    ``clip(θ̇_ref, k·(θ_lower − θ), k·(θ_upper − θ))``: a joint at distance d
    (rad) from a limit moves towards it at most at k·d (k = ``gain``, 1/s), so
    a constant reference brings it to the limit exponentially, and a joint
    past a limit is sent back. Inside the limits, farther than ``|θ̇_ref|/k``
    from both, the reference passes unchanged.
    """
    theta = np.asarray(theta, dtype=float)
    return np.clip(rate_ref, gain * (lower - theta), gain * (upper - theta))


def check_payload(mass_kg: float, body: str, robot: Robot) -> float:
    """Return ``mass_kg`` if ``body`` may carry it; raise ``ValueError`` above its rating.

    Parameters
    ----------
    mass_kg : payload added to ``body`` (kg), ≥ 0.
    body : a key of the robot's ``payload_rating_kg`` (its camera body or its platform body).
    """
    ratings = robot_limits(robot).payload_rating_kg
    if body not in ratings:
        raise ValueError(f"payload body must be one of {sorted(ratings)}, got {body!r}")
    mass = float(mass_kg)
    if not np.isfinite(mass) or mass < 0:
        raise ValueError(f"payload on {body} must be a finite mass >= 0 (kg), got {mass_kg!r}")
    rating = ratings[body]
    if mass > rating:
        raise ValueError(
            f"payload of {mass:g} kg on {body} exceeds its rating of {rating:g} kg "
            f"({robot.path}: payload_rating_kg.{body})"
        )
    return mass


def static_joint_torques_Nm(
    theta: np.ndarray, robot: Robot, payload_kg: float = 0.0
) -> np.ndarray:
    """Joint efforts (n; N·m, N for a prismatic joint) that hold the arm still at ``theta``
    (n; rad, m) against gravity.

    ``payload_kg`` is a point mass at the origin of the robot's camera body. Computed
    with the model's MultibodyPlant (its masses, gravity along −z of W).
    """
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant, robot)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    q = np.zeros(plant.num_positions())
    joints = _arm_joints(plant, instance, robot)
    for joint, angle in zip(joints, theta, strict=True):
        q[joint.position_start()] = angle
    plant.SetPositions(context, q)
    gravity = plant.CalcGravityGeneralizedForces(context)
    holding = -np.array([gravity[j.velocity_start()] for j in joints])
    if payload_kg:
        frame = plant.GetFrameByName(robot.description.camera_body, instance)
        holding += payload_kg * _payload_lever(plant, frame, context, joints)
    return holding


def _payload_lever(plant, frame, context, joints: list) -> np.ndarray:
    """Holding effort per kg at ``frame``'s origin (n; N·m/kg, N/kg): ``−J_vᵀ·g``, J_v the
    translational Jacobian of the point w.r.t. the joint rates (any joint type)."""
    world = plant.world_frame()
    J = plant.CalcJacobianTranslationalVelocity(
        context, JacobianWrtVariable.kV, frame, np.zeros(3), world, world
    )
    weight = np.array([0.0, 0.0, -GRAVITY_M_S2])
    return np.array([-(J[:, j.velocity_start()] @ weight) for j in joints])


def arm_payload_capacity_kg(robot: Robot, margin: float = 2.0) -> tuple[float, str]:
    """Largest point mass (kg) at the camera body the arm holds at its worst pose, and the joint.

    Worst pose: stretched horizontally (θ = 0 for arms whose zero pose is stretched),
    where gravity's torque on the pitch joints is largest (a vertical prismatic joint
    carries the same load in every pose). Each joint's static effort (N·m, or N for a
    prismatic joint) must stay within ``effort / margin``. A continuous or prismatic joint
    whose zero is outside its limits is taken at the nearest limit. Returns
    ``(capacity, limiting joint name)``.
    """
    limits = robot_limits(robot)
    effort = limits.joint_effort_Nm
    theta = np.clip(np.zeros(robot.num_arm_joints), limits.joint_lower_rad, limits.joint_upper_rad)
    arm = static_joint_torques_Nm(theta, robot)
    per_kg = static_joint_torques_Nm(theta, robot, 1.0) - arm
    loaded = np.abs(per_kg) > 1e-9
    capacity = np.full(robot.num_arm_joints, np.inf)
    capacity[loaded] = (effort[loaded] / margin - np.abs(arm[loaded])) / np.abs(per_kg[loaded])
    k = int(np.argmin(capacity))
    return float(capacity[k]), robot.arm_joints[k]
