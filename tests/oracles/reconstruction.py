"""The mast reconstruction in numpy (SVD and ``lstsq``): the oracle of
``reconstruction.reconstruct_markers_closed_form``."""

import numpy as np

from mmvs_drake.vision.reconstruction import (
    MIN_RAY_SINGULAR_RATIO,
    DegenerateReconstructionError,
)


def reconstruct_markers(
    features_px: np.ndarray, f_px: float, R_WC: np.ndarray, p_WC: np.ndarray, separation_m: float
) -> tuple[np.ndarray, np.ndarray]:
    """World positions (2, 3) and depths (2,) of the markers, as the closed form's contract:
    ``ᶜz_1 r_1 − ᶜz_2 r_2 = [0, 0, Δh]`` by least squares, the degeneracy test on the
    singular values of the unit rays, the same errors."""
    xi = np.asarray(features_px, dtype=float).reshape(4)
    if not np.all(np.isfinite(xi)):
        raise DegenerateReconstructionError(f"features_px are not finite: {list(xi)}")
    rays_C = np.column_stack([xi.reshape(2, 2) / f_px, np.ones(2)])  # rows [u/f, v/f, 1]
    r1, r2 = rays_C @ np.asarray(R_WC, dtype=float).T  # rows R_WC [u/f, v/f, 1]
    A = np.column_stack([r1, -r2])
    unit = A / np.linalg.norm(A, axis=0)
    s = np.linalg.svd(unit, compute_uv=False)
    if s[1] < MIN_RAY_SINGULAR_RATIO * s[0]:
        raise DegenerateReconstructionError(
            "the rays of the two markers are parallel (mast seen end-on or coincident features)"
        )
    b = np.array([0.0, 0.0, separation_m])
    depths, *_ = np.linalg.lstsq(A, b, rcond=None)
    if not np.all(depths > 0):
        raise DegenerateReconstructionError(
            f"reconstructed depths {list(depths)} put a marker behind the camera"
        )
    p_WM = np.asarray(p_WC, dtype=float) + depths[:, None] * np.vstack([r1, r2])
    return p_WM, depths
