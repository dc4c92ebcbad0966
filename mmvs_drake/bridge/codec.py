"""The station's signals as ROS 2 messages and back: plain functions, CDR bytes in and out.

Every ``encode_*`` returns the CDR bytes (with their 4-byte encapsulation header, as
rmw_zenoh and rosbag2 carry them) of one message of :data:`~mmvs_drake.bridge.topics.TOPICS`;
its ``decode_*`` returns the values. Times are the station's simulated seconds, stamped as
``builtin_interfaces/Time`` (integer nanoseconds). Units and frames are the station's
(docs/controllers.md): q = [x, y, ψ, θ1 … θn] (m, rad) in W (= ``odom``), v = [u (, v_y),
ω, θ̇1 … θ̇n] with u, v_y, ω in the platform frame (``base_link``), features in px from
the principal point (u right, v down).

Lossless but for the roundings of a few conversions, about one unit in the last place:
ψ and the camera's rotation travel as quaternions, the laser's reading as a point
(``/scan/nearest``). ``/scan``, a ``sensor_msgs/LaserScan``, rounds it to float32.
"""

from __future__ import annotations

import numpy as np
from pydrake.common.eigen_geometry import Quaternion
from pydrake.math import RigidTransform, RotationMatrix

from mmvs_drake.bridge.topics import MARKER_FEATURES, typestore
from mmvs_drake.robot.description import Robot

#: Frame names of the messages (REP 105's, and the camera's optical frame).
ODOM, BASE, CAMERA, LASER = "odom", "base_link", "camera_optical_frame", "laser"


def _types():
    return typestore().types


def _serialize(message, type_name: str) -> bytes:
    return bytes(typestore().serialize_cdr(message, type_name))


def _deserialize(data: bytes, type_name: str):
    return typestore().deserialize_cdr(data, type_name)


def stamp_ns(t_s: float) -> int:
    """Simulated seconds → integer nanoseconds (rounded: the grid of a loop's events)."""
    return round(float(t_s) * 1e9)


def _time(t_s: float):
    sec, nanosec = divmod(stamp_ns(t_s), 1_000_000_000)
    return _types()["builtin_interfaces/msg/Time"](sec=int(sec), nanosec=int(nanosec))


def _header(t_s: float, frame_id: str):
    return _types()["std_msgs/msg/Header"](stamp=_time(t_s), frame_id=frame_id)


def seconds(stamp) -> float:
    """A ``builtin_interfaces/Time`` in seconds."""
    return stamp.sec + stamp.nanosec * 1e-9


def header_ns(stamp) -> int:
    """A ``builtin_interfaces/Time`` in integer nanoseconds."""
    return stamp.sec * 1_000_000_000 + stamp.nanosec


def encode_clock(t_s: float) -> bytes:
    """``rosgraph_msgs/Clock`` at ``t_s``."""
    return _serialize(
        _types()["rosgraph_msgs/msg/Clock"](clock=_time(t_s)), "rosgraph_msgs/msg/Clock"
    )


def decode_clock(data: bytes) -> int:
    """The clock's time (ns)."""
    return header_ns(_deserialize(data, "rosgraph_msgs/msg/Clock").clock)


def _vector3(x: float = 0.0, y: float = 0.0, z: float = 0.0):
    return _types()["geometry_msgs/msg/Vector3"](x=float(x), y=float(y), z=float(z))


def _pose(p: np.ndarray, wxyz: np.ndarray):
    t = _types()
    w, x, y, z = (float(c) for c in wxyz)
    return t["geometry_msgs/msg/Pose"](
        position=t["geometry_msgs/msg/Point"](x=float(p[0]), y=float(p[1]), z=float(p[2])),
        orientation=t["geometry_msgs/msg/Quaternion"](x=x, y=y, z=z, w=w),
    )


def _platform_twist(v: np.ndarray, robot: Robot):
    """The platform's part of v as a Twist in base_link: linear (u, v_y, 0), angular (0, 0, ω)."""
    v_y = v[1] if robot.holonomic else 0.0
    omega = v[robot.num_platform_v - 1]
    return _types()["geometry_msgs/msg/Twist"](
        linear=_vector3(v[0], v_y), angular=_vector3(0.0, 0.0, omega)
    )


def _platform_v(twist, robot: Robot) -> np.ndarray:
    if robot.holonomic:
        return np.array([twist.linear.x, twist.linear.y, twist.angular.z])
    return np.array([twist.linear.x, twist.angular.z])


