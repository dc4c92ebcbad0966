"""Physical ranges of a scenario's values: beyond them a value is surely a mistake.

Each field's own ``validate`` refuses what has no meaning (a negative noise, a rate of 0);
:func:`plausibility_problems` finds what has a meaning no experiment could want (a pixel
noise larger than the image, a target a hundred times faster than the robot, a laser whose
noise exceeds its range), and ``Scenario.validate`` refuses the first. The bounds are
loose on purpose (docs/architecture.md#physical-ranges): a value inside them may still
be a poor choice, one outside them is a typo or a unit slip.
"""

from __future__ import annotations

import numpy as np

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.odometry import OdometryParams
from mmvs_drake.robot.range_sensor import RangeSensorParams
from mmvs_drake.scenarios.target_motion import TargetParams
from mmvs_drake.vision.camera import CameraParams

#: How many times the robot's own limit a target's speed or a sensor's error may reach.
SPEED_FACTOR = 100.0


def plausibility_problems(
    robot: Robot,
    camera: CameraParams,
    xi_d_px: list[float],
    duration_s: float,
    target: TargetParams,
    sensor: RangeSensorParams,
    odometry: OdometryParams,
) -> list[str]:
    """Every value of a scenario beyond its physical range, as ``field = value is beyond
    bound: why`` lines (empty if none); the fields are named by their scenario paths."""
    limits = robot_limits(robot)
    problems = []

    def beyond(field: str, value: float, bound: float, why: str) -> None:
        if abs(value) > bound:
            problems.append(f"{field} = {value:g} is beyond {bound:g}: {why}")

    half = 0.5 * min(camera.width_px, camera.height_px)
    beyond("camera.noise_std_px", camera.noise_std_px, half,
           f"noise larger than half the {camera.width_px}×{camera.height_px} image "
           "would put the markers anywhere in it")  # fmt: skip
    for i, value in enumerate(xi_d_px):
        size = camera.width_px if i == 0 else camera.height_px
        beyond(f"xi_d_px[{i}]", value, 0.5 * size,
               "the desired features must lie in the image (px from its centre)")  # fmt: skip
    latency_s = camera.latency_frames / camera.rate_hz
    if latency_s >= duration_s:
        problems.append(
            f"camera.latency_frames = {camera.latency_frames} is {latency_s:g} s at "
            f"{camera.rate_hz:g} fps: no frame would reach the controller in the "
            f"{duration_s:g} s run"
        )
    u_max, w_max = limits.velocity[0], limits.velocity[robot.num_platform_v - 1]
    a_max = limits.acceleration[0]
    beyond("target.speed_mps", target.speed_mps, SPEED_FACTOR * u_max,
           f"{SPEED_FACTOR:g}× the robot's speed limit of {u_max:g} m/s")  # fmt: skip
    beyond("target.accel_mps2", target.accel_mps2, SPEED_FACTOR * a_max,
           f"{SPEED_FACTOR:g}× the robot's acceleration limit of {a_max:g} m/s²")  # fmt: skip
    beyond("target.turn_rate_radps", target.turn_rate_radps, SPEED_FACTOR * w_max,
           f"{SPEED_FACTOR:g}× the robot's turn-rate limit of {w_max:g} rad/s")  # fmt: skip
    beyond("range_sensor.range_noise_std_m", sensor.range_noise_std_m, sensor.max_range_m,
           f"noise larger than the laser's range of {sensor.max_range_m:g} m")  # fmt: skip
    for name in ("v_bias", "v_noise_std"):
        for i, value in enumerate(getattr(odometry, name)):
            beyond(f"robot_faults.odometry.{name}[{i}]", value,
                   SPEED_FACTOR * limits.velocity[i],
                   f"{SPEED_FACTOR:g}× {robot.velocity_names[i]}'s limit of "
                   f"{limits.velocity[i]:g}")  # fmt: skip
    for name in ("q_bias", "q_noise_std"):
        values = getattr(odometry, name)
        if len(values) > 2:
            beyond(f"robot_faults.odometry.{name}[2]", values[2], np.pi,
                   "a heading error beyond π rad is the same as a smaller one")  # fmt: skip
    return problems
