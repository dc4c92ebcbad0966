"""The bridge's messages (mmvs_drake.bridge.codec, topics): each signal survives its ROS 2
message exactly, but for the documented roundings (ψ and a rotation through quaternions,
the laser through float32); the key expressions and type hashes are rmw_zenoh's."""

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.math import RigidTransform, RollPitchYaw

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.topics import (
    MARKER_FEATURES,
    TOPICS,
    dds_type_name,
    key_expr,
    schema,
    topic_names,
    type_hash,
    typestore,
)
from mmvs_drake.robot.description import load_robot

MECANUM = load_robot("mecanum_cyton")
RNG = np.random.default_rng(7)


def test_the_key_expression_is_rmw_zenohs_for_a_published_one():
    # rmw_zenoh (Jazzy) names std_msgs/String on /chatter so (from its users' tests).
    published = (
        "0/chatter/std_msgs::msg::dds_::String_/"
        "RIHS01_df668c740482bbd48fb39d76a70dfd4bd59db1288021743503259e948f6b1a18"
    )
    assert key_expr("/chatter", "std_msgs/msg/String") == published
    assert key_expr("/arm_controller/commands", "std_msgs/msg/Float64MultiArray", 3, True) == (
        "3/arm_controller/commands/std_msgs::msg::dds_::Float64MultiArray_/*"
    )
    assert dds_type_name("geometry_msgs/msg/TwistStamped") == (
        "geometry_msgs::msg::dds_::TwistStamped_"
    )


def test_every_topic_has_a_type_a_schema_and_a_hash():
    for topic in TOPICS.values():
        assert topic.type in typestore().types, topic.name
        assert type_hash(topic.type).startswith("RIHS01_") and len(type_hash(topic.type)) == 71
        assert schema(topic.type).splitlines()[0], topic.name
    text = schema(MARKER_FEATURES)
    assert "float64[] features_px" in text and "MSG: std_msgs/Header" in text


def test_remaps_rename_a_topic_and_refuse_unknown_ones():
    names = topic_names(["/cmd_vel=/base/cmd_vel"])
    assert names["/cmd_vel"] == "/base/cmd_vel" and names["/odom"] == "/odom"
    for bad, word in (
        ("/nope=/x", "no topic /nope"),
        ("/cmd_vel", "FROM=TO"),
        ("/cmd_vel=base", "absolute"),
        ("/cmd_vel=/a//b", "absolute"),
    ):
        with pytest.raises(ValueError, match=word):
            topic_names([bad])


@pytest.mark.parametrize("robot", [PIONEER, MECANUM], ids=lambda r: r.name)
def test_odometry_and_joint_states_round_trip(robot):
    q = RNG.uniform(-3, 3, robot.num_q)
    v = RNG.uniform(-1, 1, robot.num_v)
    t, pose, v_platform = codec.decode_odometry(codec.encode_odometry(1.234, q, v, robot), robot)
    assert t == 1_234_000_000
    np.testing.assert_array_equal(pose[:2], q[:2])
    assert abs(pose[2] - q[2]) < 4e-16 * 4  # ψ through a quaternion about z
    np.testing.assert_array_equal(v_platform, v[: robot.num_platform_v])
    data = codec.encode_joint_states(1.234, q, v, robot)
    t, theta, theta_dot = codec.decode_joint_states(data, robot)
    np.testing.assert_array_equal(theta, q[3:])
    np.testing.assert_array_equal(theta_dot, v[robot.num_platform_v :])
    message = typestore().deserialize_cdr(data, "sensor_msgs/msg/JointState")
    assert list(message.name) == list(robot.arm_joints)


def test_joint_states_of_another_robot_are_refused():
    data = codec.encode_joint_states(0.0, MECANUM.home_q(), np.zeros(MECANUM.num_v), MECANUM)
    other = load_robot("husky_ur5e")
    with pytest.raises(ValueError, match="/joint_states has no joint"):
        codec.decode_joint_states(data, other)


