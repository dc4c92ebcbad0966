"""Kinematics of the mobile manipulator from its MultibodyPlant.

``RobotKinematics`` keeps a private, continuous MultibodyPlant of the robot
model (no SceneGraph) and evaluates the camera pose ``X_WC(q)``, the camera
Jacobian ``J_g(q)`` of eq. (1) and the arm's manipulability (eq. 10).

``q = [x, y, ψ, θ1, θ2, θ3]`` and ``v = [u, ω, θ̇1, θ̇2, θ̇3]``. The plant's own
generalized velocities are ``v_plant = [ẋ, ẏ, ψ̇, θ̇1, θ̇2, θ̇3]``; the
nonholonomic (unicycle) constraint of the platform gives
``v_plant = N(q) v`` with ``ẋ = u cos ψ``, ``ẏ = u sin ψ``, ``ψ̇ = ω``.

:meth:`RobotKinematics.camera_kinematics` is the loop's fast path: the pose,
``J_g`` and the arm's manipulability from one setting of the plant's
positions, N(q) applied by its two non-trivial columns, and w as ``|det|`` of
the 3×3 arm block (tested equal to the three separate methods).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from pydrake.math import RigidTransform
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable
from scipy.optimize import minimize

from mmvs_drake.robot.dimensions import NUM_Q
from mmvs_drake.robot.models import CAMERA_FRAME, add_mobile_manipulator


def nonholonomic_map(q: np.ndarray) -> np.ndarray:
    """N(q) (6×5) with ``v_plant = N(q) v`` for the unicycle platform and the arm."""
    psi = float(q[2])
    n = np.zeros((6, 5))
    n[0, 0] = np.cos(psi)
    n[1, 0] = np.sin(psi)
    n[2, 1] = 1.0
    n[3:, 2:] = np.eye(3)
    return n


def q_dot(q: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Time derivative of q (6) for the velocity v (5): ``q̇ = N(q) v``."""
    return nonholonomic_map(q) @ np.asarray(v, dtype=float)


@dataclass(frozen=True)
class CameraKinematics:
    """The camera's pose and Jacobian at one configuration q.

    Attributes
    ----------
    R_WC : (3, 3) rotation of the camera frame C in W.
    p_WC : (3,) position of C's origin in W (m).
    J_g : (6, 5) ``[v_WC; w_WC]`` (W) per ``v = [u, ω, θ̇1, θ̇2, θ̇3]``, as
        :meth:`RobotKinematics.camera_jacobian`.
    """

    R_WC: np.ndarray
    p_WC: np.ndarray
    J_g: np.ndarray

    @property
    def arm_manipulability(self) -> float:
        """The arm's w (eq. 10), as :meth:`RobotKinematics.arm_manipulability`.

        ``J_g[:3, 2:]`` is the arm's position Jacobian rotated by the platform's
        yaw, and for a square J, sqrt(det(J Jᵀ)) = |det J|, which no rotation changes
        (expanded along its first row).
        """
        (a, b, c), (d, e, f), (g, h, i) = self.J_g[:3, 2:].tolist()
        return abs(a * (e * i - f * h) - b * (d * i - f * g) + c * (d * h - e * g))


