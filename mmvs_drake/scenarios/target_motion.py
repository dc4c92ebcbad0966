"""The target's motion on the floor: a Pioneer 3DX-like platform following a path.

The paper gives neither the target's path nor its speed; we keep it to a few
tenths of m/s at most (docs/paper.md#our-choices). A path is data of the
scenario: a start pose, a speed profile that ramps up with constant acceleration from rest at
``start_time_s`` to ``speed_mps``, and a shape, ``static``, ``line`` or
``arc`` (constant curvature ``turn_rate_radps / speed_mps``, optionally only
until the heading has turned by ``turn_angle_rad``, then straight on: a
corner). The target's heading follows its velocity, as a nonholonomic
platform's does.

A fourth shape, ``waypoints``, writes the stops, reversals, figure-eights and
jumps of a fault catalogue as data: from ``start_time_s`` the target visits
``waypoints`` in turn (:class:`Waypoint`, coordinates in the frame of its
initial pose), driving straight to each at that waypoint's constant speed or,
with ``jump``, teleporting to it, then waiting there ``wait_s``; after the last
one it stays put (:func:`waypoint_state`).

The mathematics is :func:`target_state`; :class:`TargetMotion` is its Drake
adapter, which also feeds the target's kinematic MultibodyPlant (positions
``[x, y, ψ, mast_height]``) so that SceneGraph, Meshcat and the rendered
camera see it.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import math
from dataclasses import dataclass, field
from typing import Optional, Union

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mmvs_drake.checks import require_in, require_nonnegative, require_positive, require_size
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.vision.markers import (
    AprilTagMarkers,
    ArucoMarkers,
    SphereMarkers,
    is_tag,
    tag_corners_W,
    validate_markers,
)

PATHS = ("static", "line", "arc", "waypoints")


@dataclass
class Waypoint:
    """One point of a ``waypoints`` path.

    Attributes
    ----------
    x, y : the point (m) in the frame of the target's initial pose T(0) (x
        forward, y left of its initial heading; origin at its initial position,
        so the path follows the target wherever ``xi0_px`` places it).
    speed_mps : constant speed (m/s, > 0 unless ``jump``) of the straight drive
        from the previous point (the initial position for the first one).
    wait_s : time (s) the target stands at the point once there.
    jump : teleport to the point at once (a fault: the target "jumps").
    """

    x: float = 0.0
    y: float = 0.0
    speed_mps: float = 0.15
    wait_s: float = 0.0
    jump: bool = False

    def validate(self, prefix: str = "target.waypoints[0]") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_size(f"{prefix}.x, y", [self.x, self.y], 2)
        require_nonnegative(f"{prefix}.wait_s", self.wait_s)
        if not isinstance(self.jump, bool):
            raise ValueError(f"{prefix}.jump must be true or false, got {self.jump!r}")
        if not self.jump:
            require_positive(f"{prefix}.speed_mps", self.speed_mps)
            _require_pioneer_speed(f"{prefix}.speed_mps", self.speed_mps)


def _require_pioneer_speed(name: str, speed_mps: float) -> None:
    if speed_mps > 1.2:
        raise ValueError(f"{name} must be <= 1.2 (a Pioneer 3DX), got {speed_mps!r}")


@dataclass
class TargetParams:
    """The target's placement and path.

    Attributes
    ----------
    initial_pose : [x (m), y (m), ψ (rad)] of the target frame T in W at t = 0.
    mast_height_m : height of marker_2's centre above the floor (m); marker_1
        is ``MARKER_SEPARATION_M`` above it.
    path : "static", "line", "arc" or "waypoints".
    speed_mps : cruise speed along the path (m/s).
    accel_mps2 : acceleration of the ramp from rest to the cruise speed (m/s²).
    start_time_s : time at which the target starts moving (s).
    turn_rate_radps : yaw rate at cruise speed on an "arc" (rad/s, + = left).
    turn_angle_rad : on an "arc", the heading change (rad, > 0) after which the
        target drives straight on; ``null`` (None): it keeps turning.
    waypoints : the points of a "waypoints" path (:class:`Waypoint`), visited
        from ``start_time_s`` (none: the target stands); ``speed_mps``,
        ``accel_mps2`` and the turn do not apply to it.
    markers : the markers on the mast, a tagged variant: ``spheres`` (the paper's, the
        default), ``!Apriltag {family, ids, size_m}`` or ``!Aruco {dictionary, ids,
        size_m}`` (:mod:`~mmvs_drake.vision.markers`).
    """

    initial_pose: list[float] = field(default_factory=lambda: [1.5, 0.0, 0.0])
    mast_height_m: float = 0.35
    path: str = "line"
    speed_mps: float = 0.15
    accel_mps2: float = 0.1
    start_time_s: float = 0.0
    turn_rate_radps: float = 0.0
    turn_angle_rad: Optional[float] = None
    waypoints: list[Waypoint] = field(default_factory=list)
    markers: Union[SphereMarkers, AprilTagMarkers, ArucoMarkers] = field(
        default_factory=SphereMarkers
    )

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "target") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_size(f"{prefix}.initial_pose", self.initial_pose, 3)
        require_positive(f"{prefix}.mast_height_m", self.mast_height_m)
        require_in(f"{prefix}.path", self.path, PATHS)
        require_nonnegative(f"{prefix}.speed_mps", self.speed_mps)
        _require_pioneer_speed(f"{prefix}.speed_mps", self.speed_mps)
        require_positive(f"{prefix}.accel_mps2", self.accel_mps2)
        require_nonnegative(f"{prefix}.start_time_s", self.start_time_s)
        if not np.isfinite(self.turn_rate_radps):
            raise ValueError(f"{prefix}.turn_rate_radps must be finite")
        if self.turn_angle_rad is not None:
            require_positive(f"{prefix}.turn_angle_rad", self.turn_angle_rad)
        for i, waypoint in enumerate(self.waypoints):
            waypoint.validate(f"{prefix}.waypoints[{i}]")
        validate_markers(self.markers, f"{prefix}.markers")


def max_acceleration_mps2(params: TargetParams) -> float:
    """The largest acceleration (m/s²) of the target's model: its speed ramp's
    ``accel_mps2``, with, on an arc, the centripetal ``speed_mps·|turn_rate_radps|`` at the
    ramp's end. A ``waypoints`` path changes speed in steps, beyond any model; it keeps
    ``accel_mps2``."""
    centripetal = abs(params.speed_mps * params.turn_rate_radps) if params.path == "arc" else 0.0
    return math.hypot(params.accel_mps2, centripetal)


def path_distance(t: float, params: TargetParams) -> tuple[float, float]:
    """Arc length s (m) travelled and speed ṡ (m/s) at time t (s)."""
    tau = max(t - params.start_time_s, 0.0)
    if params.path == "static" or params.speed_mps == 0.0:
        return 0.0, 0.0
    t_ramp = params.speed_mps / params.accel_mps2
    if tau <= t_ramp:
        return 0.5 * params.accel_mps2 * tau**2, params.accel_mps2 * tau
    s_ramp = 0.5 * params.speed_mps * t_ramp
    return s_ramp + params.speed_mps * (tau - t_ramp), params.speed_mps


def waypoint_legs(params: TargetParams) -> list[tuple[float, float, np.ndarray, np.ndarray]]:
    """The legs ``(t_start, t_end, p_start, p_end)`` (s, s, W xy m, W xy m) of a waypoints path.

    Each waypoint gives a drive (``t_end > t_start`` at its speed; a jump has
    ``t_end = t_start``) followed, if ``wait_s`` > 0, by a stand (``p_start = p_end``).
    """
    x0, y0, psi0 = (float(c) for c in params.initial_pose)
    c, s = np.cos(psi0), np.sin(psi0)
    p, t = np.array([x0, y0]), float(params.start_time_s)
    legs = []
    for w in params.waypoints:
        q = np.array([x0 + c * w.x - s * w.y, y0 + s * w.x + c * w.y])
        duration = 0.0 if w.jump else float(np.linalg.norm(q - p)) / w.speed_mps
        legs.append((t, t + duration, p, q))
        t, p = t + duration, q
        if w.wait_s > 0:
            legs.append((t, t + w.wait_s, p, p))
            t += w.wait_s
    return legs


def waypoint_state(t: float, params: TargetParams) -> tuple[np.ndarray, np.ndarray]:
    """Pose [x, y, ψ] and velocity [ẋ, ẏ, ψ̇] at t (s) on a ``waypoints`` path.

    Between waypoints the target drives straight at constant speed with its
    heading along the leg; standing (before ``start_time_s``, at a wait, after
    the last point) or after a jump it keeps the heading of its last drive
    (initially ``initial_pose[2]``). A jump takes effect at its instant: at the
    jump's time the target is already at the new point.
    """
    x0, y0, psi = (float(c) for c in params.initial_pose)
    p = np.array([x0, y0])
    for t0, t1, a, b in waypoint_legs(params):
        if t < t0:
            break
        if t1 > t0 and not np.array_equal(a, b):
            psi = float(np.arctan2(b[1] - a[1], b[0] - a[0]))
            if t < t1:
                speed = float(np.linalg.norm(b - a)) / (t1 - t0)
                direction = np.array([np.cos(psi), np.sin(psi)])
                p = a + speed * (t - t0) * direction
                return np.array([*p, psi]), np.array([*(speed * direction), 0.0])
        p = b
    return np.array([*p, psi]), np.zeros(3)


def target_state(t: float, params: TargetParams) -> tuple[np.ndarray, np.ndarray]:
    """Pose [x, y, ψ] (m, m, rad) and velocity [ẋ, ẏ, ψ̇] of the target frame T at t (s)."""
    if params.path == "waypoints":
        return waypoint_state(t, params)
    x0, y0, psi0 = (float(c) for c in params.initial_pose)
    s, s_dot = path_distance(t, params)
    kappa = 0.0
    if params.path == "arc" and params.speed_mps > 0:
        kappa = params.turn_rate_radps / params.speed_mps
    if abs(kappa) < 1e-12:
        pose = np.array([x0 + s * math.cos(psi0), y0 + s * math.sin(psi0), psi0])
        return pose, np.array([s_dot * math.cos(psi0), s_dot * math.sin(psi0), 0.0])
    s_arc = s
    if params.turn_angle_rad is not None:
        s_arc = min(s, params.turn_angle_rad / abs(kappa))
    psi = psi0 + kappa * s_arc
    straight = s - s_arc
    pose = np.array(
        [
            x0 + (math.sin(psi) - math.sin(psi0)) / kappa + straight * math.cos(psi),
            y0 - (math.cos(psi) - math.cos(psi0)) / kappa + straight * math.sin(psi),
            psi,
        ]
    )
    yaw_rate = kappa * s_dot if straight == 0.0 else 0.0
    velocity = np.array([s_dot * math.cos(psi), s_dot * math.sin(psi), yaw_rate])
    return pose, velocity


def marker_positions(pose: np.ndarray, mast_height_m: float) -> np.ndarray:
    """World positions (2×3, m) of marker 1 (upper) and marker 2 on the target's mast."""
    x, y = pose[0], pose[1]
    return np.array(
        [[x, y, mast_height_m + MARKER_SEPARATION_M], [x, y, mast_height_m]], dtype=float
    )


