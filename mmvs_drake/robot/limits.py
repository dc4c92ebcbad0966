"""The robot's limits, given once: its description (``models/mobile_manipulator.yaml``)
and its model file (the arm's joint limits in ``mobile_manipulator.sdf``).

Every block that bounds a command or a state reads :func:`robot_limits`; no other
module holds a limit of the robot.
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


@dataclass
class RobotDescription:
    """What the model file does not hold (``models/mobile_manipulator.yaml``).

    Attributes
    ----------
    model : ``package://`` URL of the model file.
    platform_velocity_limits : ``[|u| (m/s), |ω| (rad/s)]`` of the platform.
    """

    model: str = ""
    platform_velocity_limits: list[float] = field(default_factory=lambda: [0.0, 0.0])


@dataclass(frozen=True)
class RobotLimits:
    """The robot's limits.

    Attributes
    ----------
    velocity : (5) bounds of ``|v| = |[u, ω, θ̇1, θ̇2, θ̇3]|`` (m/s, rad/s): the
        platform's from the description, the joints' from the model file.
    joint_lower_rad, joint_upper_rad : (3) position limits of θ1..θ3 (rad).
    joint_effort_Nm : (3) effort limits of the arm's joints (N·m), the model file's.
    """

    velocity: np.ndarray
    joint_lower_rad: np.ndarray
    joint_upper_rad: np.ndarray
    joint_effort_Nm: np.ndarray


def load_robot_description() -> RobotDescription:
    """The robot's description, read with ``yaml_load_typed``."""
    path = MODELS_DIR / ROBOT_DESCRIPTION
    if not path.is_file():
        raise FileNotFoundError(f"robot description not found: {path}")
    description = yaml_load_typed(schema=RobotDescription, filename=str(path))
    limits = np.asarray(description.platform_velocity_limits, dtype=float)
    if limits.shape != (2,) or not np.all(limits > 0):
        raise ValueError(
            f"{path}: platform_velocity_limits must be 2 values > 0, got {list(limits)}"
        )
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
    effort = np.array([plant.get_joint_actuator(i).effort_limit() for i in _actuators(plant)])
    velocity = np.concatenate([description.platform_velocity_limits, rate])
    if velocity.shape != (NUM_V,) or lower.shape != (NUM_ARM_JOINTS,):
        raise ValueError(f"the robot model must have {NUM_ARM_JOINTS} arm joints")
    return RobotLimits(velocity, lower, upper, effort)


def _actuators(plant: MultibodyPlant) -> list:
    return list(plant.GetJointActuatorIndices())