def encode_odometry(t_s: float, q: np.ndarray, v: np.ndarray, robot: Robot) -> bytes:
    """``nav_msgs/Odometry``: x, y, ψ of q in odom, the platform's part of v in base_link."""
    t = _types()
    psi = float(q[2])
    pose = _pose([q[0], q[1], 0.0], [np.cos(0.5 * psi), 0.0, 0.0, np.sin(0.5 * psi)])
    message = t["nav_msgs/msg/Odometry"](
        header=_header(t_s, ODOM),
        child_frame_id=BASE,
        pose=t["geometry_msgs/msg/PoseWithCovariance"](pose=pose, covariance=np.zeros(36)),
        twist=t["geometry_msgs/msg/TwistWithCovariance"](
            twist=_platform_twist(v, robot), covariance=np.zeros(36)
        ),
    )
    return _serialize(message, "nav_msgs/msg/Odometry")


def decode_odometry(data: bytes, robot: Robot) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, [x, y, ψ], the platform's v); ψ = 2 atan2(q_z, q_w), in (−2π, 2π]."""
    m = _deserialize(data, "nav_msgs/msg/Odometry")
    p, o = m.pose.pose.position, m.pose.pose.orientation
    q = np.array([p.x, p.y, 2.0 * np.arctan2(o.z, o.w)])
    return header_ns(m.header.stamp), q, _platform_v(m.twist.twist, robot)


def encode_joint_states(t_s: float, q: np.ndarray, v: np.ndarray, robot: Robot) -> bytes:
    """``sensor_msgs/JointState`` of the arm: θ and θ̇ by the robot's joint names."""
    n = robot.num_arm_joints
    message = _types()["sensor_msgs/msg/JointState"](
        header=_header(t_s, BASE),
        name=list(robot.arm_joints),
        position=np.asarray(q[3 : 3 + n], dtype=np.float64),
        velocity=np.asarray(v[robot.num_platform_v :], dtype=np.float64),
        effort=np.zeros(0),
    )
    return _serialize(message, "sensor_msgs/msg/JointState")


def decode_joint_states(data: bytes, robot: Robot) -> tuple[int, np.ndarray, np.ndarray]:
    """(stamp ns, θ, θ̇) in the robot's joint order (a joint it lacks raises ValueError)."""
    m = _deserialize(data, "sensor_msgs/msg/JointState")
    index = {name: i for i, name in enumerate(m.name)}
    missing = [name for name in robot.arm_joints if name not in index]
    if missing:
        raise ValueError(f"/joint_states has no joint {missing[0]!r} (it has {list(m.name)})")
    order = [index[name] for name in robot.arm_joints]
    return header_ns(m.header.stamp), m.position[order].copy(), m.velocity[order].copy()


def encode_features(
    t_s: float, frame_index: float, features: np.ndarray, valid: np.ndarray
) -> bytes:
    """``mmvs_msgs/MarkerFeatures`` of a frame captured at ``t_s``."""
    message = _types()[MARKER_FEATURES](
        header=_header(t_s, CAMERA),
        frame_index=int(frame_index),
        features_px=np.asarray(features, dtype=np.float64),
        valid=np.asarray(valid, dtype=np.float64),
    )
    return _serialize(message, MARKER_FEATURES)


def decode_features(data: bytes) -> tuple[int, int, np.ndarray, np.ndarray]:
    """(capture stamp ns, frame index, features_px, valid)."""
    m = _deserialize(data, MARKER_FEATURES)
    return header_ns(m.header.stamp), m.frame_index, m.features_px.copy(), m.valid.copy()


def encode_camera_pose(t_s: float, X_WC: RigidTransform) -> bytes:
    """``geometry_msgs/PoseStamped``: the camera's pose in odom (W) at ``t_s``."""
    wxyz = X_WC.rotation().ToQuaternion().wxyz()
    message = _types()["geometry_msgs/msg/PoseStamped"](
        header=_header(t_s, ODOM), pose=_pose(X_WC.translation(), wxyz)
    )
    return _serialize(message, "geometry_msgs/msg/PoseStamped")


def decode_camera_pose(data: bytes) -> tuple[int, RigidTransform]:
    """(stamp ns, X_WC)."""
    m = _deserialize(data, "geometry_msgs/msg/PoseStamped")
    p, o = m.pose.position, m.pose.orientation
    quaternion = Quaternion(w=o.w, x=o.x, y=o.y, z=o.z)
    return header_ns(m.header.stamp), RigidTransform(RotationMatrix(quaternion), [p.x, p.y, p.z])


#: Image encodings the decoder reads: channels, and whether blue comes first.
ENCODINGS = {"rgb8": (3, False), "bgr8": (3, True), "rgba8": (4, False), "bgra8": (4, True)}


def encode_image(t_s: float, rgba: np.ndarray) -> bytes:
    """``sensor_msgs/Image`` (rgb8) of an (H, W, 3 or 4) uint8 image captured at ``t_s``."""
    h, w = rgba.shape[:2]
    rgb = np.ascontiguousarray(np.asarray(rgba, dtype=np.uint8)[:, :, :3])
    message = _types()["sensor_msgs/msg/Image"](
        header=_header(t_s, CAMERA), height=h, width=w, encoding="rgb8", is_bigendian=0,
        step=3 * w, data=rgb.reshape(-1),
    )  # fmt: skip
    return _serialize(message, "sensor_msgs/msg/Image")