def test_commands_round_trip_in_two_topics():
    for robot in (PIONEER, MECANUM):
        v_ref = RNG.uniform(-1, 1, robot.num_v)
        twist, arm = codec.encode_commands(0.05, v_ref, robot)
        t, base = codec.decode_twist(twist, robot)
        assert t == codec.twist_stamp_ns(twist) == 50_000_000
        np.testing.assert_array_equal(
            np.concatenate([base, codec.decode_arm_command(arm, robot)]), v_ref
        )
        message = typestore().deserialize_cdr(twist, "geometry_msgs/msg/TwistStamped")
        assert message.twist.angular.z == v_ref[robot.num_platform_v - 1]
    with pytest.raises(ValueError, match="3 arm joints"):
        codec.decode_arm_command(
            codec.encode_commands(0, np.zeros(9), load_robot("husky_ur5e"))[1], PIONEER
        )


def test_features_pose_and_clock_round_trip():
    features, valid = np.array([12.5, np.nan, -3.25, 7.0]), np.array([1.0, 0.0])
    t, k, f, ok = codec.decode_features(codec.encode_features(0.04, 3, features, valid))
    assert (t, k) == (40_000_000, 3)
    np.testing.assert_array_equal(f, features)
    np.testing.assert_array_equal(ok, valid)
    X = RigidTransform(RollPitchYaw(0.3, -1.1, 2.9), [1.0, -2.0, 0.5])
    t, X2 = codec.decode_camera_pose(codec.encode_camera_pose(0.04, X))
    np.testing.assert_array_equal(X2.translation(), X.translation())
    np.testing.assert_allclose(X2.rotation().matrix(), X.rotation().matrix(), atol=4e-16)
    assert codec.decode_clock(codec.encode_clock(59.998)) == 59_998_000_000


def test_an_image_is_lossless_and_bgr_is_read_too():
    rgba = RNG.integers(0, 256, (48, 64, 4), dtype=np.uint8)
    t, back = codec.decode_image(codec.encode_image(0.08, rgba))
    assert t == 80_000_000
    np.testing.assert_array_equal(back[:, :, :3], rgba[:, :, :3])
    assert np.all(back[:, :, 3] == 255)
    store = typestore()
    message = store.deserialize_cdr(codec.encode_image(0.08, rgba), "sensor_msgs/msg/Image")
    assert (message.encoding, message.step) == ("rgb8", 3 * 64)
    message.encoding = "bgr8"
    message.data = rgba[:, :, 2::-1].copy().reshape(-1)
    bgr = bytes(store.serialize_cdr(message, "sensor_msgs/msg/Image"))
    np.testing.assert_array_equal(codec.decode_image(bgr)[1][:, :, :3], rgba[:, :, :3])
    message.encoding = "mono16"
    with pytest.raises(ValueError, match="encoding 'mono16'"):
        codec.decode_image(bytes(store.serialize_cdr(message, "sensor_msgs/msg/Image")))


def test_camera_info_has_ros_principal_point():
    data = codec.encode_camera_info(0.0, 640, 480, 550.0)
    message = typestore().deserialize_cdr(data, "sensor_msgs/msg/CameraInfo")
    # Pixel centres at integers: the image centre of 640 × 480 is (319.5, 239.5).
    np.testing.assert_array_equal(message.k, [550, 0, 319.5, 0, 550, 239.5, 0, 0, 1])
    assert codec.decode_camera_info(data)[1:] == (640, 480, 550.0)


def test_the_laser_reading_goes_through_float32_and_a_scan_gives_its_nearest_beam():
    d, alpha = 1.2345678901, 0.3141592653
    t, d2, alpha2 = codec.decode_scan(codec.encode_scan(0.044, d, alpha, 8.0, 25.0), np.pi)
    assert t == 44_000_000
    assert d2 == float(np.float32(d)) and alpha2 == -float(np.float32(-alpha))
    assert abs(d2 - d) < 6e-8 * d
    # A real laser's scan: the nearest valid beam within the field of view, α = −angle.
    angles = np.linspace(-2.0, 2.0, 9)
    ranges = np.array([0.5, np.inf, 3.0, 2.0, 9.0, 1.5, 0.01, 2.5, 0.7])
    assert codec.nearest_beam(angles, ranges, 0.05, 8.0, np.pi) == (1.5, -0.5)
    assert codec.nearest_beam(angles, np.full(9, np.inf), 0.05, 8.0, np.pi) == (8.0, 0.0)
