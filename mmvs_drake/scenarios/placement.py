"""Placing the target so that the first image shows the paper's ξ(0).

The paper gives the initial features ξ(0) = [u1, v1, v2] but not where the
target stood. With the robot's q0 fixed, three unknowns — the target's x, y
and the height of its markers (the mast) — give the noise-free projection of
the markers ξ(0), in closed form (:func:`placement_from_features`): marker 1
lies on the ray of its pixel (u1, v1); marker 2 lies
:data:`~mmvs_drake.robot.models.MARKER_SEPARATION_M` straight below it, and
its row v2 fixes the depth along that ray by one linear equation.
"""

from __future__ import annotations

import dataclasses

import numpy as np

from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.scenarios.target_motion import TargetParams, marker_positions
from mmvs_drake.vision.projection import project, select_features

#: Range (m) of the target's x and y that a placement may take.
PLACEMENT_XY_LIMIT_M = 50.0
#: Range (m) of the mast height (of marker 2 above the floor) that a placement may take.
MAST_HEIGHT_RANGE_M = (0.05, 3.0)


def features_of_target(
    kin: RobotKinematics, q: np.ndarray, target_xy: np.ndarray, mast_height_m: float, f_px: float
) -> np.ndarray:
    """Noise-free ξ = [u1, v1, v2] (px) of a target at ``target_xy`` seen from q."""
    X_CW = kin.X_WC(q).inverse()
    p_WM = marker_positions(np.array([target_xy[0], target_xy[1], 0.0]), mast_height_m)
    p_CM = np.array([X_CW.multiply(p) for p in p_WM])
    if np.any(p_CM[:, 2] <= 0):
        return np.full(3, np.nan)
    return select_features(project(p_CM, f_px).reshape(-1))


def placement_from_features(
    p_WC: np.ndarray, R_WC: np.ndarray, xi_px: np.ndarray, f_px: float
) -> tuple[np.ndarray, float, str | None]:
    """The marker 1 position whose image with marker 2 is ξ = [u1, v1, v2], in closed form.

    Marker 1 sits at depth λ on the ray of its pixel, ``p_C1 = λ·d``,
    ``d = [u1/f, v1/f, 1]``; marker 2 is ``s`` =
    :data:`~mmvs_drake.robot.models.MARKER_SEPARATION_M` below it along the
    world's z, ``p_C2 = λ·d − s·c`` with ``c = R_CW·e_z``. Its row
    ``v2 = f·(λ·v1/f − s·c_y) / (λ − s·c_z)`` is linear in λ:
    ``λ·(v2 − v1) = s·(v2·c_z − f·c_y)``.

    Parameters
    ----------
    p_WC : (3) position of the camera C in W (m).
    R_WC : (3, 3) rotation from C to W.
    xi_px : (3) ξ = [u1, v1, v2] (px from the principal point, u right, v down).
    f_px : focal length (px).

    Returns
    -------
    p_W1 : (3) position of marker 1 in W (m); NaN when there is none.
    depth_m : λ, the depth (ᶜz) of marker 1 in C (m); NaN when there is none.
    problem : why no marker 1 in front of the camera gives ξ (None if one does).
    """
    u1, v1, v2 = np.asarray(xi_px, dtype=float)
    R_WC = np.asarray(R_WC, dtype=float).reshape(3, 3)
    c = R_WC[2]  # R_CW·e_z: the world's up in C.
    s = MARKER_SEPARATION_M
    numerator = s * (v2 * c[2] - f_px * c[1])
    denominator = v2 - v1
    nowhere = np.full(3, np.nan)
    if abs(denominator) <= 1e-9 * max(1.0, abs(v1), abs(v2)):
        return nowhere, np.nan, "v1 = v2 needs the markers at infinite depth"
    depth = numerator / denominator
    if not np.isfinite(depth) or depth <= 0.0:
        return nowhere, depth, f"it needs marker 1 behind the camera, at depth {depth:.3g} m"
    if depth - s * c[2] <= 0.0:
        depth_2 = depth - s * c[2]
        return nowhere, depth, f"it needs marker 2 behind the camera, at depth {depth_2:.3g} m"
    p_C1 = depth * np.array([u1 / f_px, v1 / f_px, 1.0])
    return np.asarray(p_WC, dtype=float) + R_WC @ p_C1, depth, None


def solve_target_placement(
    q0: np.ndarray,
    xi0_px: np.ndarray,
    target: TargetParams,
    f_px: float,
    kinematics: RobotKinematics,
    tolerance_px: float = 1e-6,
) -> TargetParams:
    """A copy of ``target`` whose x, y and mast height give ξ(0) = ``xi0_px``.

    The heading of ``target.initial_pose`` is kept; its x, y are replaced. The
    placement is :func:`placement_from_features`; :func:`features_of_target`
    checks that it reproduces ξ(0) within ``tolerance_px``.

    Raises
    ------
    ValueError
        If no placement reproduces ξ(0): one that needs the target behind the
        camera or below the floor, a mast outside :data:`MAST_HEIGHT_RANGE_M`,
        x or y beyond ±:data:`PLACEMENT_XY_LIMIT_M`, or v1 = v2.
    """
    kin = kinematics
    q0 = np.asarray(q0, dtype=float)
    xi0 = np.asarray(xi0_px, dtype=float)
    X_WC = kin.X_WC(q0)
    p_W1, _, problem = placement_from_features(
        X_WC.translation(), X_WC.rotation().matrix(), xi0, f_px
    )
    mast_height = p_W1[2] - MARKER_SEPARATION_M
    low, high = MAST_HEIGHT_RANGE_M
    if problem is None and mast_height < 0.0:
        problem = f"it needs the target below the floor (mast height {mast_height:.3g} m)"
    elif problem is None and not low <= mast_height <= high:
        problem = f"it needs a mast of {mast_height:.3g} m, outside [{low:g}, {high:g}] m"
    elif problem is None and np.max(np.abs(p_W1[:2])) > PLACEMENT_XY_LIMIT_M:
        problem = (
            f"it needs the target at x, y = {p_W1[0]:.3g}, {p_W1[1]:.3g} m, "
            f"beyond ±{PLACEMENT_XY_LIMIT_M:g} m"
        )
    if problem is None:
        error = np.max(np.abs(features_of_target(kin, q0, p_W1[:2], mast_height, f_px) - xi0))
        if not error <= tolerance_px:
            problem = f"the placement found reproduces it within {error:.3g} px only"
    if problem is not None:
        shown = lambda v: "[" + ", ".join(f"{float(x):.10g}" for x in v) + "]"  # noqa: E731
        raise ValueError(
            f"xi0_px {shown(xi0)}: no target placement reproduces it from q0 {shown(q0)} "
            f"({problem}): give a q0 whose camera can see such an image (--set q0=[...], "
            "docs/robots.md#scenarios-and-robots), or another xi0_px"
        )
    pose = [float(p_W1[0]), float(p_W1[1]), float(target.initial_pose[2])]
    return dataclasses.replace(target, initial_pose=pose, mast_height_m=float(mast_height))
