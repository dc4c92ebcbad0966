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
