"""The target placement from ξ(0): its closed form against a least-squares solve."""

import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.robot.description import available_robots, load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.scenarios.placement import features_of_target, solve_target_placement
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.target_motion import TargetParams

F_PX = 550.0


def random_pose_and_target(kin, rng):
    """A random q of the robot and a target its camera sees (x, y, mast height)."""
    robot = kin.robot
    while True:
        q = robot.home_q()
        q[:3] += rng.uniform([-2, -2, -np.pi], [2, 2, np.pi])
        q[3:] += rng.uniform(-0.3, 0.3, robot.num_arm_joints)
        X_WC = kin.X_WC(q)
        u1, v1 = rng.uniform([-250, -180], [250, 180])
        depth = rng.uniform(1.0, 5.0)
        p_W1 = X_WC.multiply(depth * np.array([u1 / F_PX, v1 / F_PX, 1.0]))
        mast = p_W1[2] - MARKER_SEPARATION_M
        if (
            0.1 < mast < 2.5
            and np.isfinite(features_of_target(kin, q, p_W1[:2], mast, F_PX)).all()
        ):
            return q, p_W1[:2], mast


def least_squares_placement(kin, q, xi, x0):
    """The placement by scipy's bounded least squares (the closed form's reference)."""
    from scipy.optimize import least_squares

    def residual(x):
        found = features_of_target(kin, q, x[:2], x[2], F_PX)
        return np.where(np.isfinite(found), found - xi, 1e3)

    bounds = ([-50, -50, 0.05], [50, 50, 3.0])
    return least_squares(residual, x0, bounds=bounds, x_scale=0.1, xtol=1e-12, ftol=1e-12).x


@pytest.mark.parametrize("robot", available_robots())
def test_the_closed_form_placement_is_the_least_squares_one(robot):
    kin = RobotKinematics(load_robot(robot))
    rng = np.random.default_rng(10)
    for _ in range(8):
        q, xy, mast = random_pose_and_target(kin, rng)
        xi = features_of_target(kin, q, xy, mast, F_PX)
        guess = TargetParams(initial_pose=[0.0, 0.0, 0.7], mast_height_m=0.8)
        placed = solve_target_placement(q, xi, guess, F_PX, kinematics=kin)
        found = np.r_[placed.initial_pose[:2], placed.mast_height_m]
        np.testing.assert_allclose(found, np.r_[xy, mast], atol=1e-9)
        assert placed.initial_pose[2] == 0.7  # the heading is kept
        reproduced = features_of_target(kin, q, found[:2], found[2], F_PX)
        np.testing.assert_allclose(reproduced, xi, atol=1e-6)
        start = np.r_[xy, mast] + rng.uniform(-0.3, 0.3, 3)
        start[2] = max(start[2], 0.05)
        np.testing.assert_allclose(found, least_squares_placement(kin, q, xi, start), atol=1e-6)


@pytest.mark.parametrize("robot", available_robots())
@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_the_experiments_placement_is_the_least_squares_one(name, robot):
    s = load_scenario(name, robot=robot)
    kin = RobotKinematics(load_robot(robot))
    q0 = np.array(s.q0) if len(s.q0) else kin.robot.home_q()
    placed = solve_target_placement(q0, s.xi0_px, s.target, F_PX, kinematics=kin)
    found = np.r_[placed.initial_pose[:2], placed.mast_height_m]
    start = np.r_[s.target.initial_pose[:2], s.target.mast_height_m]
    np.testing.assert_allclose(found, least_squares_placement(kin, q0, s.xi0_px, start), atol=1e-6)
    reproduced = features_of_target(kin, q0, found[:2], found[2], F_PX)
    np.testing.assert_allclose(reproduced, s.xi0_px, atol=1e-6)


@pytest.mark.parametrize(
    ("xi0", "reason"),
    [
        ([0, 50, -50], "marker 1 behind the camera"),  # marker 1 below marker 2 in the image
        ([0, 10, 10], "v1 = v2"),
        ([0, 200, 230], "below the floor"),
        ([0, -240, -225], "outside \\[0.05, 3\\] m"),
    ],
)
def test_an_image_no_placement_gives_is_reported_with_its_reason(xi0, reason):
    s = load_scenario("experiment1")
    kin = RobotKinematics(PIONEER)
    with pytest.raises(ValueError, match=f"^xi0_px \\[.*{reason}") as err:
        solve_target_placement(s.q0, xi0, s.target, F_PX, kinematics=kin)
    assert "give a q0 whose camera can see such an image" in str(err.value)


def test_a_target_beyond_the_placement_range_is_reported():
    s = load_scenario("experiment1")
    kin = RobotKinematics(PIONEER)
    xi0 = features_of_target(kin, np.array(s.q0), np.array([60.0, 0.0]), 0.8, F_PX)
    with pytest.raises(ValueError, match=r"^xi0_px \[.*x, y = 60, [-0-9.e]+ m, beyond ±50 m"):
        solve_target_placement(s.q0, xi0, s.target, F_PX, kinematics=kin)