def decode_image(data: bytes) -> tuple[int, np.ndarray]:
    """(capture stamp ns, the (H, W, 4) RGBA uint8 image, alpha 255).

    Raises
    ------
    ValueError
        An encoding other than :data:`ENCODINGS`.
    """
    m = _deserialize(data, "sensor_msgs/msg/Image")
    if m.encoding not in ENCODINGS:
        raise ValueError(
            f"/camera/image_raw: encoding {m.encoding!r}; readable: {list(ENCODINGS)}"
        )
    channels, reversed_order = ENCODINGS[m.encoding]
    pixels = np.asarray(m.data).reshape(m.height, m.step)[:, : m.width * channels]
    pixels = pixels.reshape(m.height, m.width, channels)[:, :, :3]
    rgba = np.full((m.height, m.width, 4), 255, dtype=np.uint8)
    rgba[:, :, :3] = pixels[:, :, ::-1] if reversed_order else pixels
    return header_ns(m.header.stamp), rgba


def encode_camera_info(t_s: float, width_px: int, height_px: int, focal_px: float) -> bytes:
    """``sensor_msgs/CameraInfo`` of the pinhole camera: no distortion, the principal point
    at the image centre, ((W − 1)/2, (H − 1)/2) in ROS's convention (pixel centres at
    integers; Drake's ``CameraInfo`` puts the same point at (W/2, H/2) from the corner)."""
    t = _types()
    f, cx, cy = float(focal_px), 0.5 * (width_px - 1), 0.5 * (height_px - 1)
    message = t["sensor_msgs/msg/CameraInfo"](
        header=_header(t_s, CAMERA), height=int(height_px), width=int(width_px),
        distortion_model="plumb_bob", d=np.zeros(5),
        k=np.array([f, 0, cx, 0, f, cy, 0, 0, 1.0]), r=np.eye(3).reshape(-1),
        p=np.array([f, 0, cx, 0, 0, f, cy, 0, 0, 0, 1.0, 0]), binning_x=0, binning_y=0,
        roi=t["sensor_msgs/msg/RegionOfInterest"](
            x_offset=0, y_offset=0, height=0, width=0, do_rectify=False
        ),
    )  # fmt: skip
    return _serialize(message, "sensor_msgs/msg/CameraInfo")


def decode_camera_info(data: bytes) -> tuple[int, int, int, float]:
    """(stamp ns, width px, height px, focal px) of a ``sensor_msgs/CameraInfo``."""
    m = _deserialize(data, "sensor_msgs/msg/CameraInfo")
    return header_ns(m.header.stamp), int(m.width), int(m.height), float(m.k[0])


def encode_scan(
    t_s: float, distance_m: float, incidence_rad: float, max_range_m: float, rate_hz: float
) -> bytes:
    """``sensor_msgs/LaserScan`` of the range sensor's reading: one beam of ``distance_m``
    at the angle −``incidence_rad`` (ROS's angles are counter-clockwise, α is positive to
    the platform's right), measured at ``t_s``."""
    angle = -float(incidence_rad)
    message = _types()["sensor_msgs/msg/LaserScan"](
        header=_header(t_s, LASER), angle_min=angle, angle_max=angle, angle_increment=0.0,
        time_increment=0.0, scan_time=1.0 / rate_hz, range_min=0.0,
        range_max=float(max_range_m), ranges=np.array([distance_m], dtype=np.float32),
        intensities=np.zeros(0, dtype=np.float32),
    )  # fmt: skip
    return _serialize(message, "sensor_msgs/msg/LaserScan")


def nearest_beam(
    angles: np.ndarray, ranges: np.ndarray, range_min: float, range_max: float, fov_rad: float
) -> tuple[float, float]:
    """(d, α) of a scan's nearest valid beam within the field of view ``fov_rad`` centred
    forward (ROS angles, counter-clockwise); (range_max, 0) when no beam is valid."""
    ranges = np.asarray(ranges, dtype=np.float64)
    angles = np.asarray(angles, dtype=np.float64)
    ok = np.isfinite(ranges) & (ranges >= range_min) & (ranges <= range_max)
    ok &= np.abs(angles) <= 0.5 * fov_rad + 1e-6
    if not np.any(ok):
        return float(range_max), 0.0
    i = int(np.argmin(np.where(ok, ranges, np.inf)))
    return float(ranges[i]), float(-angles[i])


