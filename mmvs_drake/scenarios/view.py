"""What the camera sees at t = 0: the markers out of view, and why, in a sentence each."""

from __future__ import annotations

import numpy as np

from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.scenarios.scenario import Scenario
from mmvs_drake.scenarios.target_motion import marker_positions, target_state
from mmvs_drake.vision.projection import project, visible


def initial_view_problems(placed: Scenario, kinematics: RobotKinematics) -> list[str]:
    """Which markers of the target the camera does not see at t = 0, and why.

    Computed without noise from the initial configuration ``q0`` and the
    target's pose at t = 0 (of a scenario whose target is placed,
    :func:`~mmvs_drake.scenarios.scenario.place_target`),
    as the camera decides it (:func:`mmvs_drake.vision.projection.visible`).

    Returns
    -------
    One sentence per marker out of view, e.g. ``"marker 1 of the target is not
    in view at t = 0 (at u = 412 px, v = -80 px; the image spans ±320 × ±240 px)"``.
    """
    kin = kinematics
    camera = placed.camera_params
    pose, _ = target_state(0.0, placed.target)
    p_WM = marker_positions(pose, placed.target.mast_height_m)
    X_CW = kin.X_WC(np.asarray(placed.q0, dtype=float)).inverse()
    p_CM = np.array([X_CW.multiply(p) for p in p_WM])
    seen = visible(p_CM, camera.focal_px, camera.width_px, camera.height_px, camera.min_depth_m)
    problems = []
    for k in np.flatnonzero(~seen):
        depth = float(p_CM[k, 2])
        if not depth > 0:
            why = f"it is behind the camera, at depth {depth:.2f} m"
        elif not depth > camera.min_depth_m:
            why = (
                f"at depth {depth:.3f} m, nearer than camera.min_depth_m = {camera.min_depth_m:g}"
            )
        else:
            u, v = project(p_CM[k : k + 1], camera.focal_px)[0]
            why = (
                f"at u = {u:.0f} px, v = {v:.0f} px; the image spans "
                f"±{camera.width_px / 2:g} × ±{camera.height_px / 2:g} px"
            )
        problems.append(f"marker {k + 1} of the target is not in view at t = 0 ({why})")
    return problems
