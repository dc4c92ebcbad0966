"""The true features: the markers projected from the true camera pose, for judging a run.

A camera's ``features_px`` carry its noise, its latency, its dropped frames and (rendered)
its detector's errors; what a run should be judged on is where the target really is in
the image. :class:`TrueFeatures` projects the true marker positions from the true camera
pose with the same pinhole (:func:`~mmvs_drake.vision.projection.project`), continuously,
with no noise, no latency and no field-of-view or occlusion test (a marker out of view
still has a true pixel position). It is ground truth: the station exports it as
``features_true_px`` among its truth ports, never a controller's input
(:data:`~mmvs_drake.control.interface.TRUTH_PORTS`).
"""

from __future__ import annotations

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, LeafSystem

from mmvs_drake.checks import require_positive
from mmvs_drake.vision.projection import NUM_MARKERS, project


def true_features_px(
    R_WC: np.ndarray, p_WC: np.ndarray, p_WM: np.ndarray, f_px: float
) -> np.ndarray:
    """``[u1, v1, u2, v2, …]`` (px from the principal point) of the markers, noise-free.

    Parameters
    ----------
    R_WC, p_WC : orientation (3×3) and position (3,, m) of the camera frame C in W.
    p_WM : (r, 3) or (3r,) world positions of the markers (m), marker 1 first.
    f_px : focal length (px).

    Returns
    -------
    (2r,) pixels; NaN for a marker at or behind the camera's plane (ᶜz <= 0), which has
    no image.
    """
    p_WM = np.asarray(p_WM, dtype=float).reshape(-1, 3)
    p_CM = (p_WM - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ np.asarray(R_WC)
    xi = project(p_CM, f_px)
    xi[p_CM[:, 2] <= 0.0] = np.nan
    return xi.reshape(-1)


class TrueFeatures(LeafSystem):
    """Drake adapter of :func:`true_features_px` (no state, direct feedthrough).

    Input ports
    -----------
    X_WC : abstract ``RigidTransform``, the true pose of the camera frame C in W.
    p_WM : (3r) true world positions of the markers (m), marker 1 first.

    Output ports
    ------------
    features_true_px : (2r) ``[u1, v1, u2, v2, …]`` (px), NaN behind the camera.
    """

    def __init__(self, focal_px: float, num_markers: int = NUM_MARKERS):
        super().__init__()
        require_positive("focal_px", focal_px)
        self._f = float(focal_px)
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._p_WM = self.DeclareVectorInputPort("p_WM", 3 * num_markers)
        self.DeclareVectorOutputPort("features_true_px", 2 * num_markers, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        X_WC: RigidTransform = self._X_WC.Eval(context)
        output.SetFromVector(
            true_features_px(
                X_WC.rotation().matrix(), X_WC.translation(), self._p_WM.Eval(context), self._f
            )
        )


def true_tag_poses(
    R_WC: np.ndarray, p_WC: np.ndarray, p_WM: np.ndarray, psi_rad: float
) -> np.ndarray:
    """(r, 12) the true poses of the tags' frames G in C: ``R_CG`` row by row (9), then
    ``p_CG`` (3, m), marker 1 first (the frames of :mod:`~mmvs_drake.vision.markers`).

    Parameters
    ----------
    R_WC, p_WC : the camera frame C in W (3×3, 3 m).
    p_WM : (r, 3) or (3r,) the tags' centres in W (m).
    psi_rad : the target's heading (rad).
    """
    from mmvs_drake.vision.markers import tag_rotations_W

    R_CW = np.asarray(R_WC, dtype=float).T
    centres = np.asarray(p_WM, dtype=float).reshape(-1, 3)
    p_CG = (centres - np.asarray(p_WC, dtype=float).reshape(1, 3)) @ R_CW.T
    R_CG = R_CW @ tag_rotations_W(psi_rad)
    return np.hstack([np.tile(R_CG.reshape(1, 9), (len(centres), 1)), p_CG])


class TrueTagPoses(LeafSystem):
    """Drake adapter of :func:`true_tag_poses` (no state, direct feedthrough): the truth
    a pose estimate from a tag is judged on (for spheres, the frames tags would have).

    Input ports
    -----------
    X_WC : abstract ``RigidTransform``, the true pose of the camera frame C in W.
    p_WM : (3r) true world positions of the markers (m), marker 1 first.
    target_positions : (4) the target's ``[x, y, ψ, mast_height]``.

    Output ports
    ------------
    tag_poses_true : (12r) ``[R_CG (9, row-major), p_CG (3, m)]`` per marker.
    """

    def __init__(self, num_markers: int = NUM_MARKERS):
        super().__init__()
        self._X_WC = self.DeclareAbstractInputPort("X_WC", AbstractValue.Make(RigidTransform()))
        self._p_WM = self.DeclareVectorInputPort("p_WM", 3 * num_markers)
        self._positions = self.DeclareVectorInputPort("target_positions", 4)
        self.DeclareVectorOutputPort("tag_poses_true", 12 * num_markers, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        X_WC: RigidTransform = self._X_WC.Eval(context)
        psi = float(self._positions.Eval(context)[2])
        poses = true_tag_poses(
            X_WC.rotation().matrix(), X_WC.translation(), self._p_WM.Eval(context), psi
        )
        output.SetFromVector(poses.reshape(-1))
