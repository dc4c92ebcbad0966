"""The target's motion on the floor: a Pioneer 3DX-like platform following a path.

The paper gives neither the target's path nor its speed; we keep it to a few
tenths of m/s at most (docs/paper.md#our-choices). A path is data of the
scenario: a start pose, a speed profile that ramps up with constant acceleration from rest at
``start_time_s`` to ``speed_mps``, and a shape, ``static``, ``line`` or
``arc`` (constant curvature ``turn_rate_radps / speed_mps``, optionally only
until the heading has turned by ``turn_angle_rad``, then straight on: a
corner). The target's heading follows its velocity, as a nonholonomic
platform's does.

The mathematics is :func:`target_state`; :class:`TargetMotion` is its Drake
adapter, which also feeds the target's kinematic MultibodyPlant (positions
``[x, y, ψ, mast_height]``) so that SceneGraph, Meshcat and the rendered
camera see it.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mmvs_drake.checks import require_in, require_nonnegative, require_positive, require_size
from mmvs_drake.robot.models import MARKER_SEPARATION_M

PATHS = ("static", "line", "arc")


@dataclass
class TargetParams:
    """The target's placement and path.

    Attributes
    ----------
    initial_pose : [x (m), y (m), ψ (rad)] of the target frame T in W at t = 0.
    mast_height_m : height of marker_2's centre above the floor (m); marker_1
        is ``MARKER_SEPARATION_M`` above it.
    path : "static", "line" or "arc".
    speed_mps : cruise speed along the path (m/s).
    accel_mps2 : acceleration of the ramp from rest to the cruise speed (m/s²).
    start_time_s : time at which the target starts moving (s).
    turn_rate_radps : yaw rate at cruise speed on an "arc" (rad/s, + = left).
    turn_angle_rad : on an "arc", the heading change (rad, > 0) after which the
        target drives straight on; ``null`` (None): it keeps turning.
    """

    initial_pose: list[float] = field(default_factory=lambda: [1.5, 0.0, 0.0])
    mast_height_m: float = 0.35
    path: str = "line"
    speed_mps: float = 0.15
    accel_mps2: float = 0.1
    start_time_s: float = 0.0
    turn_rate_radps: float = 0.0
    turn_angle_rad: Optional[float] = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "target") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_size(f"{prefix}.initial_pose", self.initial_pose, 3)
        require_positive(f"{prefix}.mast_height_m", self.mast_height_m)
        require_in(f"{prefix}.path", self.path, PATHS)
        require_nonnegative(f"{prefix}.speed_mps", self.speed_mps)
        if self.speed_mps > 1.2:
            raise ValueError(
                f"{prefix}.speed_mps must be <= 1.2 (a Pioneer 3DX), got {self.speed_mps!r}"
            )
        require_positive(f"{prefix}.accel_mps2", self.accel_mps2)
        require_nonnegative(f"{prefix}.start_time_s", self.start_time_s)
        if not np.isfinite(self.turn_rate_radps):
            raise ValueError(f"{prefix}.turn_rate_radps must be finite")
        if self.turn_angle_rad is not None:
            require_positive(f"{prefix}.turn_angle_rad", self.turn_angle_rad)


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


def target_state(t: float, params: TargetParams) -> tuple[np.ndarray, np.ndarray]:
    """Pose [x, y, ψ] (m, m, rad) and velocity [ẋ, ẏ, ψ̇] of the target frame T at t (s)."""
    x0, y0, psi0 = (float(c) for c in params.initial_pose)
    s, s_dot = path_distance(t, params)
    kappa = 0.0
    if params.path == "arc" and params.speed_mps > 0:
        kappa = params.turn_rate_radps / params.speed_mps
    if abs(kappa) < 1e-12:
        pose = np.array([x0 + s * np.cos(psi0), y0 + s * np.sin(psi0), psi0])
        return pose, np.array([s_dot * np.cos(psi0), s_dot * np.sin(psi0), 0.0])
    s_arc = s
    if params.turn_angle_rad is not None:
        s_arc = min(s, params.turn_angle_rad / abs(kappa))
    psi = psi0 + kappa * s_arc
    straight = s - s_arc
    pose = np.array(
        [
            x0 + (np.sin(psi) - np.sin(psi0)) / kappa + straight * np.cos(psi),
            y0 - (np.cos(psi) - np.cos(psi0)) / kappa + straight * np.sin(psi),
            psi,
        ]
    )
    yaw_rate = kappa * s_dot if straight == 0.0 else 0.0
    velocity = np.array([s_dot * np.cos(psi), s_dot * np.sin(psi), yaw_rate])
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
    """

    def __init__(self, params: TargetParams) -> None:
        super().__init__()
        params.validate()
        self._params = params
        self.DeclareVectorOutputPort("target_positions", 4, self._calc_positions)
        self.DeclareVectorOutputPort("p_WM", 6, self._calc_p_WM)
        self.DeclareVectorOutputPort("v_W", 3, self._calc_v_W)

    def _calc_positions(self, context: Context, output: BasicVector) -> None:
        pose, _ = target_state(context.get_time(), self._params)
        output.SetFromVector(np.append(pose, self._params.mast_height_m))

    def _calc_p_WM(self, context: Context, output: BasicVector) -> None:
        pose, _ = target_state(context.get_time(), self._params)
        output.SetFromVector(marker_positions(pose, self._params.mast_height_m).reshape(-1))

    def _calc_v_W(self, context: Context, output: BasicVector) -> None:
        _, velocity = target_state(context.get_time(), self._params)
        output.SetFromVector([velocity[0], velocity[1], 0.0])
