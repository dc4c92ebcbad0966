"""Pinhole projection of the target's markers and its Jacobians (paper §2.3).

Plain numpy, no Drake. Conventions (docs/architecture.md, docs/paper.md#conventions):

- Camera frame C follows Drake: +z along the optical axis, +x right, +y down.
- Pixels are measured from the principal point, u right, v down, with the
  non-inverting pinhole ``ξ_i = f·[ᶜx/ᶜz, ᶜy/ᶜz]`` (the paper's eq. (4) has a
  minus sign for an inverting lens; we do not use it).
- Spatial velocities are the paper's order **[linear; angular]**. The image
  Jacobian ``J_i`` acts on the camera's spatial velocity relative to W
  *expressed in C*, ``[v_C; w_C]`` (6); the robot's ``J_g`` (6×num_v) gives the
  same velocity expressed in W, hence ``blkdiag(R_CW, R_CW)`` between them.

For a point fixed in W at pixels ``(u, v)`` and depth ``z = ᶜz``
(docs/paper.md#image-jacobian)::

    J_i = [[−f/z,    0,  u/z,     u·v/f, −(f²+u²)/f,  v],
           [   0, −f/z,  v/z, (f²+v²)/f,     −u·v/f, −u]]

and for a point moving in W at ``ʷṗ``, with the sign that keeps the paper's eq. (7),
``ξ̇ = J v − J_o ʷṗ``, as printed (docs/paper.md#target-jacobian)::

    J_o_i = −(f/ᶜz)·[[1, 0, −ᶜx/ᶜz], [0, 1, −ᶜy/ᶜz]]·R_CW

The markers share the target's one velocity, so the stacked ``J_o`` is (2r×3).
Derivation: docs/paper.md#projection-derivation.
"""

from __future__ import annotations

import numpy as np

from mmvs_drake.checks import require_positive

#: Markers r on the target (marker 1 above marker 2 on its mast, docs/paper.md#features).
NUM_MARKERS = 2

#: Rows of the stacked features ``[u1, v1, u2, v2]`` that form ξ = [u1, v1, v2].
FEATURE_INDICES: tuple[int, ...] = (0, 1, 3)

#: Entries of the controlled feature vector ξ.
NUM_FEATURES = len(FEATURE_INDICES)


def _as_points(p_CP: np.ndarray) -> np.ndarray:
    p = np.asarray(p_CP, dtype=float)
    if p.ndim == 1:
        p = p.reshape(1, 3)
    if p.ndim != 2 or p.shape[1] != 3:
        raise ValueError(f"p_CP must have shape (N, 3), got {np.shape(p_CP)}")
    return p


def project(p_CP: np.ndarray, f_px: float) -> np.ndarray:
    """Pixels of points given in the camera frame C.

    Parameters
    ----------
    p_CP : (N, 3) or (3,) positions of the points P in C (m).
    f_px : focal length (px).

    Returns
    -------
    (N, 2) pixels ``[u, v]`` from the principal point, u right, v down:
    ``f·[ᶜx/ᶜz, ᶜy/ᶜz]``. No validity check is made here: points behind the
    camera project to meaningless (or infinite) values; use :func:`visible`.
    """
    require_positive("f_px", f_px)
    p = _as_points(p_CP)
    with np.errstate(divide="ignore", invalid="ignore"):
        return f_px * p[:, :2] / p[:, 2:3]


def visible(
    p_CP: np.ndarray,
    f_px: float,
    width_px: float,
    height_px: float,
    min_depth_m: float,
) -> np.ndarray:
    """Which points a camera would see.

    A point is invisible when it is behind (or too close to) the camera,
    ``ᶜz <= min_depth_m``, or when its projection falls outside the image,
    ``|u| > width_px/2`` or ``|v| > height_px/2`` (the border itself counts as
    inside). Non-finite positions are invisible.

    Parameters
    ----------
    p_CP : (N, 3) positions in the camera frame C (m).
    f_px, width_px, height_px : intrinsics (px).
    min_depth_m : smallest depth ᶜz that is seen (m).

    Returns
    -------
    (N,) bool array.
    """
    p = _as_points(p_CP)
    in_front = np.all(np.isfinite(p), axis=1) & (p[:, 2] > min_depth_m)
    xi = np.full((p.shape[0], 2), np.inf)
    xi[in_front] = project(p[in_front], f_px)
    inside = (np.abs(xi[:, 0]) <= 0.5 * width_px) & (np.abs(xi[:, 1]) <= 0.5 * height_px)
    return in_front & inside


def image_jacobian(xi_px: np.ndarray, z_m: float, f_px: float) -> np.ndarray:
    """Image Jacobian ``J_i`` (2×6) of one point fixed in W.

    ``ξ̇_i = J_i [v_C; w_C]`` where ``[v_C; w_C]`` is the spatial velocity of the
    camera frame C relative to W, **[linear; angular]**, expressed in C
    (m/s, rad/s), and ``ξ̇_i`` is in px/s.

    Parameters
    ----------
    xi_px : (2,) pixels ``[u, v]`` of the point.
    z_m : depth ᶜz of the point (m), > 0.
    f_px : focal length (px).
    """
    u, v = np.asarray(xi_px, dtype=float).reshape(2)
    require_positive("z_m", z_m)
    require_positive("f_px", f_px)
    f, z = float(f_px), float(z_m)
    return np.array(
        [
            [-f / z, 0.0, u / z, u * v / f, -(f * f + u * u) / f, v],
            [0.0, -f / z, v / z, (f * f + v * v) / f, -u * v / f, -u],
        ]
    )


