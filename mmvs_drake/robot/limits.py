"""The robot's limits, given once: its description (``models/mobile_manipulator.yaml``)
and its model file (the arm's joint limits in ``mobile_manipulator.sdf``).

Every block that bounds a command or a state reads :func:`robot_limits`; no other
module holds a limit of the robot. :func:`joint_rate_clamp` is the law both
plants' joint servos use to stop at the position limits; :func:`check_payload`
refuses a payload above a body's rating.

Payload rating (camera link)
----------------------------
:func:`arm_payload_capacity_kg` computes the largest point mass at the camera
link's origin that the arm holds at its worst pose (stretched horizontally,
θ2 = θ3 = 0, where gravity's torque on both pitch joints is largest) with each
joint's static torque at most ``effort / margin``. With the SDF's masses and
efforts [6, 6, 3] N·m and margin 2: θ2 carries 1.00 N·m of arm and
0.38 m × g per kg of payload → 0.536 kg; θ3 0.265 N·m and 0.18 m × g → 0.70 kg.
The description rates the camera link at 0.5 kg (θ2 limits).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import functools
from dataclasses import dataclass, field

import numpy as np
from pydrake.common.yaml import yaml_load_typed
from pydrake.multibody.plant import MultibodyPlant

from mmvs_drake.robot.dimensions import NUM_ARM_JOINTS, NUM_V
from mmvs_drake.robot.models import MODELS_DIR, ROBOT_JOINTS, add_mobile_manipulator

#: The robot's description file, in the models package.
ROBOT_DESCRIPTION = "mobile_manipulator.yaml"

#: Bodies that may carry a payload, as keys of ``payload_rating_kg``.
PAYLOAD_BODIES = ("camera_link", "platform")

#: Standard gravity, m/s² (Drake's default).
GRAVITY_M_S2 = 9.81


@dataclass
class RobotDescription:
    """What the model file does not hold (``models/mobile_manipulator.yaml``).

    Attributes
    ----------
    model : ``package://`` URL of the model file.
    platform_velocity_limits : ``[|u| (m/s), |ω| (rad/s)]`` of the platform.
    platform_effort_limits : ``[F_u (N), τ_ω (N·m)]``, the platform drive's stall efforts.
    no_load_speed_ratio : no-load speed of each drive channel / its velocity limit.
    payload_rating_kg : rated payload (kg) of each body of :data:`PAYLOAD_BODIES`.
    acceleration_limits : ``[|u̇| (m/s²), |ω̇|, |θ̈1..3| (rad/s²)]`` of the velocity
        references the robot accepts.
    """

    model: str = ""
    platform_velocity_limits: list[float] = field(default_factory=lambda: [0.0, 0.0])
    platform_effort_limits: list[float] = field(default_factory=lambda: [0.0, 0.0])
    no_load_speed_ratio: float = 0.0
    payload_rating_kg: dict[str, float] = field(default_factory=dict)
    acceleration_limits: list[float] = field(default_factory=list)

    def validate(self, prefix: str = "robot_description") -> None:
        """Raise ``ValueError`` naming the field."""
        for name in ("platform_velocity_limits", "platform_effort_limits"):
            values = np.asarray(getattr(self, name), dtype=float)
            if values.shape != (2,) or not np.all(values > 0):
                raise ValueError(f"{prefix}.{name} must be 2 values > 0, got {list(values)}")
        accel = np.asarray(self.acceleration_limits, dtype=float)
        if accel.shape != (NUM_V,) or not np.all(accel > 0):
            raise ValueError(
                f"{prefix}.acceleration_limits must be {NUM_V} values > 0, got {list(accel)}"
            )
        if not 1.0 <= self.no_load_speed_ratio <= 1.05:
            raise ValueError(
                f"{prefix}.no_load_speed_ratio must be in [1, 1.05], "
                f"got {self.no_load_speed_ratio!r}"
            )
        if sorted(self.payload_rating_kg) != sorted(PAYLOAD_BODIES) or not all(
            m >= 0 for m in self.payload_rating_kg.values()
        ):
            raise ValueError(
                f"{prefix}.payload_rating_kg must give a mass >= 0 for each of "
                f"{list(PAYLOAD_BODIES)}, got {self.payload_rating_kg!r}"
            )


@dataclass(frozen=True)
class RobotLimits:
    """The robot's limits.

    Attributes
    ----------
    velocity : (5) bounds of ``|v| = |[u, ω, θ̇1, θ̇2, θ̇3]|`` (m/s, rad/s): the
        platform's from the description, the joints' from the model file.
    joint_lower_rad, joint_upper_rad : (3) position limits of θ1..θ3 (rad).
    joint_effort_Nm : (3) effort limits of the arm's joints (N·m), the model file's.
    platform_effort : (2) ``[F_u (N), τ_ω (N·m)]`` stall efforts, the description's.
    no_load_speed : (5) speeds (m/s, rad/s) at which each channel's available
        effort falls to 0: ``no_load_speed_ratio × velocity``.
    payload_rating_kg : rated payload of each body of :data:`PAYLOAD_BODIES` (kg).
    acceleration : (5) bounds of the rate of change of the velocity references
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

    @property
    def effort(self) -> np.ndarray:
        """Stall efforts (5) in the order of v: ``[F_u (N), τ_ω, τ1, τ2, τ3 (N·m)]``."""
        return np.concatenate([self.platform_effort, self.joint_effort_Nm])


