"""The paper's robot and its complete block parameters, for the blocks' unit tests.

Every block takes its robot explicitly and parameters complete for it; these are the
values a scenario loaded on the paper's robot gives (its description's layer), so a test
changes only what it is about: ``kinematic_params(K=[0.2] * 3)``.
"""

from __future__ import annotations

import copy
import dataclasses
import functools

from mmvs_drake.control.adaptive_compensator import AdaptiveParams
from mmvs_drake.control.kinematic_controller import KinematicControllerParams
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.plants import robot_plant_params
from mmvs_drake.scenarios.scenario import load_scenario

#: The paper's robot (Pioneer 3AT-class platform, 3-DOF Cyton-class arm).
PIONEER = load_robot("pioneer_cyton")


@functools.cache
def _config(robot_name: str):
    """The paper's controller's config of a scenario with only the robot's layer."""
    return load_scenario([], robot=robot_name).controller.config


def kinematic_params(robot=PIONEER, **changes) -> KinematicControllerParams:
    """The kinematic controller's parameters of a scenario on ``robot``, with ``changes``."""
    return dataclasses.replace(copy.deepcopy(_config(robot.name).kinematic), **changes)


def adaptive_params(robot=PIONEER, **changes) -> AdaptiveParams:
    """The compensator's parameters of a scenario on ``robot`` with χ̂(0) its reference χ,
    with ``changes``."""
    params = dataclasses.replace(
        copy.deepcopy(_config(robot.name).adaptive),
        chi_hat0=[float(x) for x in robot.reference_chi()],
    )
    return dataclasses.replace(params, **changes)


def multibody_params(robot=PIONEER, **changes):
    """The robot's multibody plant parameters, with ``changes``."""
    return dataclasses.replace(robot_plant_params(robot, "multibody"), **changes)


def reduced_params(robot=PIONEER, **changes):
    """The robot's reduced plant parameters, with ``changes``."""
    return dataclasses.replace(robot_plant_params(robot, "reduced"), **changes)