def stack_image_jacobians(
    features_px: np.ndarray, depths_m: np.ndarray, f_px: float
) -> np.ndarray:
    """Stacked image Jacobian ``J_I`` (2r×6) of r points, eq. (7).

    Parameters
    ----------
    features_px : (2r,) stacked pixels ``[u1, v1, u2, v2, …]``.
    depths_m : (r,) depths ᶜz_i (m).
    f_px : focal length (px).
    """
    xi = np.asarray(features_px, dtype=float).reshape(-1, 2)
    z = np.asarray(depths_m, dtype=float).reshape(-1)
    if z.size != xi.shape[0]:
        raise ValueError(f"depths_m must have {xi.shape[0]} entries, got {z.size}")
    return np.vstack([image_jacobian(xi_i, z_i, f_px) for xi_i, z_i in zip(xi, z, strict=True)])


def target_jacobian(p_CP: np.ndarray, R_CW: np.ndarray, f_px: float) -> np.ndarray:
    """``J_o_i`` (2×3) of one point: ``ξ̇_i = J_i[v_C; w_C] − J_o_i ʷṗ_i``.

    ``J_o_i = −(f/ᶜz)·[[1, 0, −ᶜx/ᶜz], [0, 1, −ᶜy/ᶜz]]·R_CW`` — the sign that makes
    the paper's eq. (7) hold literally in our non-inverting convention (see
    the module docstring).

    Parameters
    ----------
    p_CP : (3,) position of the point in C (m), ᶜz > 0.
    R_CW : (3, 3) rotation from W to C (``R_CW = R_WCᵀ``).
    f_px : focal length (px).

    Returns
    -------
    (2, 3) in px per (m/s) of the point's velocity expressed in W.
    """
    x, y, z = np.asarray(p_CP, dtype=float).reshape(3)
    require_positive("p_CP z", z)
    require_positive("f_px", f_px)
    R = np.asarray(R_CW, dtype=float).reshape(3, 3)
    return -(f_px / z) * np.array([[1.0, 0.0, -x / z], [0.0, 1.0, -y / z]]) @ R


def stack_target_jacobians(p_CP: np.ndarray, R_CW: np.ndarray, f_px: float) -> np.ndarray:
    """Stacked ``J_o`` (2r×3) of r points that share one velocity ``ʷṗ`` in W.

    Parameters
    ----------
    p_CP : (r, 3) positions of the points in C (m).
    R_CW : (3, 3) rotation from W to C.
    f_px : focal length (px).
    """
    p = _as_points(p_CP)
    return np.vstack([target_jacobian(p_i, R_CW, f_px) for p_i in p])


def select_features(stacked: np.ndarray) -> np.ndarray:
    """Rows ``FEATURE_INDICES`` of a stacked feature vector or matrix.

    ``[u1, v1, u2, v2]`` (4,) → ξ = ``[u1, v1, v2]`` (3,); a (4×k) matrix such
    as the stacked ``J_I·…`` or ``J_o`` → its (3×k) rows.
    """
    a = np.asarray(stacked, dtype=float)
    if a.shape[0] <= max(FEATURE_INDICES):
        raise ValueError(
            f"stacked features need at least {max(FEATURE_INDICES) + 1} rows, got {a.shape[0]}"
        )
    return a[list(FEATURE_INDICES), ...]


def visual_jacobian(
    J_I: np.ndarray, R_CW: np.ndarray, J_g: np.ndarray, select: bool = True
) -> np.ndarray:
    """``J = J_I · blkdiag(R_CW, R_CW) · J_g`` of eq. (7).

    Parameters
    ----------
    J_I : (2r, 6) stacked image Jacobian for ``[v_C; w_C]`` expressed in C.
    R_CW : (3, 3) rotation from W to C.
    J_g : (6, n) geometric Jacobian of the camera, **[linear; angular]**,
        expressed in W (contract of ``mmvs_drake.robot.kinematics``).
    select : keep only the rows ``FEATURE_INDICES`` (ξ = [u1, v1, v2]).

    Returns
    -------
    (3, n) if ``select``, else (2r, n); px/s per unit of v.
    """
    R = np.asarray(R_CW, dtype=float).reshape(3, 3)
    J_I = np.asarray(J_I, dtype=float)
    J_g = np.asarray(J_g, dtype=float)
    if J_I.ndim != 2 or J_I.shape[1] != 6:
        raise ValueError(f"J_I must be (2r, 6), got shape {J_I.shape}")
    if J_g.ndim != 2 or J_g.shape[0] != 6:
        raise ValueError(f"J_g must be (6, n), got shape {J_g.shape}")
    V_C_from_v = np.vstack([R @ J_g[:3], R @ J_g[3:]])
    J = J_I @ V_C_from_v
    return select_features(J) if select else J
