"""Line of sight from the camera to the markers: analytic segment tests, plain numpy.

The geometric camera (``camera.py``, ``CameraParams.occlusion``) asks, for each
marker, whether the segment from the camera's origin to the marker's centre
crosses an occluder: a vertical cylinder standing on the floor (the scenario's
obstacle, ``mmvs_drake.robot.models.add_obstacle``) or another marker's
sphere. The rendered camera needs none of this: it sees what it sees.

Frames: every point is in W (m), z up, the floor at z = 0.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

#: A vertical cylinder on the floor: (centre of its axis (x, y) in W (m), radius (m), height (m)).
Cylinder = tuple[Sequence[float], float, float]


def _interval(lo: float, hi: float, a: float, b: float) -> tuple[float, float]:
    """The intersection of the intervals [lo, hi] and [a, b] (empty when lo > hi)."""
    return max(lo, a), min(hi, b)


def segment_hits_cylinder(
    p0: np.ndarray, p1: np.ndarray, center_xy: Sequence[float], radius: float, height: float
) -> bool:
    """Whether the segment p0 → p1 (W, m) meets the solid vertical cylinder.

    The cylinder's axis is the vertical line through ``center_xy``, its body the
    points within ``radius`` of it with 0 <= z <= ``height``. With P(s) = p0 + s·d,
    s ∈ [0, 1], the horizontal condition |P_xy(s) − c|² <= r² is a quadratic
    interval in s and the height condition a linear one; the segment hits the
    cylinder when the two intervals and [0, 1] share a point.
    """
    p0, p1 = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float)
    d = p1 - p0
    w = p0[:2] - np.asarray(center_xy, dtype=float)
    a, b, c = d[:2] @ d[:2], 2.0 * (w @ d[:2]), w @ w - radius**2
    lo, hi = 0.0, 1.0
    if a < 1e-15:
        if c > 0:
            return False
    else:
        disc = b * b - 4.0 * a * c
        if disc < 0:
            return False
        root = np.sqrt(disc)
        lo, hi = _interval(lo, hi, (-b - root) / (2 * a), (-b + root) / (2 * a))
    if abs(d[2]) < 1e-15:
        if not 0.0 <= p0[2] <= height:
            return False
    else:
        s_floor, s_top = -p0[2] / d[2], (height - p0[2]) / d[2]
        lo, hi = _interval(lo, hi, min(s_floor, s_top), max(s_floor, s_top))
    return bool(lo <= hi)


def segment_hits_sphere(p0: np.ndarray, p1: np.ndarray, center: np.ndarray, radius: float) -> bool:
    """Whether the segment p0 → p1 (W, m) passes within ``radius`` of ``center``."""
    p0, d = np.asarray(p0, dtype=float), np.asarray(p1, dtype=float) - np.asarray(p0, dtype=float)
    w = np.asarray(center, dtype=float) - p0
    s = np.clip((w @ d) / (d @ d), 0.0, 1.0) if d @ d > 0 else 0.0
    return float(np.linalg.norm(w - s * d)) < radius


def occluded_markers(
    p_WC: np.ndarray,
    p_WM: np.ndarray,
    cylinders: Sequence[Cylinder] = (),
    marker_radius_m: float = 0.0,
) -> np.ndarray:
    """Which markers (r,) are hidden from the camera at p_WC (3, m, W).

    Parameters
    ----------
    p_WC : the camera's origin in W (m).
    p_WM : (r, 3) the markers' centres in W (m).
    cylinders : vertical cylinders on the floor that block the view (:data:`Cylinder`).
    marker_radius_m : radius of the markers' spheres (m); with > 0 a marker also
        hides another one whose line of sight passes through it.

    Returns
    -------
    hidden : (r,) bool, True where the line of sight to the marker's centre is blocked.
    """
    p_WM = np.asarray(p_WM, dtype=float).reshape(-1, 3)
    hidden = np.zeros(len(p_WM), dtype=bool)
    for i, p in enumerate(p_WM):
        hidden[i] = any(segment_hits_cylinder(p_WC, p, c, r, h) for c, r, h in cylinders)
        if marker_radius_m > 0 and not hidden[i]:
            others = (q for j, q in enumerate(p_WM) if j != i)
            hidden[i] = any(segment_hits_sphere(p_WC, p, q, marker_radius_m) for q in others)
    return hidden