class TargetMotion(LeafSystem):
    """Ground-truth motion of the target, from :func:`target_state` (no state).

    Output ports
    ------------
    target_positions : (4) [x, y, ψ, mast_height] for the target's kinematic plant.
    p_WM : (6) world positions of marker 1 then marker 2 (m).
    v_W : (3) translational velocity of the target (and of both markers) in W (m/s).
    tag_corners_W : (24) world positions of the tags' corners (m), marker 1 first
        (``markers.tag_corners_W``; tags only).
    """

    def __init__(self, params: TargetParams) -> None:
        super().__init__()
        params.validate()
        self._params = params
        self.DeclareVectorOutputPort("target_positions", 4, self._calc_positions)
        self.DeclareVectorOutputPort("p_WM", 6, self._calc_p_WM)
        self.DeclareVectorOutputPort("v_W", 3, self._calc_v_W)
        if is_tag(params.markers):
            self.DeclareVectorOutputPort("tag_corners_W", 24, self._calc_corners)

    def _calc_corners(self, context: Context, output: BasicVector) -> None:
        pose, _ = target_state(context.get_time(), self._params)
        centres = marker_positions(pose, self._params.mast_height_m)
        corners = tag_corners_W(centres, pose[2], self._params.markers.size_m)
        output.SetFromVector(corners.reshape(-1))

    def _calc_positions(self, context: Context, output: BasicVector) -> None:
        pose, _ = target_state(context.get_time(), self._params)
        output.SetFromVector(np.array([*pose.tolist(), self._params.mast_height_m]))

    def _calc_p_WM(self, context: Context, output: BasicVector) -> None:
        pose, _ = target_state(context.get_time(), self._params)
        output.SetFromVector(marker_positions(pose, self._params.mast_height_m).reshape(-1))

    def _calc_v_W(self, context: Context, output: BasicVector) -> None:
        _, velocity = target_state(context.get_time(), self._params)
        output.SetFromVector([velocity[0], velocity[1], 0.0])