def load_robot_description() -> RobotDescription:
    """The robot's description, read with ``yaml_load_typed`` and validated."""
    path = MODELS_DIR / ROBOT_DESCRIPTION
    if not path.is_file():
        raise FileNotFoundError(f"robot description not found: {path}")
    description = yaml_load_typed(schema=RobotDescription, filename=str(path))
    description.validate(str(path))
    return description


@functools.cache
def robot_limits() -> RobotLimits:
    """The limits of the robot (cached: the files are read once)."""
    description = load_robot_description()
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant)
    plant.Finalize()
    joints = [plant.GetJointByName(name, instance) for name in ROBOT_JOINTS]
    lower = np.array([j.position_lower_limits()[0] for j in joints])
    upper = np.array([j.position_upper_limits()[0] for j in joints])
    rate = np.array([j.velocity_upper_limits()[0] for j in joints])
    effort = np.array(
        [plant.GetJointActuatorByName(name, instance).effort_limit() for name in ROBOT_JOINTS]
    )
    velocity = np.concatenate([description.platform_velocity_limits, rate])
    if velocity.shape != (NUM_V,) or lower.shape != (NUM_ARM_JOINTS,):
        raise ValueError(f"the robot model must have {NUM_ARM_JOINTS} arm joints")
    if not np.all(np.isfinite(effort) & (effort > 0)):
        raise ValueError(f"the robot model's joint efforts must be finite and > 0, got {effort}")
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
    """Joint rate references (3, rad/s) that stop each joint at its position limits.

    ``clip(θ̇_ref, k·(θ_lower − θ), k·(θ_upper − θ))``: a joint at distance d
    (rad) from a limit moves towards it at most at k·d (k = ``gain``, 1/s), so
    a constant reference brings it to the limit exponentially, and a joint
    past a limit is sent back. Inside the limits, farther than ``|θ̇_ref|/k``
    from both, the reference passes unchanged.
    """
    theta = np.asarray(theta, dtype=float)
    return np.clip(rate_ref, gain * (lower - theta), gain * (upper - theta))


def check_payload(mass_kg: float, body: str) -> float:
    """Return ``mass_kg`` if ``body`` may carry it; raise ``ValueError`` above its rating.

    Parameters
    ----------
    mass_kg : payload added to ``body`` (kg), ≥ 0.
    body : one of :data:`PAYLOAD_BODIES` (``"camera_link"``, ``"platform"``).
    """
    if body not in PAYLOAD_BODIES:
        raise ValueError(f"payload body must be one of {list(PAYLOAD_BODIES)}, got {body!r}")
    mass = float(mass_kg)
    if not np.isfinite(mass) or mass < 0:
        raise ValueError(f"payload on {body} must be a finite mass >= 0 (kg), got {mass_kg!r}")
    rating = robot_limits().payload_rating_kg[body]
    if mass > rating:
        raise ValueError(
            f"payload of {mass:g} kg on {body} exceeds its rating of {rating:g} kg "
            f"(models/{ROBOT_DESCRIPTION}: payload_rating_kg.{body})"
        )
    return mass


def static_joint_torques_Nm(theta: np.ndarray, payload_kg: float = 0.0) -> np.ndarray:
    """Joint torques (3, N·m) that hold the arm still at ``theta`` (3, rad) against gravity.

    ``payload_kg`` is a point mass at the camera link's origin. Computed with the
    model's MultibodyPlant (its masses, gravity along −z of W).
    """
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant)
    plant.Finalize()
    context = plant.CreateDefaultContext()
    q = np.zeros(plant.num_positions())
    joints = [plant.GetJointByName(name, instance) for name in ROBOT_JOINTS]
    for joint, angle in zip(joints, theta, strict=True):
        q[joint.position_start()] = angle
    plant.SetPositions(context, q)
    gravity = plant.CalcGravityGeneralizedForces(context)
    holding = -np.array([gravity[j.velocity_start()] for j in joints])
    if payload_kg:
        holding += payload_kg * _payload_lever(plant, context, joints)
    return holding


def _payload_lever(plant: MultibodyPlant, context, joints: list) -> np.ndarray:
    """Holding torque per kg at the camera link's origin (3, N·m/kg): ``−a·(r × m g)``."""
    p_payload = plant.GetFrameByName("camera_link").CalcPoseInWorld(context).translation()
    weight = np.array([0.0, 0.0, -GRAVITY_M_S2])
    out = np.empty(len(joints))
    for k, joint in enumerate(joints):
        X_WJ = joint.frame_on_child().CalcPoseInWorld(context)
        axis_W = X_WJ.rotation() @ joint.revolute_axis()
        out[k] = -axis_W @ np.cross(p_payload - X_WJ.translation(), weight)
    return out


def arm_payload_capacity_kg(margin: float = 2.0) -> tuple[float, str]:
    """Largest point mass (kg) at the camera link the arm holds at its worst pose, and the joint.

    Worst pose: stretched horizontally (θ = 0). Each joint's static torque must
    stay within ``effort / margin``. Returns ``(capacity, limiting joint name)``.
    """
    effort = robot_limits().joint_effort_Nm
    theta = np.zeros(NUM_ARM_JOINTS)
    arm = static_joint_torques_Nm(theta)
    per_kg = static_joint_torques_Nm(theta, 1.0) - arm
    loaded = np.abs(per_kg) > 1e-9
    capacity = np.full(NUM_ARM_JOINTS, np.inf)
    capacity[loaded] = (effort[loaded] / margin - np.abs(arm[loaded])) / np.abs(per_kg[loaded])
    k = int(np.argmin(capacity))
    return float(capacity[k]), ROBOT_JOINTS[k]
