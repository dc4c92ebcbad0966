"""The topic map: each signal between the station and a controller as the ROS 2 topic and
message type a mobile manipulator uses, and its Zenoh key expression.

The types are ROS 2 Jazzy's (``rosbags``' typestore), plus one of ours,
``mmvs_msgs/msg/MarkerFeatures`` (:data:`MARKER_FEATURES_MSG`), for what the geometric
camera gives: no robot publishes image features, so no standard type fits them. A key
expression follows rmw_zenoh: ``<domain>/<topic>/<pkg>::msg::dds_::<Type>_/<RIHS01 hash>``
(:func:`key_expr`), so a ROS 2 node on rmw_zenoh reads the same samples. docs/bridge.md
has the table, with the rates and where a real robot differs.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass

from rosbags.typesys import Stores, get_types_from_msg, get_typestore

#: Our message for the markers' features of one camera frame (a ROS 2 .msg definition).
MARKER_FEATURES_MSG = """\
# The markers' image features of one camera frame.
std_msgs/Header header  # stamp: the frame's capture time; frame_id: the camera's optical frame
int64 frame_index       # index of the frame (-1 before the first)
float64[] features_px   # [u1, v1, u2, v2, ...] px from the principal point (u right, v down)
                        # NaN where unseen
float64[] valid         # 1.0 / 0.0 per marker
"""
MARKER_FEATURES = "mmvs_msgs/msg/MarkerFeatures"

#: The directions of a topic.
TO_CONTROLLER, TO_STATION = "station → controller", "controller → station"


@dataclass(frozen=True)
class Topic:
    """A topic of the bridge.

    Attributes
    ----------
    name : the ROS 2 topic (``/cmd_vel``).
    type : its message type (``geometry_msgs/msg/TwistStamped``).
    direction : :data:`TO_CONTROLLER` or :data:`TO_STATION`.
    rate : when the station or the control node publishes it.
    carries : what it carries, in the station's terms.
    robot : where a real robot's topic differs.
    """

    name: str
    type: str
    direction: str
    rate: str
    carries: str
    robot: str


TOPICS = {
    t.name: t
    for t in (
        Topic(
            "/clock", "rosgraph_msgs/msg/Clock", TO_CONTROLLER,
            "after every simulator step that published",
            "the station's simulated time: every message of a time t is sent before clock t",
            "none: a robot's nodes run on their wall clock",
        ),
        Topic(
            "/odom", "nav_msgs/msg/Odometry", TO_CONTROLLER,
            "every plant step (--state-rate)",
            "x, y, ψ (quaternion about z) in odom; u (, v_y), ω in base_link",
            "a base's driver publishes it at 10-50 Hz, with covariances",
        ),
        Topic(
            "/joint_states", "sensor_msgs/msg/JointState", TO_CONTROLLER,
            "every plant step (--state-rate)",
            "the arm's θ (rad) and θ̇ (rad/s), by the robot's joint names",
            "joint_state_broadcaster's rate; the wheels' joints too",
        ),
        Topic(
            "/camera/features", MARKER_FEATURES, TO_CONTROLLER,
            "each frame, one plant step after its capture",
            "features_px, valid, frame_index; the stamp is the capture time",
            "no robot has it: its camera gives images (a detector node would publish this)",
        ),
        Topic(
            "/camera/pose", "geometry_msgs/msg/PoseStamped", TO_CONTROLLER,
            "each frame, with /camera/features",
            "X_WC_frame: the camera's pose in odom at the frame's capture",
            "tf's odom → camera_optical_frame at the image's stamp",
        ),
        Topic(
            "/camera/image_raw", "sensor_msgs/msg/Image", TO_CONTROLLER,
            "each frame, at its capture (rendered camera)",
            "the rendered image, rgb8",
            "the camera driver's, often bgr8 or compressed",
        ),
        Topic(
            "/camera/camera_info", "sensor_msgs/msg/CameraInfo", TO_CONTROLLER,
            "with each image",
            "the intrinsics: K with the principal point at ((W−1)/2, (H−1)/2)",
            "from the camera's calibration, with distortion",
        ),
        Topic(
            "/scan", "sensor_msgs/msg/LaserScan", TO_CONTROLLER,
            "each frame, one plant step after the range sensor's reading",
            "one beam: the nearest obstacle's distance d at the bearing −α",
            "a whole scan (the control node takes its nearest beam in the field of view)",
        ),
        Topic(
            "/scan/nearest", "geometry_msgs/msg/PointStamped", TO_CONTROLLER,
            "with /scan",
            "the same reading in float64: the nearest obstacle point in the laser frame",
            "none (the control node uses /scan's nearest beam when this topic is silent)",
        ),
        Topic(
            "/cmd_vel", "geometry_msgs/msg/TwistStamped", TO_STATION,
            "each new v_ref, and at least once a frame",
            "u (, v_y), ω of v_ref; the stamp is the time the command was computed",
            "Jazzy's diff_drive_controller takes TwistStamped; older bases Twist",
        ),
        Topic(
            "/arm_controller/commands", "std_msgs/msg/Float64MultiArray", TO_STATION,
            "with /cmd_vel",
            "θ̇1 … θ̇n of v_ref (rad/s)",
            "ros2_control's JointGroupVelocityController named arm_controller",
        ),
    )
}  # fmt: skip

#: The topics the control node needs from the station (the camera's depend on its model).
STATE_TOPICS = ("/odom", "/joint_states")
GEOMETRIC_CAMERA_TOPICS = ("/camera/features", "/camera/pose")
RENDERED_CAMERA_TOPICS = ("/camera/image_raw", "/camera/camera_info", "/camera/pose")
COMMAND_TOPICS = ("/cmd_vel", "/arm_controller/commands")


@functools.cache
def typestore():
    """ROS 2 Jazzy's typestore with :data:`MARKER_FEATURES` registered."""
    store = get_typestore(Stores.ROS2_JAZZY)
    store.register(get_types_from_msg(MARKER_FEATURES_MSG, MARKER_FEATURES))
    return store