class RobotKinematics:
    """Camera pose, camera Jacobian and manipulability of the mobile manipulator.

    Examples
    --------
    >>> kin = RobotKinematics()
    >>> J_g = kin.camera_jacobian(np.zeros(6))   # 6×5, [linear; angular] in W
    """

    def __init__(self) -> None:
        plant = MultibodyPlant(0.0)
        self._instance = add_mobile_manipulator(plant)
        plant.Finalize()
        self._plant = plant
        self._context = plant.CreateDefaultContext()
        self._camera = plant.GetFrameByName(CAMERA_FRAME, self._instance)
        self._camera_link = plant.GetBodyByName("camera_link", self._instance)
        self._origin = np.zeros(3)  # the point of C whose velocity J_g gives
        joints = [plant.GetJointByName(n, self._instance) for n in ("theta1", "theta2", "theta3")]
        self.joint_lower_limits = np.array([j.position_lower_limits()[0] for j in joints])
        self.joint_upper_limits = np.array([j.position_upper_limits()[0] for j in joints])
        self.joint_velocity_limits = np.array([j.velocity_upper_limits()[0] for j in joints])

    @property
    def plant(self) -> MultibodyPlant:
        """The private MultibodyPlant (positions in the order of ``q``)."""
        return self._plant

    def _set_q(self, q: np.ndarray) -> None:
        q = np.asarray(q, dtype=float).reshape(-1)
        if q.size != NUM_Q:
            raise ValueError(f"q must have {NUM_Q} entries, got {q.size}")
        self._plant.SetPositions(self._context, q)

    def X_WC(self, q: np.ndarray) -> RigidTransform:
        """Pose of the camera frame C in the world W at configuration q."""
        self._set_q(q)
        return self._camera.CalcPoseInWorld(self._context)

    def camera_jacobian(self, q: np.ndarray) -> np.ndarray:
        """J_g(q) (6×5): camera spatial velocity ``[v_WC; w_WC]`` = J_g v.

        The rows are in the paper's order **[linear; angular]** (not Drake's
        [angular; linear]), both expressed in W; v_WC is the velocity of C's
        origin. The columns are for ``v = [u, ω, θ̇1, θ̇2, θ̇3]``: Drake's
        Jacobian with respect to the plant's velocities, composed with the
        nonholonomic map N(q).
        """
        self._set_q(q)
        world = self._plant.world_frame()
        J_drake = self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._camera, [0, 0, 0], world, world
        )
        J_lin_ang = np.vstack([J_drake[3:], J_drake[:3]])
        return J_lin_ang @ nonholonomic_map(q)

    def camera_kinematics(self, q: np.ndarray) -> CameraKinematics:
        """Pose, ``J_g`` and (through it) the arm's manipulability at q, computed once.

        The same values as :meth:`X_WC`, :meth:`camera_jacobian` and
        :meth:`arm_manipulability`, from one ``SetPositions``: the first column of
        ``J_g`` is the plant's ``ẋ`` and ``ẏ`` columns weighted by cos ψ and sin ψ
        (N(q)), the others are the plant's own.
        """
        self._set_q(q)
        world = self._plant.world_frame()
        X_WC = self._camera.CalcPoseInWorld(self._context)
        J_drake = self._plant.CalcJacobianSpatialVelocity(
            self._context, JacobianWrtVariable.kV, self._camera, self._origin, world, world
        )
        J = np.vstack([J_drake[3:], J_drake[:3]])  # [linear; angular], plant velocities
        psi = float(q[2])
        J[:, 1] = J[:, 0] * math.cos(psi) + J[:, 1] * math.sin(psi)  # u drives ẋ and ẏ
        return CameraKinematics(X_WC.rotation().matrix(), X_WC.translation(), J[:, 1:])

    def arm_position_jacobian(self, theta: np.ndarray) -> np.ndarray:
        """3×3 Jacobian of the camera origin's position in the platform frame w.r.t. θ̇."""
        q = np.concatenate([[0.0, 0.0, 0.0], np.asarray(theta, dtype=float).reshape(3)])
        return self.camera_jacobian(q)[:3, 2:]

    def arm_manipulability(self, theta: np.ndarray) -> float:
        """Yoshikawa's measure w = sqrt(det(J Jᵀ)) (eq. 10) of the arm.

        J is the 3×3 Jacobian of the camera position with respect to the arm's
        joint rates (the arm's translational manipulability); it does not
        depend on θ1.
        """
        J = self.arm_position_jacobian(theta)
        return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))

    def optimal_arm_angles(self, theta1: float = 0.0) -> np.ndarray:
        """θd = argmax w(θ) within the joint limits, found numerically.

        w does not depend on θ1 (a rotation about the vertical axis), so θ1d is
        the given ``theta1`` (0, as the paper's). Several starts guard against
        the mirror branch (θ3 > 0, elbow down); the best maximum is returned.
        For our arm (shoulder-elbow 0.20 m, elbow-camera 0.20 m, both pitch
        angles elevations) this gives θd ≈ [0, 0.6155, −1.2310] rad, close to
        the paper's [0, 0.6065, −1.2346] for the Cyton.
        """
        lower, upper = self.joint_lower_limits[1:], self.joint_upper_limits[1:]

        def cost(x: np.ndarray) -> float:
            return -self.arm_manipulability(np.array([theta1, x[0], x[1]]))

        best = None
        for start in ([0.5, -1.0], [1.0, -1.5], [0.2, -0.5], [-0.5, -1.2]):
            res = minimize(
                cost, start, method="L-BFGS-B", bounds=list(zip(lower, upper, strict=True))
            )
            if best is None or res.fun < best.fun:
                best = res
        return np.array([theta1, best.x[0], best.x[1]])
