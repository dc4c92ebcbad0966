"""Placing the target so that the first image shows the paper's ξ(0).

The paper gives the initial features ξ(0) = [u1, v1, v2] but not where the
target stood. With the robot's q0 fixed, three unknowns — the target's x, y
and the height of its markers (the mast) — are solved so that the
noise-free projection of the markers equals ξ(0), by Gauss–Newton least
squares (:func:`scipy.optimize.least_squares`).
"""

from __future__ import annotations

import dataclasses

import numpy as np
from scipy.optimize import least_squares

from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.scenarios.target_motion import TargetParams, marker_positions
from mmvs_drake.vision.projection import project, select_features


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


def solve_target_placement(
    q0: np.ndarray,
    xi0_px: np.ndarray,
    target: TargetParams,
    f_px: float,
    tolerance_px: float = 1.0,
    kinematics: RobotKinematics | None = None,
    robot=None,
) -> TargetParams:
    """A copy of ``target`` whose x, y and mast height give ξ(0) = ``xi0_px``.

    The heading of ``target.initial_pose`` is kept; its x, y are the initial guess.

    Raises
    ------
    ValueError
        If no placement reproduces ξ(0) within ``tolerance_px`` (e.g. a ξ(0)
        that needs the target behind the camera or below the floor).
    """
    kin = kinematics or RobotKinematics(robot)
    q0 = np.asarray(q0, dtype=float)
    xi0 = np.asarray(xi0_px, dtype=float)

    def residual(x: np.ndarray) -> np.ndarray:
        xi = features_of_target(kin, q0, x[:2], x[2], f_px)
        return np.where(np.isfinite(xi), xi - xi0, 1e3)

    x0 = np.array([target.initial_pose[0], target.initial_pose[1], target.mast_height_m])
    sol = least_squares(residual, x0, bounds=([-50, -50, 0.05], [50, 50, 3.0]), x_scale=0.1)
    error = np.max(np.abs(residual(sol.x)))
    if not np.isfinite(error) or error > tolerance_px:
        shown = lambda v: "[" + ", ".join(f"{float(x):g}" for x in v) + "]"  # noqa: E731
        raise ValueError(
            f"xi0_px {shown(xi0)}: no target placement reproduces it within {tolerance_px} px "
            f"from q0 {shown(q0)} (best {error:.2f} px): give a q0 whose camera can see such "
            "an image (--set q0=[...], docs/robots.md#scenarios-and-robots), or another xi0_px"
        )
    pose = [float(sol.x[0]), float(sol.x[1]), float(target.initial_pose[2])]
    return dataclasses.replace(target, initial_pose=pose, mast_height_m=float(sol.x[2]))
