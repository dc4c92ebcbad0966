"""Received sensor messages as functions of time: what a controller reads at time t.

A message is *available* from a time on: on the link, the station's clock time that
follows it (every message of a time t is sent before clock t); in a recording, its log
time. The station publishes each sample at the time a block of the loop would read it
(a publish event at t sees what a discrete update at t reads), so a controller that
reads, at t, the newest message available at t sees what it would have read from the
station's port in one process. :class:`SensorTimelines` decodes the messages and answers
those look-ups.
"""

from __future__ import annotations

import bisect
import math

import numpy as np
from pydrake.math import RigidTransform

from mmvs_drake.bridge import codec
from mmvs_drake.control.interface import StationInfo


class Timeline:
    """Values with the times (ns) they are available from, in order."""

    def __init__(self, default):
        self.default = default
        self.times: list[int] = []
        self.values: list = []
        self.exact: list[float | None] = []

    def append(self, available_ns: int, value, exact_s: float | None = None) -> None:
        """Add a value available from ``available_ns`` (not before the last one's), and
        from ``exact_s`` within that nanosecond when several share it."""
        if self.times and available_ns < self.times[-1]:
            raise ValueError(f"a message available at {available_ns} ns after {self.times[-1]}")
        self.times.append(available_ns)
        self.values.append(value)
        self.exact.append(exact_s)

    def at(self, t_ns: int, t_s: float | None = None):
        """The newest value available at ``t_ns`` (``default`` before the first); among
        values of that nanosecond with exact times, the newest at ``t_s``."""
        i = bisect.bisect_right(self.times, t_ns)
        if t_s is not None:
            while i > 1 and self.times[i - 2] == self.times[i - 1] == t_ns:
                exact = self.exact[i - 1]
                if exact is None or exact <= t_s:
                    break
                i -= 1
        return self.values[i - 1] if i else self.default

    def forget_before(self, t_ns: int) -> None:
        """Drop the values that a look-up at or after ``t_ns`` can no longer return."""
        i = bisect.bisect_right(self.times, t_ns) - 1
        if i > 0:
            del self.times[:i], self.values[:i], self.exact[:i]

    def __len__(self) -> int:
        return len(self.times)


def now_ns(t_s: float) -> int:
    """A context's time as the nanosecond of a look-up (the grid of the stamps)."""
    return codec.stamp_ns(t_s)


class SensorTimelines:
    """The station's sensors as decoded timelines, one per topic.

    Values: ``/odom`` (stamp, [x, y, ψ], platform v); ``/joint_states`` (stamp, θ, θ̇);
    ``/camera/features`` (capture stamp, frame index, features, valid); ``/camera/pose``
    (stamp, X_WC); ``/camera/image_raw`` (capture stamp, RGBA array); ``/scan`` and
    ``/scan/nearest`` (stamp, d, α). Stamps in ns.
    """

    def __init__(self, info: StationInfo):
        self.info = info
        robot, camera = info.robot, info.camera
        n, r = robot.num_arm_joints, camera.num_markers
        blank = np.zeros((camera.height_px, camera.width_px, 4), dtype=np.uint8)
        self.timelines = {
            "/odom": Timeline(None),
            "/joint_states": Timeline((None, np.zeros(n), np.zeros(n))),
            "/camera/features": Timeline((None, -1, np.full(2 * r, np.nan), np.zeros(r))),
            "/camera/pose": Timeline((None, RigidTransform())),
            "/camera/image_raw": Timeline((None, blank)),
            "/scan": Timeline((None, float(info.range_sensor.max_range_m), 0.0)),
            "/scan/nearest": Timeline(None),
        }

    def decode(self, topic: str, data: bytes):
        """The value of a message of ``topic`` (see the class docstring)."""
        robot = self.info.robot
        decoders = {
            "/odom": lambda: codec.decode_odometry(data, robot),
            "/joint_states": lambda: codec.decode_joint_states(data, robot),
            "/camera/features": lambda: codec.decode_features(data),
            "/camera/pose": lambda: codec.decode_camera_pose(data),
            "/camera/image_raw": lambda: codec.decode_image(data),
            "/scan": lambda: codec.decode_scan(data, self.info.range_sensor.fov_rad),
            "/scan/nearest": lambda: codec.decode_nearest(data),
        }
        return decoders[topic]()

    def add(self, topic: str, data: bytes, available_ns: int, exact_s=None) -> None:
        """Decode a message and make it available from ``available_ns`` (and ``exact_s``,
        :meth:`Timeline.append`); topics without a timeline (``/clock``) are ignored."""
        if topic in self.timelines:
            self.timelines[topic].append(available_ns, self.decode(topic, data), exact_s)

    def has(self, topic: str) -> bool:
        return len(self.timelines[topic]) > 0

    def q_v(self, t_ns: int, t_s: float | None = None) -> tuple[np.ndarray, np.ndarray]:
        """q and v at ``t_ns`` (NaN before the first odometry)."""
        robot = self.info.robot
        odom = self.timelines["/odom"].at(t_ns, t_s)
        _, theta, theta_dot = self.timelines["/joint_states"].at(t_ns, t_s)
        if odom is None:
            return np.full(robot.num_q, np.nan), np.full(robot.num_v, np.nan)
        _, pose, v_platform = odom
        return np.concatenate([pose, theta]), np.concatenate([v_platform, theta_dot])

    def range(self, t_ns: int, t_s: float | None = None) -> tuple[float, float]:
        """(d, α) at ``t_ns``: ``/scan/nearest``'s (float64) once it came, else the
        nearest beam of ``/scan``."""
        nearest = self.timelines["/scan/nearest"]
        reading = nearest.at(t_ns, t_s) if len(nearest) else None
        if reading is None:
            reading = self.timelines["/scan"].at(t_ns, t_s)
        return reading[1:]

    def ages_s(self, t_ns: int) -> np.ndarray:
        """[age of the newest camera frame, age of the newest odometry] (s) at ``t_ns``,
        from their stamps (inf before the first)."""
        camera = self.timelines["/camera/features"].at(t_ns)[0]
        image = self.timelines["/camera/image_raw"].at(t_ns)[0]
        frame = max((s for s in (camera, image) if s is not None), default=None)
        odom = self.timelines["/odom"].at(t_ns)
        stamps = (frame, None if odom is None else odom[0])
        return np.array([math.inf if s is None else (t_ns - s) * 1e-9 for s in stamps])

    def forget_before(self, t_ns: int) -> None:
        for timeline in self.timelines.values():
            timeline.forget_before(t_ns)