@functools.cache
def schema(type_name: str) -> str:
    """The ``ros2msg`` schema of a type: its definition and those it uses, as rosbag2
    and Foxglove read them (``MSG: pkg/Type`` sections)."""
    return typestore().generate_msgdef(type_name, ros_version=2)[0]


@functools.cache
def type_hash(type_name: str) -> str:
    """The type's RIHS01 hash (REP 2011), as ROS 2 Jazzy computes it."""
    return typestore().hash_rihs01(type_name)


def dds_type_name(type_name: str) -> str:
    """``pkg/msg/Type`` as rmw_zenoh names it: ``pkg::msg::dds_::Type_``."""
    package, kind, name = type_name.split("/")
    return f"{package}::{kind}::dds_::{name}_"


def key_expr(topic: str, type_name: str, domain_id: int = 0, any_hash: bool = False) -> str:
    """The Zenoh key expression of ``topic`` (rmw_zenoh's): the domain, the topic without
    its leading slash, the DDS type name, and the type's hash (``*`` with ``any_hash``:
    a subscriber that also takes Humble's ``TypeHashNotSupported``)."""
    name = topic.strip("/")
    hash_part = "*" if any_hash else type_hash(type_name)
    return f"{domain_id}/{name}/{dds_type_name(type_name)}/{hash_part}"


def topic_names(remaps: list[str] | None) -> dict[str, str]:
    """Each topic of :data:`TOPICS` → the name it has on the link, after ``--remap
    FROM=TO`` texts (``/cmd_vel=/base/cmd_vel``).

    Raises
    ------
    ValueError
        A text that is not ``FROM=TO``, a FROM that is no topic of the map, or a TO that
        is not an absolute ROS 2 name.
    """
    names = {name: name for name in TOPICS}
    for text in remaps or []:
        source, sep, target = text.partition("=")
        if not sep or not source or not target:
            raise ValueError(f"--remap {text!r}: give FROM=TO, e.g. /cmd_vel=/base/cmd_vel")
        if source not in TOPICS:
            raise ValueError(f"--remap {text!r}: no topic {source}; topics: {', '.join(TOPICS)}")
        if not _valid_name(target):
            raise ValueError(
                f"--remap {text!r}: {target!r} is no absolute ROS 2 topic name (/a/b_c)"
            )
        names[source] = target
    return names


def _valid_name(name: str) -> bool:
    parts = name.split("/")
    return (
        name.startswith("/")
        and len(parts) > 1
        and all(p and (p[0].isalpha() or p[0] == "_") for p in parts[1:])
        and all(c.isalnum() or c == "_" for p in parts[1:] for c in p)
    )
