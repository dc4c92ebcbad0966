"""Kinematics of a mobile manipulator from its MultibodyPlant.

``RobotKinematics(robot)`` keeps a private, continuous MultibodyPlant of the robot's model
(no SceneGraph) and evaluates the camera pose ``X_WC(q)``, the camera Jacobian ``J_g(q)``
of eq. (1) (rows [linear; angular], in W) and the arm's manipulability (eq. 10).
``q = [x, y, ψ, θ1 … θn]``; v is the robot's, ``[u, ω, θ̇1 … θ̇n]`` (differential) or
``[u, v_y, ω, θ̇1 … θ̇n]`` (omnidirectional; u, v_y in P), and the plant's
``v_plant = [ẋ, ẏ, ψ̇, θ̇1 … θ̇n] = N(q) v``
(:meth:`~mmvs_drake.robot.description.Robot.platform_map`).
:meth:`RobotKinematics.camera_kinematics` computes the pose, ``J_g`` and the
manipulability from one setting of the plant's positions, for the loop.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.models import add_mobile_manipulator, check_robot_positions


def q_dot(q: np.ndarray, v: np.ndarray, robot: Robot) -> np.ndarray:
    """Time derivative of q (num_q) for the velocity v (num_v): ``q̇ = N(q) v``."""
    return robot.platform_map(q) @ np.asarray(v, dtype=float)


def manipulability_of(J: np.ndarray) -> float:
    """Yoshikawa's w of a 3×n position Jacobian: sqrt(det(J Jᵀ)) for n ≥ 3, and
    sqrt(det(Jᵀ J)) (the volume of the n columns) for an arm of fewer joints."""
    J = np.asarray(J, dtype=float)
    G = J @ J.T if J.shape[1] >= 3 else J.T @ J
    return float(np.sqrt(max(np.linalg.det(G), 0.0)))


#: The rows of Drake's [angular; linear] spatial-velocity Jacobian in the paper's order.
_LINEAR_ANGULAR = np.array([3, 4, 5, 0, 1, 2])


@dataclass(frozen=True)
class CameraKinematics:
    """The camera's pose and Jacobian at one configuration q.

    Attributes
    ----------
    R_WC : (3, 3) rotation of the camera frame C in W.
    p_WC : (3,) position of C's origin in W (m).
    J_g : (6, num_v) ``[v_WC; w_WC]`` (W) per entry of the robot's v, as
        :meth:`RobotKinematics.camera_jacobian`.
    num_platform_v : the platform's columns of J_g (2 or 3); the arm's follow.
    """

    R_WC: np.ndarray
    p_WC: np.ndarray
    J_g: np.ndarray
    num_platform_v: int = 2

    @property
    def arm_manipulability(self) -> float:
        """The arm's w (eq. 10), as :meth:`RobotKinematics.arm_manipulability`.

        ``J_g[:3, p:]`` is the arm's position Jacobian rotated by the platform's
        yaw, which changes neither det(J Jᵀ) nor det(Jᵀ J). For 3 joints
        sqrt(det(J Jᵀ)) = |det J|, expanded along its first row.
        """
        arm = self.J_g[:3, self.num_platform_v :]
        if arm.shape[1] != 3:
            return manipulability_of(arm)
        (a, b, c), (d, e, f), (g, h, i) = arm.tolist()
        return abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g))


class RobotKinematics:
    """Camera pose, camera Jacobian and manipulability of a mobile manipulator.

    Parameters
    ----------
    robot : the :class:`~mmvs_drake.robot.description.Robot`.

    Examples
    --------
    >>> kin = RobotKinematics(load_robot("pioneer_cyton"))
    >>> J_g = kin.camera_jacobian(np.zeros(6))   # 6×5, [linear; angular] in W
    """

    def __init__(self, robot: Robot) -> None:
        self.robot = robot
        plant = MultibodyPlant(0.0)
        self._instance = add_mobile_manipulator(plant, robot)
        plant.Finalize()
        check_robot_positions(plant, self._instance, robot)
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        description = robot.description
        self._camera = plant.GetFrameByName(description.camera_frame, self._instance)
        self._origin = np.zeros(3)  # the point of C whose velocity J_g gives
        self._p = robot.num_platform_v
        joints = [plant.GetJointByName(n, self._instance) for n in robot.arm_joints]
        self.joint_lower_limits = np.array([j.position_lower_limits()[0] for j in joints])
        self.joint_upper_limits = np.array([j.position_upper_limits()[0] for j in joints])
        self.joint_velocity_limits = np.array([j.velocity_upper_limits()[0] for j in joints])

    @property
    def plant(self) -> MultibodyPlant:
        """The private MultibodyPlant (positions in the order of ``q``)."""
        return self._plant

    def _set_q(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != self.robot.num_q:
            raise ValueError(
                f"q must have {self.robot.num_q} entries for the robot {self.robot.name!r}, "
                f"got {q.size}"
            )
        self._plant.SetPositions(self._context, q)

    def X_WC(self, q: np.ndarray) -> RigidTransform:
        """Pose of the camera frame C in the world W at configuration q."""
        self._set_q(q)
        return self._camera.CalcPoseInWorld(self._context)

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_g(q) (6×num_v): camera spatial velocity ``[v_WC; w_WC]`` = J_g v.

        The rows are in the paper's order **[linear; angular]** (not Drake's
        [angular; linear]), both expressed in W; v_WC is the velocity of C's
        origin. The columns are for the robot's v: Drake's Jacobian with respect
        to the plant's velocities, composed with the platform map N(q).
        """
        self._set_q(q)
        world = self._plant.world_frame()
        J_drake = self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._camera, [0, 0, 0], world, world
        )
        J_lin_ang = np.vstack([J_drake[3:], J_drake[:3]])
        return J_lin_ang @ self.robot.platform_map(q)

    def camera_kinematics(self, q: np.ndarray) -> CameraKinematics:
        """Pose, ``J_g`` and (through it) the arm's manipulability at q, computed once.

        The same values as :meth:`X_WC`, :meth:`camera_jacobian` and
        :meth:`arm_manipulability`, from one ``SetPositions``: the platform's columns
        of ``J_g`` are the plant's ``ẋ`` and ``ẏ`` columns weighted by cos ψ and sin ψ
        (N(q)), the others are the plant's own.
        """
        self._set_q(q)
        world = self._plant.world_frame()
        X_WC = self._camera.CalcPoseInWorld(self._context)
        J_drake = self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._camera, self._origin, world, world
        )
        J = J_drake[_LINEAR_ANGULAR]  # [linear; angular], plant velocities (a copy)
        c, s = math.cos(float(q[2])), math.sin(float(q[2]))
        if self._p == 2:  # unicycle: u drives ẋ and ẏ; ω is ψ̇
            J[:, 1] = J[:, 0] * c + J[:, 1] * s
            J_g = J[:, 1:]
        else:  # holonomic: [u, v_y] rotated by ψ; ω is ψ̇
            x, y = J[:, 0].copy(), J[:, 1].copy()
            J[:, 0], J[:, 1] = x * c + y * s, -x * s + y * c
            J_g = J
        return CameraKinematics(X_WC.rotation().matrix(), X_WC.translation(), J_g, self._p)

    def arm_position_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """3×n Jacobian of the camera origin's position in the platform frame w.r.t. θ̇."""
        theta = np.asarray(theta, dtype=float).reshape(self.robot.num_arm_joints)
        q = np.concatenate([[0.0, 0.0, 0.0], theta])
        return self.camera_jacobian(q)[:3, self._p :]

    def arm_manipulability(self, theta: np.ndarray) -> float:
        """Yoshikawa's measure w (eq. 10) of the arm (:func:`manipulability_of`).

        J is the 3×n Jacobian of the camera position with respect to the arm's
        joint rates (the arm's translational manipulability); with a first joint
        about the vertical axis it does not depend on θ1.
        """
        return manipulability_of(self.arm_position_jacobian(theta))

    @property
    def manipulability_scales(self) -> np.ndarray:
        """Per-joint scales s (n) of :meth:`scaled_arm_manipulability`: each joint's velocity
        limit (m/s or rad/s), so that column j of J·diag(s) is the camera's velocity (m/s)
        at joint j's full speed, whatever its unit."""
        return self.joint_velocity_limits.copy()

    def scaled_arm_manipulability(self, theta: np.ndarray) -> float:
        """w of J·diag(s) (:meth:`manipulability_scales`): the volume (m³/s³) of the camera
        velocities the joints reach at their speed limits. It mixes prismatic (m) and
        revolute (rad) joints in one unit; for an arm of equal limits it is w times a
        constant, with the same maximum."""
        return manipulability_of(self.arm_position_jacobian(theta) * self.manipulability_scales)

    def optimal_arm_angles(self, theta1: float = 0.0) -> np.ndarray:
        """θd (n; rad, m) = argmax of the scaled w (:meth:`scaled_arm_manipulability`) within
        the joint limits, the camera looking at the workspace, found numerically.

        θ1 is held at ``theta1`` (w does not depend on a first joint about the vertical).
        The other joints are searched by L-BFGS-B from the home pose and a seeded set of
        starts; a pull to the home pose of 1e-4 per unit² (against w relative to the home
        pose's) picks the nearest of equal maxima, and a penalty keeps the optical axis
        within :data:`LOOK_ELEVATION_LIMIT_RAD` of the horizontal and ahead
        (:func:`looks_at_workspace`). Values for the shipped robots:
        docs/paper.md#theta-d-robots.
        """
        return optimal_arm_angles(self.robot, theta1, self)

    def _search_arm_angles(self, theta1: float) -> np.ndarray:
        from scipy.optimize import minimize  # here: a run without this search does not load it

        lower, upper = self.joint_lower_limits[1:], self.joint_upper_limits[1:]
        n = self.robot.num_arm_joints
        if n == 1:
            return np.array([theta1])

        home = np.clip(
            np.asarray(self.robot.description.home_arm_angles[1:], dtype=float), lower, upper
        )
        scale = max(self.scaled_arm_manipulability(np.concatenate([[theta1], home])), 1e-9)

        def cost(x: np.ndarray) -> float:
            # w relative to the home pose's, and a small pull to the home pose, which picks
            # among equal maxima the nearest to home (a wrist's roll does not change w).
            theta = np.concatenate([[theta1], x])
            w = self.scaled_arm_manipulability(theta) / scale
            return -w + 1e-4 * float(np.sum((x - home) ** 2)) + self._look_penalty(theta)

        rng = np.random.default_rng(0)
        span_lo, span_hi = np.maximum(lower, -np.pi), np.minimum(upper, np.pi)
        starts = [home] + [rng.uniform(span_lo, span_hi) for _ in range(4 + 2 * n)]
        if n == 3:  # the paper's arm: the elbow-up starts of the original search
            starts += [np.array(x) for x in ([0.5, -1.0], [1.0, -1.5], [0.2, -0.5], [-0.5, -1.2])]
        best = None
        for start in starts:
            res = minimize(
                cost, start, method="L-BFGS-B", bounds=list(zip(lower, upper, strict=True))
            )
            if best is None or res.fun < best.fun - 1e-12:
                best = res
        return np.concatenate([[theta1], best.x])

    def _look_penalty(self, theta: np.ndarray) -> float:
        """10 per rad² of the optical axis beyond the elevation or heading limit (0 when
        the camera looks at the workspace, :func:`looks_at_workspace`)."""
        elevation, heading = look_direction(
            self.X_WC(np.concatenate([[0.0, 0.0, 0.0], theta])).rotation().matrix()
        )
        over = max(abs(elevation) - LOOK_ELEVATION_LIMIT_RAD, 0.0)
        behind = max(abs(heading) - LOOK_HEADING_LIMIT_RAD, 0.0)
        return 10.0 * (over**2 + behind**2)