def decode_scan(data: bytes, fov_rad: float) -> tuple[int, float, float]:
    """(stamp ns, d, α) of a ``sensor_msgs/LaserScan``: its nearest beam in ``fov_rad``."""
    m = _deserialize(data, "sensor_msgs/msg/LaserScan")
    angles = float(m.angle_min) + float(m.angle_increment) * np.arange(len(m.ranges))
    d, alpha = nearest_beam(angles, m.ranges, m.range_min, m.range_max, fov_rad)
    return header_ns(m.header.stamp), d, alpha


def encode_nearest(t_s: float, distance_m: float, incidence_rad: float) -> bytes:
    """``geometry_msgs/PointStamped``: the nearest obstacle point in the laser frame
    (x forward, y left), ``distance_m`` away at the bearing ``incidence_rad`` (positive to
    the right), measured at ``t_s``: the reading in float64."""
    t = _types()
    d, alpha = float(distance_m), float(incidence_rad)
    point = t["geometry_msgs/msg/Point"](x=d * np.cos(alpha), y=-d * np.sin(alpha), z=0.0)
    message = t["geometry_msgs/msg/PointStamped"](header=_header(t_s, LASER), point=point)
    return _serialize(message, "geometry_msgs/msg/PointStamped")


def decode_nearest(data: bytes) -> tuple[int, float, float]:
    """(stamp ns, d, α) of a ``/scan/nearest`` PointStamped."""
    m = _deserialize(data, "geometry_msgs/msg/PointStamped")
    x, y = m.point.x, m.point.y
    return header_ns(m.header.stamp), float(np.hypot(x, y)), float(-np.arctan2(y, x))


def encode_commands(t_s: float, v_ref: np.ndarray, robot: Robot) -> tuple[bytes, bytes]:
    """(``/cmd_vel`` TwistStamped of the platform's part, ``/arm_controller/commands``
    Float64MultiArray of the joints') of ``v_ref``, computed at ``t_s``."""
    t = _types()
    v_ref = np.asarray(v_ref, dtype=np.float64)
    twist = t["geometry_msgs/msg/TwistStamped"](
        header=_header(t_s, BASE), twist=_platform_twist(v_ref, robot)
    )
    arm = t["std_msgs/msg/Float64MultiArray"](
        layout=t["std_msgs/msg/MultiArrayLayout"](dim=[], data_offset=0),
        data=v_ref[robot.num_platform_v :].copy(),
    )
    return (
        _serialize(twist, "geometry_msgs/msg/TwistStamped"),
        _serialize(arm, "std_msgs/msg/Float64MultiArray"),
    )


def decode_twist(data: bytes, robot: Robot) -> tuple[int, np.ndarray]:
    """(stamp ns, the platform's part of v_ref) of a ``/cmd_vel`` TwistStamped."""
    m = _deserialize(data, "geometry_msgs/msg/TwistStamped")
    return header_ns(m.header.stamp), _platform_v(m.twist, robot)


def decode_arm_command(data: bytes, robot: Robot) -> np.ndarray:
    """The joints' part of v_ref of an ``/arm_controller/commands`` Float64MultiArray.

    Raises
    ------
    ValueError
        A command of the wrong size.
    """
    values = np.asarray(_deserialize(data, "std_msgs/msg/Float64MultiArray").data, dtype=float)
    if values.size != robot.num_arm_joints:
        raise ValueError(
            f"/arm_controller/commands: {values.size} values, robot {robot.name!r} has "
            f"{robot.num_arm_joints} arm joints"
        )
    return values.copy()


def twist_stamp_ns(data: bytes) -> int:
    """The stamp (ns) of a ``/cmd_vel`` TwistStamped: when the command was computed."""
    return header_ns(_deserialize(data, "geometry_msgs/msg/TwistStamped").header.stamp)


def warm_up(robot: Robot) -> None:
    """Encode and decode one message of each type: ``rosbags`` generates a type's
    (de)serializer at its first use, about 0.1 s each, which a running loop should not pay."""
    q, v = robot.home_q(), np.zeros(robot.num_v)
    decode_odometry(encode_odometry(0.0, q, v, robot), robot)
    decode_joint_states(encode_joint_states(0.0, q, v, robot), robot)
    decode_features(encode_features(0.0, 0, np.zeros(4), np.zeros(2)))
    decode_camera_pose(encode_camera_pose(0.0, RigidTransform()))
    decode_image(encode_image(0.0, np.zeros((2, 2, 4), dtype=np.uint8)))
    decode_camera_info(encode_camera_info(0.0, 2, 2, 1.0))
    decode_scan(encode_scan(0.0, 1.0, 0.0, 2.0, 1.0), np.pi)
    decode_nearest(encode_nearest(0.0, 1.0, 0.0))
    twist, arm = encode_commands(0.0, v, robot)
    decode_twist(twist, robot), decode_arm_command(arm, robot), twist_stamp_ns(twist)
    decode_clock(encode_clock(0.0))
