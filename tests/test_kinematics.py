"""RobotKinematics: camera Jacobian J_g against finite differences, manipulability, θd."""

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.math import RotationMatrix

from mmvs_drake.robot.description import DEFAULT_ROBOT, load_robot
from mmvs_drake.robot.kinematics import RobotKinematics, q_dot


@pytest.fixture(scope="module")
def kin() -> RobotKinematics:
    return RobotKinematics(PIONEER)


def _flow(q: np.ndarray, k: int, s: float) -> np.ndarray:
    """Exact configuration after moving for time s with v = e_k (one channel of v)."""
    q = q.copy()
    if k == 0:  # forward speed: a straight line along the heading
        q[0] += s * np.cos(q[2])
        q[1] += s * np.sin(q[2])
    elif k == 1:  # yaw rate: rotation in place
        q[2] += s
    else:  # a joint rate
        q[k + 1] += s
    return q


def _angular_velocity_fd(R_plus: RotationMatrix, R_minus: RotationMatrix, h: float) -> np.ndarray:
    """w_W from central differences of rotations: exp([w]× 2h) = R+ R-ᵀ."""
    R = (R_plus @ R_minus.inverse()).matrix()
    angle = np.arccos(np.clip((np.trace(R) - 1.0) / 2.0, -1.0, 1.0))
    axis_times_sin = 0.5 * np.array([R[2, 1] - R[1, 2], R[0, 2] - R[2, 0], R[1, 0] - R[0, 1]])
    scale = 1.0 if angle < 1e-12 else angle / np.sin(angle)
    return axis_times_sin * scale / (2.0 * h)


def _random_q(rng: np.random.Generator) -> np.ndarray:
    return np.concatenate(
        [
            rng.uniform(-3, 3, 2),
            rng.uniform(-np.pi, np.pi, 1),
            rng.uniform([-2.0, -1.2, -2.0], [2.0, 1.5, 2.0]),
        ]
    )


def test_camera_jacobian_matches_finite_differences(kin):
    rng = np.random.default_rng(7)
    h = 1e-5
    for _ in range(20):
        q = _random_q(rng)
        J_g = kin.camera_jacobian(q)
        assert J_g.shape == (6, 5)
        for k in range(5):
            X_plus = kin.X_WC(_flow(q, k, h))
            X_minus = kin.X_WC(_flow(q, k, -h))
            v_fd = (X_plus.translation() - X_minus.translation()) / (2 * h)
            w_fd = _angular_velocity_fd(X_plus.rotation(), X_minus.rotation(), h)
            column_fd = np.concatenate([v_fd, w_fd])  # [linear; angular]
            err = np.linalg.norm(J_g[:, k] - column_fd)
            assert err <= 1e-5 * max(np.linalg.norm(column_fd), 1e-3), (k, err)


def test_camera_kinematics_equals_the_separate_methods(kin):
    """The fast path's pose, J_g and arm manipulability equal X_WC, camera_jacobian and
    arm_manipulability (sqrt(det(J Jᵀ)) of the arm at ψ = 0) at random configurations."""
    rng = np.random.default_rng(11)
    for _ in range(50):
        q = _random_q(rng)
        fast = kin.camera_kinematics(q)
        X_WC = kin.X_WC(q)
        np.testing.assert_allclose(fast.R_WC, X_WC.rotation().matrix(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(fast.p_WC, X_WC.translation(), rtol=0, atol=1e-14)
        np.testing.assert_allclose(fast.J_g, kin.camera_jacobian(q), rtol=0, atol=1e-14)
        w = kin.arm_manipulability(q[3:])
        assert fast.arm_manipulability == pytest.approx(w, rel=1e-12, abs=1e-15)


def test_the_platform_map_is_the_unicycle():
    q = np.array([0.3, -0.2, 0.7, 0.1, 0.2, 0.3])
    v = np.array([0.4, -0.5, 0.1, 0.2, 0.3])
    np.testing.assert_allclose(
        q_dot(q, v, PIONEER),
        [0.4 * np.cos(0.7), 0.4 * np.sin(0.7), -0.5, 0.1, 0.2, 0.3],
        rtol=1e-14,
    )
    assert np.linalg.matrix_rank(PIONEER.platform_map(q)) == 5


def test_camera_frame_follows_drake_convention_at_home(kin):
    # At q = 0 the arm is stretched forward and the camera looks along +x of W.
    X_WC = kin.X_WC(np.zeros(6))
    R = X_WC.rotation().matrix()
    np.testing.assert_allclose(R[:, 2], [1, 0, 0], atol=1e-12)  # optical axis forward
    np.testing.assert_allclose(R[:, 0], [0, -1, 0], atol=1e-12)  # +x right
    np.testing.assert_allclose(R[:, 1], [0, 0, -1], atol=1e-12)  # +y down
    # Arm base 0.12 m ahead of P, shoulder at 0.557 m (riser), 0.20 + 0.18 + 0.02 m of links.
    np.testing.assert_allclose(X_WC.translation(), [0.52, 0.0, 0.557], atol=1e-12)


def test_arm_manipulability_closed_form(kin):
    # Two equal 0.20 m links, both pitch angles elevations: the camera's position
    # Jacobian has |det| = l2 l3 |sin θ3| r with r the horizontal reach from the yaw axis.
    rng = np.random.default_rng(3)
    for _ in range(10):
        theta = rng.uniform([-2, -1.0, -2.0], [2, 1.5, 2.0])
        r = 0.20 * np.cos(theta[1]) + 0.20 * np.cos(theta[1] + theta[2])
        expected = 0.20 * 0.20 * abs(np.sin(theta[2])) * abs(r)
        assert kin.arm_manipulability(theta) == pytest.approx(expected, rel=1e-9, abs=1e-12)


def test_optimal_arm_angles_maximize_manipulability(kin):
    theta_d = kin.optimal_arm_angles()
    w_d = kin.arm_manipulability(theta_d)
    # Equal links: stationarity gives θ2 = −θ3/2 and cos θ3 cos(θ3/2) =
    # ½ sin θ3 sin(θ3/2), whose root is θ3 = −1.2310 rad; the paper's Cyton gives −1.2346.
    assert theta_d[0] == 0.0
    assert theta_d[2] == pytest.approx(-1.23096, abs=2e-3)
    assert theta_d[1] == pytest.approx(-theta_d[2] / 2, abs=2e-3)
    rng = np.random.default_rng(11)
    for _ in range(200):
        theta = theta_d + rng.normal(0, 0.1, 3)
        assert kin.arm_manipulability(theta) <= w_d + 1e-12
    # The paper's θd is near-optimal for our arm too.
    assert kin.arm_manipulability([0, 0.6065, -1.2346]) == pytest.approx(w_d, rel=1e-3)


def test_sizes_match_the_robot_model(kin):
    """The default robot's sizes are those of its model and of J_g: 6 positions, 5
    velocities (a unicycle platform and 3 joints)."""
    robot = load_robot(DEFAULT_ROBOT)
    assert robot is PIONEER
    assert robot.arm_joints == ("theta1", "theta2", "theta3")
    assert (robot.num_q, robot.num_v, robot.num_arm_joints) == (6, 5, 3)
    q = np.zeros(robot.num_q)
    assert robot.platform_map(q).shape == (6, 5)
    assert kin.camera_jacobian(q).shape == (6, 5)