#: The camera looks at the workspace, not at the floor or the sky: its optical axis within
#: this elevation (rad) of the horizontal (docs/paper.md#theta-d-robots) ...
LOOK_ELEVATION_LIMIT_RAD = math.radians(45.0)
#: ... and within this bearing (rad) of the platform's forward axis.
LOOK_HEADING_LIMIT_RAD = math.radians(45.0)


def look_direction(R_WC: np.ndarray, psi: float = 0.0) -> tuple[float, float]:
    """(elevation, heading) in rad of the camera's optical axis (+z of C): its angle above
    the horizontal, and its bearing from the platform's +x (yaw ``psi``), left positive."""
    z = np.asarray(R_WC, dtype=float)[:, 2]
    elevation = math.asin(float(np.clip(z[2], -1.0, 1.0)))
    heading = math.atan2(float(z[1]), float(z[0])) - psi
    return elevation, math.atan2(math.sin(heading), math.cos(heading))


def looks_at_workspace(R_WC: np.ndarray, psi: float = 0.0) -> bool:
    """True if the optical axis is within :data:`LOOK_ELEVATION_LIMIT_RAD` of the
    horizontal and :data:`LOOK_HEADING_LIMIT_RAD` of the platform's forward axis."""
    elevation, heading = look_direction(R_WC, psi)
    return (
        abs(elevation) <= LOOK_ELEVATION_LIMIT_RAD + 1e-9
        and abs(heading) <= LOOK_HEADING_LIMIT_RAD + 1e-9
    )


_THETA_D_CACHE: dict[tuple[str, float], np.ndarray] = {}


def optimal_arm_angles(
    robot: Robot, theta1: float = 0.0, kinematics: RobotKinematics | None = None
) -> np.ndarray:
    """θd (n, rad) of ``robot`` (:meth:`RobotKinematics.optimal_arm_angles`), searched once
    per process and cached; ``kinematics`` (else new ones) serve only that search."""
    key = (robot.name, float(theta1))
    if key not in _THETA_D_CACHE:
        kin = kinematics if kinematics is not None else RobotKinematics(robot)
        _THETA_D_CACHE[key] = kin._search_arm_angles(float(theta1))
    return _THETA_D_CACHE[key].copy()
