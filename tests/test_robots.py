"""Every shipped robot through the blocks: descriptions, J_g against finite differences,
the fast path against the reference, θd, and the sizes of the controller's blocks."""

import re

import numpy as np
import pytest
from paper_robot import adaptive_params, kinematic_params
from pydrake.math import RotationMatrix
from pydrake.systems.analysis import Simulator

from mmvs_drake.control.adaptive_compensator import AdaptiveCompensator
from mmvs_drake.control.kinematic_controller import KinematicController
from mmvs_drake.robot.description import available_robots, load_robot, robot_path
from mmvs_drake.robot.kinematics import RobotKinematics, looks_at_workspace
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario

ROBOTS = available_robots()


def test_the_robots_are_shipped():
    assert {"pioneer_cyton", "husky_ur5e"} <= set(ROBOTS)


@pytest.fixture(scope="module", params=ROBOTS)
def kin(request) -> RobotKinematics:
    return RobotKinematics(load_robot(request.param))


def _random_q(kin: RobotKinematics, rng: np.random.Generator) -> np.ndarray:
    lo = np.maximum(kin.joint_lower_limits, -np.pi)
    hi = np.minimum(kin.joint_upper_limits, np.pi)
    return np.concatenate(
        [rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 1), rng.uniform(lo, hi)]
    )


def _pose_rate(kin: RobotKinematics, q: np.ndarray, v: np.ndarray, h: float) -> np.ndarray:
    """[ṗ_WC; ω_WC] by central differences of X_WC along q̇ = N(q) v (independent of J_g)."""
    q_dot = kin.robot.platform_map(q) @ v
    Xp, Xm = kin.X_WC(q + h * q_dot), kin.X_WC(q - h * q_dot)
    p_dot = (Xp.translation() - Xm.translation()) / (2 * h)
    R_delta = Xp.rotation().multiply(Xm.rotation().inverse()).matrix()
    angle_axis = RotationMatrix(R_delta).ToAngleAxis()
    omega = angle_axis.axis() * angle_axis.angle() / (2 * h)
    return np.concatenate([p_dot, omega])


def test_camera_jacobian_matches_finite_differences(kin):
    """J_g (6×num_v, [linear; angular] in W) against central differences of the camera
    pose at 20 random configurations: relative error ≤ 1e-5 (the issue's bound)."""
    rng = np.random.default_rng(11)
    robot = kin.robot
    for _ in range(20):
        q = _random_q(kin, rng)
        J = kin.camera_jacobian(q)
        assert J.shape == (6, robot.num_v)
        for k in range(robot.num_v):
            e = np.zeros(robot.num_v)
            e[k] = 1.0
            fd = _pose_rate(kin, q, e, 1e-6)
            err = np.linalg.norm(J[:, k] - fd) / max(np.linalg.norm(fd), 1e-3)
            assert err <= 1e-5, (robot.name, k, err)


def test_the_fast_path_equals_the_reference(kin):
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = _random_q(kin, rng)
        fast = kin.camera_kinematics(q)
        np.testing.assert_allclose(fast.J_g, kin.camera_jacobian(q), atol=1e-13)
        np.testing.assert_allclose(fast.p_WC, kin.X_WC(q).translation(), atol=1e-14)
        assert fast.arm_manipulability == pytest.approx(kin.arm_manipulability(q[3:]), rel=1e-9)


def test_theta_d_maximizes_the_manipulability(kin):
    """θd is a local maximum of the velocity-scaled w within the joint limits among the
    postures whose camera looks at the workspace (seeded perturbations)."""
    theta_d = kin.optimal_arm_angles()
    w_d = kin.arm_manipulability(theta_d)
    w_s = kin.scaled_arm_manipulability(theta_d)
    assert np.all(theta_d >= kin.joint_lower_limits) and np.all(theta_d <= kin.joint_upper_limits)
    assert w_d >= kin.arm_manipulability(kin.robot.home_q()[3:]) - 1e-12
    rng = np.random.default_rng(5)
    for _ in range(50):
        theta = theta_d + np.concatenate(
            [[0.0], rng.normal(0, 0.05, kin.robot.num_arm_joints - 1)]
        )
        theta = np.clip(theta, kin.joint_lower_limits, kin.joint_upper_limits)
        R_WC = kin.X_WC(np.concatenate([[0.0, 0.0, 0.0], theta])).rotation().matrix()
        if not looks_at_workspace(R_WC):
            continue  # the search keeps the camera on the workspace
        assert kin.scaled_arm_manipulability(theta) <= w_s * (1 + 1e-6)


def test_the_platform_map_and_its_inverse(kin):
    robot, rng = kin.robot, np.random.default_rng(2)
    for _ in range(5):
        q, v = _random_q(kin, rng), rng.normal(size=robot.num_v)
        v_plant = robot.platform_map(q) @ v
        np.testing.assert_allclose(robot.platform_velocity(q, v_plant), v, atol=1e-14)


