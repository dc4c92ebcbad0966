"""Minimum-norm visual kinematic controller, eq. (9), with its null-space objectives.

The control law of the paper (§3.1)::

    v_c = J# (J_o ʷṗ + L_K tanh(L_K⁻¹ K ξ̃)) + (I − J# J) L_D tanh(L_D⁻¹ D v0)       (9)
    J#  = W⁻¹ Jᵀ (J W⁻¹ Jᵀ)⁻¹
    v0  = [−u_obs, ω_obs, k_v1 (θ1d − θ1), …, k_vn (θnd − θn)]

with ``J = J_I · blkdiag(ᶜR_w, ᶜR_w) · J_g`` (3×num_v, the rows of ξ = [u1, v1, v2]) and
the image motion of eq. (7), ``ξ̇ = J v − J_o ʷṗ``; with v = v_c the closed loop is (13),
``ξ̃̇ = −L_K tanh(L_K⁻¹ K ξ̃)``.

Conventions: K and L_K act on normalized coordinates ξ/f, so the law takes ``J/f``,
``J_o/f`` and ``ξ̃/f`` (docs/paper.md#normalized-gains and #kinematic-normalized); ports,
logs and plots are in pixels. ``J_g`` is [linear; angular] in W (columns in the order of
v), the image Jacobian acts on the camera's [v_C; w_C] expressed in C, and ᶜR_w = R_CW.

Beyond eq. (9):

- near a singularity J# is damped least squares, ``λ² = λ_max² (1 − (σ_m/ε)²)`` for
  σ_m < ε, σ_m the smallest singular value of ``J W^{-1/2}``
  (:func:`weighted_pseudoinverse`; docs/paper.md#damped-pseudoinverse);
- the command is scaled into the robot's velocity limits by one factor,
  ``s = min(1, min_i limit_i / |v_c,i|)``, which keeps its direction
  (:func:`bound_velocity`);
- with the features invalid the law runs for ``search_time_s`` on the virtual features
  of the estimator's prediction ʷp̂ (markers at ʷp̂ ± [0, 0, h/2],
  :func:`predicted_marker_points`, :func:`virtual_features`) with ʷṗ̂ as the target's
  velocity, then stops (v_c = 0); it stops at once without a finite ʷp̂ or with a
  predicted marker nearer than ``search_min_depth_m``. Valid features resume tracking;
- a target out of reach (the command bounded while the error stays large) stops the
  robot (:func:`out_of_reach_step`).

The block evaluates eq. (9) by one 3×3 solve (:func:`fast_command_from_valid_inputs`),
tested equal to the SVD form (:func:`compute_kinematic_command` without ``fast``) to
1e-9 (docs/paper.md#kinematic-solve).
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.

import functools
import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import (
    require_at_most,
    require_in,
    require_nonnegative,
    require_offset,
    require_positive,
    require_positive_diagonal,
    require_size,
)
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.kinematics import CameraKinematics
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.vision.projection import (
    FEATURE_INDICES,
    NUM_FEATURES,
    NUM_MARKERS,
    project,
    select_features,
    stack_image_jacobians,
    stack_target_jacobians,
    visual_jacobian,
)

#: θd of the paper (rad): the joint angles maximizing the paper's arm manipulability.
PAPER_THETA_D = (0.0, 0.6065, -1.2346)

#: The primary laws (``KinematicControllerParams.law``): eq. (9); eq. (9) without the
#: target-velocity feed-forward J_o ʷṗ̂; classic IBVS, J# K ξ̃ (no tanh, no feed-forward).
LAWS = ("paper", "no_feedforward", "ibvs")


# --------------------------------------------------------------------------------------------
# Functional core (plain numpy)
# --------------------------------------------------------------------------------------------


def _as_weight_matrix(W: np.ndarray, n: int) -> np.ndarray:
    """W as an n×n matrix; a 1-D W is the diagonal."""
    W = np.asarray(W, dtype=float)
    if W.ndim == 1:
        if W.size != n:
            raise ValueError(f"W must have {n} entries, got {W.size}")
        return np.diag(W)
    if W.shape != (n, n):
        raise ValueError(f"W must be {n}×{n}, got shape {W.shape}")
    return W


def _inverse_sqrt_spd(W: np.ndarray) -> np.ndarray:
    """W^{-1/2} of a symmetric positive definite matrix."""
    eigenvalues, vectors = np.linalg.eigh(0.5 * (W + W.T))
    if np.min(eigenvalues) <= 0:
        raise ValueError("W must be positive definite")
    return (vectors / np.sqrt(eigenvalues)) @ vectors.T


def dls_damping_squared(sigma_min: float, damping_threshold: float, damping: float) -> float:
    """λ² of the variable damping: ``λ_max² (1 − (σ_min/ε)²)`` below ε, else 0.

    Parameters
    ----------
    sigma_min : smallest singular value of ``J W^{-1/2}``.
    damping_threshold : ε (same units as σ_min); ε = 0 disables damping.
    damping : λ_max, the damping factor reached at σ_min = 0.
    """
    if damping_threshold <= 0 or sigma_min >= damping_threshold:
        return 0.0
    return float(damping**2 * (1.0 - (sigma_min / damping_threshold) ** 2))


def weighted_pseudoinverse(
    J: np.ndarray,
    W: np.ndarray,
    damping_threshold: float = 0.0,
    damping: float = 0.0,
) -> np.ndarray:
    """Weighted right pseudo-inverse J# = W⁻¹Jᵀ(JW⁻¹Jᵀ)⁻¹, damped near singularities.

    Parameters
    ----------
    J : (m, n) Jacobian, m ≤ n.
    W : (n,) diagonal or (n, n) symmetric positive definite weight.
    damping_threshold : ε; below it on σ_min(J W^{-1/2}) the damped least
        squares ``W⁻¹Jᵀ(JW⁻¹Jᵀ + λ²I)⁻¹`` with
        λ² = damping² (1 − (σ_min/ε)²) is used (docs/paper.md#damped-pseudoinverse).
    damping : λ_max (> 0 to keep J# finite at an exactly singular J).

    Returns
    -------
    (n, m) J#. Exactly singular directions with no damping get a zero gain
    (Moore–Penrose truncation) rather than an infinite one.
    """
    J = np.asarray(J, dtype=float)
    m, n = J.shape
    W_inv_sqrt = _inverse_sqrt_spd(_as_weight_matrix(W, n))
    J_w = J @ W_inv_sqrt
    U, s, Vt = np.linalg.svd(J_w, full_matrices=False)
    sigma_min = float(s[-1]) if m <= n else 0.0
    lam_sq = dls_damping_squared(sigma_min, damping_threshold, damping)
    denom = s**2 + lam_sq
    gains = np.divide(s, denom, out=np.zeros_like(s), where=denom > 0)
    J_w_pinv = (Vt.T * gains) @ U.T
    return W_inv_sqrt @ J_w_pinv


def primary_feature_rate(
    law: str,
    J_o: np.ndarray,
    p_dot_hat_W: np.ndarray,
    xi_tilde_n: np.ndarray,
    K: np.ndarray,
    L_K: np.ndarray,
) -> np.ndarray:
    """The image rate (m,) that J# turns into the primary command, by the primary ``law``.

    ``"paper"``: ``J_o ʷṗ + L_K tanh(L_K⁻¹ K ξ̃_n)`` (eq. 9); ``"no_feedforward"``:
    ``L_K tanh(L_K⁻¹ K ξ̃_n)``; ``"ibvs"``: ``K ξ̃_n`` (:data:`LAWS`). The only place where
    the law is chosen: both evaluations of eq. (9) call it.

    Parameters
    ----------
    law : one of :data:`LAWS`.
    J_o : (m, 3k) target Jacobian (normalized, the sign of eq. 7).
    p_dot_hat_W : (3k,) estimated marker velocities in W (m/s).
    xi_tilde_n : (m,) normalized feature error ξ̃/f.
    K, L_K : (m,) diagonals of the feature gain and its saturation (1/s).
    """
    K_xi = K * xi_tilde_n
    if law == "ibvs":
        return K_xi
    rate = L_K * np.tanh(K_xi / L_K)
    return J_o @ p_dot_hat_W + rate if law == "paper" else rate


def kinematic_control_law(
    J: np.ndarray,
    J_o: np.ndarray,
    p_dot_hat_W: np.ndarray,
    xi_tilde_n: np.ndarray,
    v0: np.ndarray,
    W: np.ndarray,
    K: np.ndarray,
    L_K: np.ndarray,
    D: np.ndarray,
    L_D: np.ndarray,
    damping_threshold: float = 0.0,
    damping: float = 0.0,
    law: str = "paper",
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Eq. (9): ``v_c = J#(J_o ʷṗ + L_K tanh(L_K⁻¹ K ξ̃)) + (I − J#J) L_D tanh(L_D⁻¹ D v0)``.

    All image quantities must be in the same units; this project passes the
    **normalized** ones (docs/paper.md#kinematic-normalized): ``J = J_pixel/f``,
    ``J_o = J_o_pixel/f``, ``xi_tilde_n = ξ̃_px/f``. Then the closed loop with
    v = v_c is ``ξ̃̇_n = −L_K tanh(L_K⁻¹ K ξ̃_n)`` (eq. 13).

    Parameters
    ----------
    J : (m, n) visual Jacobian (ξ̇_n per entry of v, n = num_v).
    J_o : (m, 3k) target Jacobian with the sign of eq. (7): ξ̇_n = J v − J_o ʷṗ.
    p_dot_hat_W : (3k,) estimated velocities of the k markers in W (m/s).
    xi_tilde_n : (m,) normalized feature error ξ̃/f = (ξd − ξ)/f.
    v0 : (n,) secondary velocity (see :func:`secondary_velocity`).
    W : (n,) diagonal or (n, n) weight of the minimum-norm solution.
    K, L_K : (m,) diagonals of the feature gain and its saturation (1/s, 1/s).
    D, L_D : (n,) diagonals of the secondary gain and its saturation.
    damping_threshold, damping : see :func:`weighted_pseudoinverse`.
    law : the primary law (:data:`LAWS`): the image rate of :func:`primary_feature_rate`
        replaces ``J_o ʷṗ + L_K tanh(L_K⁻¹ K ξ̃)`` (``"paper"``, eq. 9 itself).

    Returns
    -------
    (v_c, primary, secondary), each (n,): v_c = primary + secondary, with
    ``primary = J#(J_o ʷṗ + L_K tanh(L_K⁻¹ K ξ̃))`` (the law's rate) and
    ``secondary = (I − J#J) L_D tanh(L_D⁻¹ D v0)``.
    """
    J = np.asarray(J, dtype=float)
    n = J.shape[1]
    K = np.asarray(K, dtype=float).reshape(-1)
    L_K = np.asarray(L_K, dtype=float).reshape(-1)
    D = np.asarray(D, dtype=float).reshape(-1)
    L_D = np.asarray(L_D, dtype=float).reshape(-1)
    J_pinv = weighted_pseudoinverse(J, W, damping_threshold, damping)
    J_o, p_dot, xi_n = (np.asarray(a, dtype=float) for a in (J_o, p_dot_hat_W, xi_tilde_n))
    primary = J_pinv @ primary_feature_rate(law, J_o, p_dot.reshape(-1), xi_n.reshape(-1), K, L_K)
    null_projector = np.eye(n) - J_pinv @ J
    secondary = null_projector @ (L_D * np.tanh(D * np.asarray(v0, dtype=float).reshape(-1) / L_D))
    return primary + secondary, primary, secondary


def secondary_velocity(
    u_obs: float,
    w_obs: float,
    theta: np.ndarray,
    theta_d: np.ndarray,
    k_v: np.ndarray,
    num_platform_v: int = 2,
) -> np.ndarray:
    """v0 of §3.1.2: ``[−u_obs, ω_obs, k_v (θd − θ)]`` (m/s, rad/s, rad/s…).

    ``u_obs`` (m/s) slows the platform down (it is subtracted), ``ω_obs``
    (rad/s) turns it away from the obstacle, and the arm joints are pulled
    towards the angles θd of maximum manipulability with gains k_v (1/s).
    For an omnidirectional platform (``num_platform_v = 3``, v = [u, v_y, ω, …])
    the objective asks for no lateral speed: ``[−u_obs, 0, ω_obs, k_v (θd − θ)]``
    (docs/robots.md#the-loop-on-an-omnidirectional-base).
    """
    theta = np.asarray(theta, dtype=float).reshape(-1)
    theta_d = np.asarray(theta_d, dtype=float).reshape(-1)
    k_v = np.asarray(k_v, dtype=float).reshape(-1)
    return np.concatenate([platform_v0(u_obs, w_obs, num_platform_v), k_v * (theta_d - theta)])


def platform_v0(u_obs: float, w_obs: float, num_platform_v: int) -> list[float]:
    """The platform's part of v0: ``[−u_obs, ω_obs]`` or ``[−u_obs, 0, ω_obs]``."""
    if num_platform_v == 2:
        return [-float(u_obs), float(w_obs)]
    return [-float(u_obs), 0.0, float(w_obs)]


def manipulability(J: np.ndarray) -> float:
    """Yoshikawa's measure w = sqrt(det(J Jᵀ)) (eq. 10); 0 at a singular J."""
    J = np.asarray(J, dtype=float)
    return float(np.sqrt(max(np.linalg.det(J @ J.T), 0.0)))


def condition_number(J: np.ndarray) -> float:
    """σ_max/σ_min of J (inf when J is rank deficient)."""
    s = np.linalg.svd(np.asarray(J, dtype=float), compute_uv=False)
    return float(s[0] / s[-1]) if s[-1] > 0 else float("inf")


def marker_points_in_camera(features_px: np.ndarray, depths_m: np.ndarray, f_px: float):
    """ᶜp_i = ᶜz_i [u_i/f, v_i/f, 1] (r×3, m) from stacked pixels and depths."""
    xi = np.asarray(features_px, dtype=float).reshape(-1, 2)
    z = np.asarray(depths_m, dtype=float).reshape(-1, 1)
    return z * np.hstack([xi / float(f_px), np.ones((xi.shape[0], 1))])


def normalized_visual_jacobians(
    features_px: np.ndarray,
    depths_m: np.ndarray,
    R_CW: np.ndarray,
    J_g: np.ndarray,
    f_px: float,
) -> tuple[np.ndarray, np.ndarray]:
    """The normalized ``J_n = J/f`` (3×num_v) and ``J_o,n = J_o/f`` (3×3) of eq. (7).

    ``J = select(J_I · blkdiag(R_CW, R_CW) · J_g)`` and
    ``J_o = select(stacked J_o(ᶜp_i, R_CW))`` with the rows of ξ = [u1, v1, v2]
    and ᶜp_i from :func:`marker_points_in_camera`, all from
    :mod:`mmvs_drake.vision.projection`. Then
    ``ξ̇/f = J_n v − J_o,n ʷṗ`` with ʷṗ the common velocity of the markers (m/s, W).

    Parameters
    ----------
    features_px : (4,) ``[u1, v1, u2, v2]`` (px).
    depths_m : (2,) ᶜz of the markers (m), > 0.
    R_CW : (3, 3) rotation from W to the camera frame C.
    J_g : (6, num_v) camera Jacobian, [linear; angular], expressed in W.
    f_px : focal length (px).
    """
    J_I = stack_image_jacobians(features_px, depths_m, f_px)
    J = visual_jacobian(J_I, R_CW, J_g, select=True)
    p_CP = marker_points_in_camera(features_px, depths_m, f_px)
    J_o = select_features(stack_target_jacobians(p_CP, R_CW, f_px))
    return J / f_px, J_o / f_px


def velocity_scale(v: np.ndarray, limits: np.ndarray) -> float:
    """The one factor ``s = min(1, min_i limit_i / |v_i|)`` that brings v within its limits.

    Parameters
    ----------
    v : (n,) velocity (units of the limits, e.g. m/s, rad/s).
    limits : (n,) bounds of |v_i|, > 0 (``np.inf`` for an unbounded component).
    """
    v = np.abs(np.asarray(v, dtype=float).reshape(-1))
    limits = np.asarray(limits, dtype=float).reshape(-1)
    if v.shape != limits.shape:
        raise ValueError(f"v and limits must have the same size, got {v.size} and {limits.size}")
    over = v > limits
    if not np.any(over):
        return 1.0
    return float(np.min(limits[over] / v[over]))


def bound_velocity(v: np.ndarray, limits: np.ndarray) -> tuple[np.ndarray, float]:
    """``(s v, s)`` with s of :func:`velocity_scale`: within the limits, parallel to v."""
    s = velocity_scale(v, limits)
    return s * np.asarray(v, dtype=float).reshape(-1), s


def predicted_marker_points(p_W_hat: np.ndarray, separation_m: float) -> np.ndarray:
    """(2, 3) predicted marker positions in W (m): ʷp̂ ± [0, 0, h/2], marker 1 (upper) first.

    ʷp̂ is the markers' midpoint (``mmvs_drake.vision.reconstruction.target_point``)
    and the markers sit on a vertical mast, h = ``separation_m`` apart.
    """
    p = np.asarray(p_W_hat, dtype=float).reshape(3)
    half = np.array([0.0, 0.0, 0.5 * float(separation_m)])
    return np.vstack([p + half, p - half])


def virtual_features(X_WC, p_WM: np.ndarray, f_px: float) -> tuple[np.ndarray, np.ndarray]:
    """Where points of W would appear in the camera: ``([u1, v1, u2, v2] (px), ᶜz (m))``.

    Parameters
    ----------
    X_WC : RigidTransform, pose of the camera frame C in W.
    p_WM : (r, 3) points in W (m).
    f_px : focal length (px).

    The pixels are :func:`mmvs_drake.vision.projection.project` of ᶜp = X_CW ʷp,
    with no image-size check (they may lie outside the image); a point with
    ᶜz ≤ 0 gives a meaningless pixel, which the caller must refuse by its depth.
    """
    p_CM = (X_WC.inverse().multiply(np.asarray(p_WM, dtype=float).reshape(-1, 3).T)).T
    return project(p_CM, f_px).reshape(-1), p_CM[:, 2].copy()


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass
class KinematicControllerParams:
    """Gains and settings of the kinematic controller, eq. (9).

    W, D, L_D, theta_d and k_v are robot-sized and empty here: the robot's layer gives
    them (docs/robots.md). The paper's controller sets xi_d, focal_px, rate_hz, offset_s
    and law from the station (``VisualServoController.derived``). Why the values:
    docs/paper.md#kinematic-defaults.

    Attributes
    ----------
    W : diagonal of the weight of the minimum-norm solution (num_v, > 0).
    K : diagonal of the feature gain (3, 1/s), on normalized coordinates ξ/f.
    L_K : diagonal of its saturation (3, 1/s on ξ/f, i.e. f·L_K px/s).
    D, L_D : diagonals of the secondary-objective gain and its saturation (num_v, > 0).
    theta_d : arm angles θd of maximum manipulability (n, rad).
    k_v : gains pulling the joints towards θd in v0 (n, 1/s, > 0).
    xi_d : desired features ``[u1, v1, v2]`` (3, px).
    focal_px : focal length of the camera giving the features (px).
    rate_hz : rate of the discrete update (Hz).
    offset_s : time of the first periodic update (s), 0 <= offset_s < 1/rate_hz (the
        loop's stage after the frame's estimate, :mod:`mmvs_drake.control.timing`).
    damping_threshold : ε on σ_min of ``(J/f) W^{-1/2}`` below which damped least
        squares engages (≥ 0; 0: never; docs/paper.md#damped-pseudoinverse).
    damping : λ_max of the damped least squares, reached at σ_min = 0 (> 0 when ε > 0).
    use_obstacle_avoidance : put ``[−u_obs, ω_obs]`` of the ``obstacle_v`` port in v0
        (else 0).
    use_manipulability : put ``k_v(θd − θ)`` in v0 (else 0).
    search_time_s : how long (s) the controller searches for a lost target on the
        estimator's prediction before it stops (0: stop at once).
    search_min_depth_m : a predicted marker closer than this in front of the camera
        (or behind it) ends the search in a stop (m).
    search_speed_fraction : the fraction (0, 1] of the robot's velocity limits the
        search may use.
    give_up_error_px, give_up_s : a bounded command (scale < 1) with max |ξ̃| above
        ``give_up_error_px`` (px) for ``give_up_s`` (s; 0: never) stops the robot
        (:func:`out_of_reach_step`); it resumes below half that error.
    law : the primary law, one of :data:`LAWS` (:func:`primary_feature_rate`); every
        law keeps the null-space objectives, the bound, the search and the stops.
    """

    W: list[float] = field(default_factory=list)
    K: list[float] = field(default_factory=lambda: [0.12, 0.12, 0.12])
    L_K: list[float] = field(default_factory=lambda: [0.15, 0.15, 0.15])
    D: list[float] = field(default_factory=list)
    L_D: list[float] = field(default_factory=list)
    theta_d: list[float] = field(default_factory=list)
    k_v: list[float] = field(default_factory=list)
    xi_d: list[float] = field(default_factory=lambda: [0.0, -60.0, 65.0])
    focal_px: float = 550.0
    rate_hz: float = 30.0
    offset_s: float = 0.0
    damping_threshold: float = 0.01
    damping: float = 0.01
    use_obstacle_avoidance: bool = True
    use_manipulability: bool = True
    search_time_s: float = 3.0
    search_min_depth_m: float = 0.2
    search_speed_fraction: float = 0.5
    give_up_error_px: float = 150.0
    give_up_s: float = 5.0
    law: str = "paper"

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "kinematic", robot: Robot | None = None) -> None:
        """Raise ``ValueError`` naming the field (``"<prefix>.W …"``) on bad values.

        Robot-sized fields (W, D, L_D: one per entry of v; θd, k_v: one per arm joint)
        must fit ``robot``; without a robot (at construction, sizes unknown) only their
        entries are checked."""
        if robot is None:  # sizes unknown (e.g. at construction): entries only
            sizes = {name: len(getattr(self, name)) for name in ("W", "D", "L_D", "k_v")}
            sizes["theta_d"], where = len(self.theta_d), ""
        else:
            v, n = robot.num_v, robot.num_arm_joints
            sizes = {"W": v, "D": v, "L_D": v, "k_v": n, "theta_d": n}
            where = f" (robot {robot.name!r})"
        try:
            for name in ("W", "D", "L_D", "k_v"):
                if robot is not None or len(getattr(self, name)):
                    require_positive_diagonal(f"{prefix}.{name}", getattr(self, name), sizes[name])
            if robot is not None or len(self.theta_d):
                require_size(f"{prefix}.theta_d", self.theta_d, sizes["theta_d"])
        except ValueError as err:
            raise ValueError(f"{err}{where}") from None
        require_positive_diagonal(f"{prefix}.K", self.K, NUM_FEATURES)
        require_positive_diagonal(f"{prefix}.L_K", self.L_K, NUM_FEATURES)
        require_size(f"{prefix}.xi_d", self.xi_d, NUM_FEATURES)
        require_positive(f"{prefix}.focal_px", self.focal_px)
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_offset(f"{prefix}.offset_s", self.offset_s, self.rate_hz)
        require_nonnegative(f"{prefix}.damping_threshold", self.damping_threshold)
        require_nonnegative(f"{prefix}.damping", self.damping)
        require_nonnegative(f"{prefix}.search_time_s", self.search_time_s)
        require_positive(f"{prefix}.search_min_depth_m", self.search_min_depth_m)
        require_positive(f"{prefix}.give_up_error_px", self.give_up_error_px)
        require_positive(f"{prefix}.search_speed_fraction", self.search_speed_fraction)
        require_at_most(f"{prefix}.search_speed_fraction", self.search_speed_fraction, 1.0)
        require_nonnegative(f"{prefix}.give_up_s", self.give_up_s)
        require_in(f"{prefix}.law", self.law, LAWS)
        if self.damping_threshold > 0 and self.damping <= 0:
            raise ValueError(
                f"{prefix}.damping must be > 0 when {prefix}.damping_threshold > 0, "
                f"got {self.damping!r}"
            )


# --------------------------------------------------------------------------------------------
# Drake shell
# --------------------------------------------------------------------------------------------


@dataclass
class KinematicCommand:
    """Everything one update of the controller computes (held in the discrete state).

    ``v_c``, ``primary``, ``secondary`` are after the bound (``scale`` = s of
    :func:`velocity_scale`, 1 when nothing was limited). ``searching``: v_c
    comes from the virtual features of the predicted target; ``stopped``: the
    safe stop (v_c = 0), never both.
    """

    v_c: np.ndarray
    primary: np.ndarray
    secondary: np.ndarray
    manipulability: float
    arm_manipulability: float
    condition_number: float
    damping_squared: float
    xi_px: np.ndarray
    xi_tilde_px: np.ndarray
    stopped: bool
    searching: bool = False
    scale: float = 1.0


def _floats(x) -> list[float]:
    return np.asarray(x, dtype=float).ravel().tolist()


def _all_finite(*arrays) -> bool:
    """Every entry is finite (math.isfinite on the floats: no numpy reduction of a few entries)."""
    for x in arrays:
        if not all(map(math.isfinite, _floats(x))):
            return False
    return True


def features_usable(valid: np.ndarray, features_px: np.ndarray, depths_m: np.ndarray) -> bool:
    """The features can be tracked: every marker valid, finite pixels, finite depths > 0."""
    depths = _floats(depths_m)
    return (
        all(x > 0.5 for x in _floats(valid))
        and all(map(math.isfinite, _floats(features_px) + depths))
        and all(z > 0 for z in depths)
    )


def _stop(arm_w: float, num_v: int) -> KinematicCommand:
    nan3, zero5 = np.full(NUM_FEATURES, np.nan), np.zeros(num_v)
    return KinematicCommand(
        zero5, zero5, zero5, np.nan, arm_w, np.nan, 0.0, nan3, nan3, stopped=True
    )


def out_of_reach_step(
    given_up: bool,
    timer_s: float,
    command: KinematicCommand,
    params: KinematicControllerParams,
    period_s: float,
) -> tuple[bool, float]:
    """The "target out of reach" rule (``give_up_*`` of :class:`KinematicControllerParams`).

    Parameters
    ----------
    given_up, timer_s : the rule's state before this update: whether the robot has
        given the target up, and for how long (s) it has been bounded and far off.
    command : this update's command (tracking or not, its scale and ξ̃).
    period_s : the controller's period (s).

    Returns
    -------
    (given_up, timer_s) after this update.
    """
    error = _floats(command.xi_tilde_px)
    tracking = not command.stopped and not command.searching and all(map(math.isfinite, error))
    largest = max(map(abs, error)) if tracking else math.nan  # max |ξ̃| (px)
    far = tracking and largest > params.give_up_error_px
    if given_up:
        near = tracking and largest < 0.5 * params.give_up_error_px
        return (not near), 0.0
    if params.give_up_s <= 0 or not (far and command.scale < 1.0):
        return False, 0.0
    timer_s += period_s
    return timer_s >= params.give_up_s - 1e-9, timer_s


def compute_kinematic_command(
    params: KinematicControllerParams,
    kinematics,
    q: np.ndarray,
    features_px: np.ndarray,
    valid: np.ndarray,
    depths_m: np.ndarray,
    p_dot_hat_W: np.ndarray,
    obstacle_v: np.ndarray,
    velocity_limits: np.ndarray | None = None,
    target_p_W_hat: np.ndarray | None = None,
    lost_time_s: float = np.inf,
    marker_separation_m: float = MARKER_SEPARATION_M,
    fast: "LawArrays | None" = None,
) -> KinematicCommand:
    """One evaluation of eq. (9) from the controller's inputs (see :class:`KinematicController`).

    - Tracking: every marker valid (``valid >= 0.5``), finite features, depths > 0.
    - Search (module docstring): the features are not usable, ``lost_time_s`` (s since
      they were last usable, counting this update) is at most ``params.search_time_s``
      and ʷp̂ = ``target_p_W_hat`` (m, W) is finite: eq. (9) on :func:`virtual_features`
      of :func:`predicted_marker_points`, with NaN image diagnostics (ξ, ξ̃, w, condition
      number: no measurement).
    - Safe stop otherwise, or if q, ʷṗ̂ (or ``obstacle_v`` when used) are not finite:
      ``v_c = 0`` and NaN diagnostics. The arm's manipulability needs q only.

    ``velocity_limits`` (num_v): the bound of :func:`bound_velocity` (None: unbounded).
    ``fast``: the gains of ``params`` as arrays (:class:`LawArrays`) to evaluate eq. (9)
    by the 3×3 solve, with ``kinematics.camera_kinematics(q)``.
    """
    q = np.asarray(q, dtype=float).reshape(-1)
    features_px = np.asarray(features_px, dtype=float).reshape(-1)
    depths_m = np.asarray(depths_m, dtype=float).reshape(-1)
    p_dot_hat_W = np.asarray(p_dot_hat_W, dtype=float).reshape(-1)
    obstacle_v = np.asarray(obstacle_v, dtype=float).reshape(-1)
    q_finite = _all_finite(q)
    camera = kinematics.camera_kinematics(q) if fast is not None and q_finite else None
    if camera is not None:
        arm_w = camera.arm_manipulability
    else:
        arm_w = kinematics.arm_manipulability(q[3:]) if q_finite else float("nan")
    needed = [p_dot_hat_W] + ([obstacle_v] if params.use_obstacle_avoidance else [])
    num_v = kinematics.robot.num_v
    if not (q_finite and _all_finite(*needed)):
        return _stop(arm_w, num_v)
    limits = np.full(num_v, np.inf) if velocity_limits is None else velocity_limits
    command = functools.partial(
        _accepted_command, params, kinematics, fast, camera, q, p_dot_hat_W, obstacle_v, arm_w
    )
    if features_usable(valid, features_px, depths_m):
        return command(features_px, depths_m, limits)
    searchable = target_p_W_hat is not None and not lost_time_s > params.search_time_s + 1e-9
    if not (searchable and _all_finite(target_p_W_hat)):
        return _stop(arm_w, num_v)
    p_WM = predicted_marker_points(target_p_W_hat, marker_separation_m)
    virtual_px, virtual_z = virtual_features(kinematics.X_WC(q), p_WM, params.focal_px)
    if not np.all(virtual_z >= params.search_min_depth_m):
        return _stop(arm_w, num_v)
    return _searching(command(virtual_px, virtual_z, params.search_speed_fraction * limits))


def _accepted_command(
    params, kinematics, fast, camera, q, p_dot_hat_W, obstacle_v, arm_w, features_px, depths_m,
    limits,
) -> KinematicCommand:  # fmt: skip
    """Eq. (9) for accepted features: the fast path where it applies, else the reference."""
    result = None
    if camera is not None:
        result = fast_command_from_valid_inputs(
            params, fast, camera, q, features_px, depths_m, p_dot_hat_W, obstacle_v, arm_w, limits
        )
    if result is None:
        result = _command_from_valid_inputs(
            params, kinematics, q, features_px, depths_m, p_dot_hat_W, obstacle_v, arm_w, limits
        )
    return result


def _searching(command: KinematicCommand) -> KinematicCommand:
    """A command from virtual features: no image diagnostics (no measurement)."""
    nan3 = np.full(NUM_FEATURES, np.nan)
    command.xi_px, command.xi_tilde_px = nan3, nan3.copy()
    command.manipulability, command.condition_number = np.nan, np.nan
    command.searching = True
    return command


def _command_from_valid_inputs(
    params: KinematicControllerParams,
    kinematics,
    q: np.ndarray,
    features_px: np.ndarray,
    depths_m: np.ndarray,
    p_dot_hat_W: np.ndarray,
    obstacle_v: np.ndarray,
    arm_w: float,
    limits: np.ndarray,
) -> KinematicCommand:
    """Eq. (9), bounded, and its diagnostics for accepted inputs (features real or virtual)."""
    f = float(params.focal_px)
    R_CW = kinematics.X_WC(q).rotation().inverse().matrix()
    J_n, J_o_n = normalized_visual_jacobians(
        features_px, depths_m, R_CW, kinematics.camera_jacobian(q), f
    )
    xi = select_features(features_px)
    xi_tilde = np.asarray(params.xi_d, dtype=float) - xi
    u_obs, w_obs = obstacle_v if params.use_obstacle_avoidance else (0.0, 0.0)
    k_v = np.asarray(params.k_v, dtype=float)
    if not params.use_manipulability:
        k_v = np.zeros(k_v.size)
    robot = kinematics.robot
    theta_d = np.asarray(params.theta_d, dtype=float)
    v0 = secondary_velocity(u_obs, w_obs, q[3:], theta_d, k_v, robot.num_platform_v)
    W = np.asarray(params.W, dtype=float)
    v_c, primary, secondary = kinematic_control_law(
        J_n, J_o_n, p_dot_hat_W, xi_tilde / f, v0, W, params.K, params.L_K, params.D,
        params.L_D, params.damping_threshold, params.damping, law=params.law,
    )  # fmt: skip
    v_c, scale = bound_velocity(v_c, limits)
    sigma_min = float(np.linalg.svd(J_n / np.sqrt(W), compute_uv=False)[-1])
    return KinematicCommand(
        v_c,
        scale * primary,
        scale * secondary,
        manipulability(J_n),
        arm_w,
        condition_number(J_n),
        dls_damping_squared(sigma_min, params.damping_threshold, params.damping),
        xi,
        xi_tilde,
        stopped=False,
        scale=scale,
    )


#: The entries of [u1, v1, u2, v2] that are ξ, as an index array.
_XI = np.array(FEATURE_INDICES)


@dataclass(frozen=True)
class LawArrays:
    """The gains of :class:`KinematicControllerParams` as arrays, made once for the 3×3 solve."""

    W_inv: np.ndarray  # (num_v) diagonal of W⁻¹
    unit_weight: bool  # W = I: J W⁻¹ Jᵀ is J Jᵀ
    K: np.ndarray
    L_K: np.ndarray
    D: np.ndarray
    L_D: np.ndarray
    xi_d: np.ndarray  # (3) px
    theta_d: np.ndarray
    k_v: np.ndarray  # zero when the manipulability objective is off
    num_platform_v: int = 2

    @classmethod
    def from_params(cls, params: KinematicControllerParams, robot: Robot) -> "LawArrays":
        """The arrays of ``params`` (complete) for ``robot``."""
        num_platform_v = robot.num_platform_v
        W = np.asarray(params.W, dtype=float)
        k_v = np.asarray(params.k_v, dtype=float)
        return cls(
            1.0 / W, bool(np.all(W == 1.0)),
            *(np.asarray(g, dtype=float) for g in (params.K, params.L_K, params.D, params.L_D)),
            np.asarray(params.xi_d, dtype=float), np.asarray(params.theta_d, dtype=float),
            k_v if params.use_manipulability else np.zeros(k_v.size), num_platform_v,
        )  # fmt: skip


def normalized_feature_rows(
    features_px: np.ndarray, depths_m: np.ndarray, f_px: float
) -> np.ndarray:
    """The rows of ξ = [u1, v1, v2] of the stacked image Jacobian divided by f (3×6).

    :func:`~mmvs_drake.vision.projection.image_jacobian` written in normalized
    coordinates x = u/f, y = v/f (1/m on the linear, 1/rad on the angular
    velocity of C, expressed in C). Its first three columns times R_CW are
    ``J_o,n`` of the same rows (:func:`normalized_visual_jacobians`).
    """
    u1, v1, u2, v2 = (a / f_px for a in _floats(features_px))
    z1, z2 = _floats(depths_m)
    return np.array(
        [
            [-1.0 / z1, 0.0, u1 / z1, u1 * v1, -(1.0 + u1 * u1), v1],
            [0.0, -1.0 / z1, v1 / z1, 1.0 + v1 * v1, -u1 * v1, -u1],
            [0.0, -1.0 / z2, v2 / z2, 1.0 + v2 * v2, -u2 * v2, -u2],
        ]
    )


def _scale_of_floats(v: list[float], limits: list[float]) -> float:
    """:func:`velocity_scale` of floats (the same quotients)."""
    over = [lim / abs(x) for x, lim in zip(v, limits, strict=True) if abs(x) > lim]
    return min(over) if over else 1.0


def fast_command_from_valid_inputs(
    params: KinematicControllerParams,
    arrays: LawArrays,
    camera: CameraKinematics,
    q: np.ndarray,
    features_px: np.ndarray,
    depths_m: np.ndarray,
    p_dot_hat_W: np.ndarray,
    obstacle_v: np.ndarray,
    arm_w: float,
    limits: np.ndarray,
) -> KinematicCommand | None:
    """:func:`_command_from_valid_inputs` by one 3×3 solve (docs/paper.md#kinematic-solve).

    Returns None when ``J W⁻¹ Jᵀ + λ² I`` is singular to 1e-12 of its largest
    eigenvalue (undamped and rank deficient): the reference decides then.
    """
    f, a = float(params.focal_px), arrays
    rows = normalized_feature_rows(features_px, depths_m, f)
    R_CW = camera.R_WC.T
    J_o = rows[:, :3] @ R_CW
    blocks = np.empty((3, 6))  # [J_o, rows_ω R_CW]: the image rows in W, per [v; ω] of C
    blocks[:, :3], blocks[:, 3:] = J_o, rows[:, 3:] @ R_CW
    J = blocks @ camera.J_g
    xi = features_px[_XI]
    xi_tilde = a.xi_d - xi
    u_obs, w_obs = obstacle_v if params.use_obstacle_avoidance else (0.0, 0.0)
    v0 = np.concatenate([platform_v0(u_obs, w_obs, a.num_platform_v), a.k_v * (a.theta_d - q[3:])])
    s0 = a.L_D * np.tanh(a.D * v0 / a.L_D)
    JW = J * a.W_inv
    A = JW @ J.T
    eig = np.linalg.eigvalsh(A)
    lam_sq = dls_damping_squared(
        math.sqrt(max(eig[0], 0.0)), params.damping_threshold, params.damping
    )
    if eig[0] + lam_sq <= 1e-12 * eig[2]:
        return None
    rates = primary_feature_rate(params.law, J_o, p_dot_hat_W, xi_tilde / f, a.K, a.L_K)
    if lam_sq > 0.0:
        A = A + lam_sq * np.eye(NUM_FEATURES)
    Y = np.linalg.solve(A, np.array([rates, J @ s0]).T)
    primary, null_part = JW.T @ Y[:, 0], JW.T @ Y[:, 1]
    secondary = s0 - null_part
    v_c = primary + secondary
    scale = _scale_of_floats(v_c.tolist(), limits.tolist())
    if scale != 1.0:  # (a product by 1.0 is exact: the unbounded command as it is)
        v_c, primary, secondary = scale * v_c, scale * primary, scale * secondary
    eig_J = eig if a.unit_weight else np.linalg.eigvalsh(J @ J.T)
    w = math.sqrt(max(float(eig_J[0] * eig_J[1] * eig_J[2]), 0.0))  # sqrt(det(J Jᵀ))
    condition = math.sqrt(eig_J[2] / eig_J[0]) if eig_J[0] > 0 else float("inf")
    return KinematicCommand(
        v_c, primary, secondary, w, arm_w, condition, lam_sq, xi, xi_tilde, stopped=False,
        scale=scale,
    )  # fmt: skip


class KinematicController(LeafSystem):
    """Eq. (9), bounded, with the target search, as a discrete Drake system at ``params.rate_hz``.

    Input ports
    -----------
    q : (num_q) ``[x, y, ψ, θ1 … θn]`` (m, m, rad, rad…).
    features_px : (4) ``[u1, v1, u2, v2]`` (px from the principal point).
    valid : (num_valid) 1.0/0.0 per marker (num_valid = 2), or one flag for
        both (num_valid = 1).
    depths_m : (2) ᶜz of the markers (m), from the vision reconstructor.
    target_v_W_hat : (3) estimated velocity ʷṗ̂ of the target (m/s, in W),
        shared by both markers.
    target_p_W_hat : (3) estimated position ʷp̂ of the markers' midpoint (m, in
        W), the estimator's prediction while it coasts; used only to search
        (may be left unconnected: no search, a stop at once).
    obstacle_v : (2) ``[u_obs, ω_obs]`` (m/s, rad/s) of the obstacle avoidance;
        may be left unconnected (read as zero).

    Output ports (all held in the discrete state, updated at the same event)
    ------------------------------------------------------------------------
    v_c : (num_v) the commanded robot velocity (``[u, ω, θ̇1 … θ̇n]``, or
        ``[u, v_y, ω, θ̇1 … θ̇n]`` for an omnidirectional platform), within
        ``velocity_limits``; 0 in a safe stop.
    v_c_primary, v_c_secondary : (num_v) the two terms of eq. (9) (bounded with v_c).
    v_c_scale : (1) the factor s of the bound (1: not limited).
    manipulability : (1) w = sqrt(det(J Jᵀ)) of the normalized visual
        Jacobian J/f (3×num_v; multiply by f³ for the pixel J).
    arm_manipulability : (1) the arm's w (``RobotKinematics.arm_manipulability``).
    condition_number : (1) of J (scale invariant).
    dls_damping_squared : (1) λ² of the damped pseudo-inverse (0 = undamped).
    xi_px, xi_tilde_px : (3) ξ = [u1, v1, v2] and ξ̃ = ξd − ξ (px).
    searching : (1) 1.0 while the target is searched for (features invalid).
    stopped : (1) 1.0 when the safe stop is active (not searching).
    lost_time_s : (1) time since the features were last valid (s; 0 while tracking).

    Parameters
    ----------
    params : KinematicControllerParams.
    kinematics : object with ``X_WC(q)``, ``camera_jacobian(q)`` and
        ``arm_manipulability(theta)`` (``mmvs_drake.robot.kinematics.RobotKinematics``).
    num_valid : size of the ``valid`` port, 2 or 1.
    velocity_limits : (num_v) bounds of |v_c| (m/s, rad/s…); default
        ``robot_limits(kinematics.robot).velocity``.
    marker_separation_m : distance of the markers on the mast (m), to predict them.
    fast : evaluate eq. (9) by the 3×3 solve (default), when ``kinematics`` has
        ``camera_kinematics(q)``; False: the SVD form.
    """

    def __init__(
        self,
        params: KinematicControllerParams,
        kinematics,
        num_valid: int = 2,
        velocity_limits: np.ndarray | None = None,
        marker_separation_m: float = MARKER_SEPARATION_M,
        fast: bool = True,
    ):
        super().__init__()
        robot = kinematics.robot
        params.validate(robot=robot)
        self.robot = robot
        if num_valid not in (1, 2):
            raise ValueError(f"num_valid must be 1 or 2, got {num_valid!r}")
        if velocity_limits is None:
            velocity_limits = robot_limits(robot).velocity
        self._limits = np.asarray(velocity_limits, dtype=float).reshape(-1)
        if self._limits.shape != (robot.num_v,) or not np.all(self._limits > 0):
            raise ValueError(
                f"velocity_limits must be {robot.num_v} values > 0 for the robot "
                f"{robot.name!r}, got {velocity_limits}"
            )
        self._params = params
        self._kinematics = kinematics
        self._separation = float(marker_separation_m)
        use_fast = fast and hasattr(kinematics, "camera_kinematics")
        self._fast = LawArrays.from_params(params, robot) if use_fast else None
        self._q = self.DeclareVectorInputPort("q", robot.num_q)
        self._features = self.DeclareVectorInputPort("features_px", 2 * NUM_MARKERS)
        self._valid = self.DeclareVectorInputPort("valid", num_valid)
        self._depths = self.DeclareVectorInputPort("depths_m", NUM_MARKERS)
        self._target_v = self.DeclareVectorInputPort("target_v_W_hat", 3)
        self._target_p = self.DeclareVectorInputPort("target_p_W_hat", 3)
        self._obstacle_v = self.DeclareVectorInputPort("obstacle_v", 2)
        self._declare_state()
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / params.rate_hz, params.offset_s, self._update
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _declare_state(self) -> None:
        nan3, num_v = np.full(NUM_FEATURES, np.nan), self.robot.num_v
        groups = [
            ("v_c", np.zeros(num_v)),
            ("v_c_primary", np.zeros(num_v)),
            ("v_c_secondary", np.zeros(num_v)),
            ("v_c_scale", np.ones(1)),
            ("manipulability", np.array([np.nan])),
            ("arm_manipulability", np.array([np.nan])),
            ("condition_number", np.array([np.nan])),
            ("dls_damping_squared", np.zeros(1)),
            ("xi_px", nan3),
            ("xi_tilde_px", nan3),
            ("searching", np.zeros(1)),
            ("stopped", np.ones(1)),
            ("lost_time_s", np.zeros(1)),
            ("out_of_reach", np.zeros(2)),
        ]
        self._state, self._parts, start = {}, [], 0
        for name, initial in groups:
            index = self.DeclareDiscreteState(BasicVector(initial))
            self._state[name] = index
            self.DeclareStateOutputPort(name, index)
            self._parts.append((index, slice(start, start + initial.size)))  # in _update's array
            start += initial.size

    def _optional(self, port, context: Context, size: int, default: float) -> np.ndarray:
        return port.Eval(context) if port.HasValue(context) else np.full(size, default)

    def _update(self, context: Context, discrete_state) -> EventStatus:
        features = self._features.Eval(context)
        valid = self._valid.Eval(context)
        depths = self._depths.Eval(context)
        usable = features_usable(valid, features, depths)
        rate = self._params.rate_hz
        state = context.get_discrete_state()  # every group, each read by one call
        previous = state.get_value(self._state["lost_time_s"])[0]
        lost_time = 0.0 if usable else (round(previous * rate) + 1) / rate  # whole frames
        command = compute_kinematic_command(
            self._params, self._kinematics, self._q.Eval(context), features, valid, depths,
            self._target_v.Eval(context), self._optional(self._obstacle_v, context, 2, 0.0),
            velocity_limits=self._limits,
            target_p_W_hat=None if usable else self._optional(self._target_p, context, 3, np.nan),
            lost_time_s=lost_time, marker_separation_m=self._separation, fast=self._fast,
        )  # fmt: skip
        reach = state.get_value(self._state["out_of_reach"])
        given_up, timer = out_of_reach_step(
            reach[0] > 0.5, reach[1], command, self._params, 1.0 / rate
        )
        if given_up:  # a safe stop that keeps the image diagnostics
            stop = _stop(command.arm_manipulability, self.robot.num_v)
            stop.xi_px, stop.xi_tilde_px = command.xi_px, command.xi_tilde_px
            command = stop
        values = {
            "v_c": command.v_c,
            "v_c_primary": command.primary,
            "v_c_secondary": command.secondary,
            "v_c_scale": [command.scale],
            "manipulability": [command.manipulability],
            "arm_manipulability": [command.arm_manipulability],
            "condition_number": [command.condition_number],
            "dls_damping_squared": [command.damping_squared],
            "xi_px": command.xi_px,
            "xi_tilde_px": command.xi_tilde_px,
            "searching": [1.0 if command.searching else 0.0],
            "stopped": [1.0 if command.stopped else 0.0],
            "lost_time_s": [lost_time],
            "out_of_reach": [1.0 if given_up else 0.0, timer],
        }
        # One array in the groups' declared order (self._state's), sliced per group: one
        # conversion instead of one small array per group.
        values = np.concatenate([values[name] for name in self._state])
        for index, part in self._parts:
            discrete_state.set_value(index, values[part])
        return EventStatus.Succeeded()