def test_the_blocks_are_sized_by_the_robot(kin):
    """The kinematic controller and the compensator, with the robot's parameters (its
    scenario layer's), take their sizes and limits from the robot: ports, state and
    outputs, and a first update."""
    robot = kin.robot
    controller = KinematicController(kinematic_params(robot), kin)
    assert controller.GetInputPort("q").size() == robot.num_q
    for name in ("v_c", "v_c_primary", "v_c_secondary"):
        assert controller.GetOutputPort(name).size() == robot.num_v
    compensator = AdaptiveCompensator(adaptive_params(robot), robot=robot)
    for name in ("v_c", "v"):
        assert compensator.GetInputPort(name).size() == robot.num_v
    assert compensator.GetOutputPort("v_ref").size() == robot.num_v
    np.testing.assert_array_equal(compensator.velocity_limits, robot_limits(robot).velocity)
    simulator = Simulator(compensator)
    context = simulator.get_mutable_context()
    v_c = 0.5 * robot_limits(robot).velocity
    compensator.GetInputPort("v_c").FixValue(context, v_c)
    compensator.GetInputPort("v").FixValue(context, np.zeros(robot.num_v))
    simulator.AdvanceTo(0.5 / compensator.params.rate_hz)  # the sample at t = 0
    v_ref = compensator.GetOutputPort("v_ref").Eval(context)
    assert v_ref.shape == (robot.num_v,)
    assert np.all(np.abs(v_ref) <= robot_limits(robot).velocity + 1e-12)
    p = robot.num_platform_v
    np.testing.assert_allclose(v_ref[p:], v_c[p:], atol=1e-12)  # the arm: the command


def test_a_bad_description_names_its_file_and_field(tmp_path):
    text = robot_path("pioneer_cyton").read_text()
    bad = tmp_path / "bad_robot.yaml"
    bad.write_text(
        text.replace("name: pioneer_cyton", "name: bad_robot").replace(
            "home_arm_angles: [0.0, 0.6155, -1.2310]", "home_arm_angles: [0.0, 0.6155]"
        )
    )
    with pytest.raises(ValueError, match=r"bad_robot\.yaml: home_arm_angles must have 3"):
        load_robot(str(bad))
    with pytest.raises(FileNotFoundError, match="known robots"):
        load_robot("no_such_robot")


def test_a_robot_loaded_from_its_file_is_found_by_its_name(tmp_path):
    """A description given by path (its model a package:// URL) is loaded once and then
    found by its name (load_robot, a scenario's robot.name)."""
    text = robot_path("husky_ur5e").read_text().replace("name: husky_ur5e", "name: my_husky")
    path = tmp_path / "my_husky.yaml"
    path.write_text(text)
    robot = load_robot(str(path))
    assert robot.name == "my_husky" and load_robot("my_husky") is robot
    assert load_scenario([], robot="my_husky").robot_model() is robot
    np.testing.assert_array_equal(
        robot_limits(load_robot("my_husky")).velocity,
        robot_limits(load_robot("husky_ur5e")).velocity,
    )
    jacobian = RobotKinematics(load_robot("my_husky")).camera_jacobian(robot.home_q())
    assert jacobian.shape == (6, 8)
    shadow = tmp_path / "husky_ur5e.yaml"
    shadow.write_text(robot_path("husky_ur5e").read_text())
    with pytest.raises(ValueError, match="is the name of a shipped robot"):
        load_robot(str(shadow))


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("camera_frame: camera", "camera_frame: camra", r"camera_frame: .* frame named 'camra'"),
        ("[shoulder_pan, shoulder_lift", "[shoulder_pn, shoulder_lift",
         r"arm_joints: .* no joint named 'shoulder_pn'"),
        ("platform_body: platform", "platform_body: base", r"platform_body: .* no body named"),
    ],
)  # fmt: skip
def test_a_description_that_does_not_fit_its_model_names_the_field(tmp_path, old, new, message):
    name = "bad_" + re.sub(r"\W+", "_", new).strip("_")  # one name per case (names are unique)
    text = robot_path("husky_ur5e").read_text().replace("name: husky_ur5e", f"name: {name}")
    assert old in text
    text = text.replace(old, new)
    if old.startswith("platform_body"):
        text = text.replace("platform: 54.3", "base: 54.3")
    path = tmp_path / f"{name}.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"{name}\.yaml: {message}"):
        RobotKinematics(load_robot(str(path)))


def test_a_description_gives_every_servo_and_tire_value(tmp_path):
    """The description's servo and tire model (plants.multibody) use the plant's own
    schema (plant_params), every field given: none is filled in silently."""
    text = robot_path("husky_ur5e").read_text().replace("name: husky_ur5e", "name: no_hold")
    text = "\n".join(line for line in text.splitlines() if "overload_hold_s" not in line)
    path = tmp_path / "no_hold.yaml"
    path.write_text(text)
    with pytest.raises(
        ValueError, match=r"no_hold\.yaml: plants\.multibody\.servo\.overload_hold_s must be given"
    ):
        load_robot(str(path))
