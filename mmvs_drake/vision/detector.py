"""Colour-marker detector: features of the target's markers from a colour image.

The mathematics is :func:`detect_markers` (numpy, and OpenCV for the image operations:
connected components, dilation and erosion, the convex hull, the moments);
:class:`MarkerDetector` is the thin Drake adapter with the output ports and timing of
:class:`mmvs_drake.vision.camera.GeometricCamera`, so the rest of the diagram does not
know whether its features come from geometry or from rendered images.

Pixels: an image is an array ``(H, W, 4)`` (RGBA, uint8), row 0 at the top, the centre
of the pixel in row ``i`` and column ``j`` at ``(j, i)``. Features are pixels from the
principal point at the image centre, u right, v down: ``u = j − (W − 1)/2``,
``v = i − (H − 1)/2`` (the centre of a 640×480 image lies between the columns 319 and
320): the convention of ``projection.project``, which ``rendered_camera.camera_info``
gives Drake's intrinsics.

One marker:

1. colour: a pixel belongs to marker k when the angle between its RGB vector and the
   marker's colour is at most ``max_color_angle_deg`` and its brightest channel is at
   least ``min_value``;
2. blob: the largest 8-connected component of those pixels, filled to its convex hull;
3. centroid: the area-weighted mean of the pixel centres, the pixels at the blob's edge
   weighted by their coverage (:func:`edge_weights`), the others by 1.

A marker that is not valid has NaN features. Not valid: *absent* (area below
``min_area_px``), *leaving the image* (the blob touches the border), or, when both
markers passed those rules, *partly occluded*: its area is below
``min_area_fraction`` of ``π·(radius_to_separation·d12)²``, d12 the pixel distance
between the two centroids.

:class:`MarkerDetector` runs :func:`track_markers`: each marker is looked for first in a
region around its blob of the previous frame, with the same numbers as
:func:`detect_markers` on the whole image, which stays the reference.

Accuracy figures and the reasons for the thresholds: docs/paper.md#detector-design.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.systems.framework import Context, DiscreteValues
from pydrake.systems.sensors import ImageRgba8U

from mmvs_drake.checks import require_nonnegative, require_positive
from mmvs_drake.robot.models import MARKER_COLORS_RGB, MARKER_RADIUS_M, MARKER_SEPARATION_M
from mmvs_drake.vision.camera import (
    DETECTOR_MIN_AREA_PX,
    CameraParams,
    FeatureCamera,
    pixel_noise,
)

#: The 3×3 structuring element of 8-connected dilation and erosion.
_KERNEL = np.ones((3, 3), dtype=np.uint8)
#: Margin (px) of the window around a blob used by :func:`edge_weights`.
EDGE_MARGIN_PX = 3


@dataclass
class DetectorParams:
    """Thresholds of the colour-marker detector (why: docs/paper.md#detector-design).

    Attributes
    ----------
    max_color_angle_deg : largest angle (deg, < 90) in RGB space between a pixel and
        the marker's colour.
    min_value : smallest brightest channel of a marker pixel, as a fraction of
        255 (pixels darker than this are too quantized to judge their colour).
    min_area_px : smallest blob area (px) of a valid marker.
    min_area_fraction : smallest ratio (0…1) of a marker's blob area to the area
        ``π·(radius_to_separation·d12)²`` expected from the distance d12 (px)
        between the blobs of markers 1 and 2; 0 disables the rule.
    radius_to_separation : marker radius over the distance between the
        markers' centres (``MARKER_RADIUS_M / MARKER_SEPARATION_M`` = 0.1).
    reject_border : whether a blob touching the image border is invalid.
    subpixel_edges : whether the pixels at a blob's edge weigh their
        fractional coverage (:func:`edge_weights`) instead of 0 or 1.
    fill_convex : whether a blob is filled to its convex hull before its
        centroid is taken (:func:`convex_fill`: notches bitten by the mast).
    unmix_tolerance : largest residual of the edge unmixing, as a fraction
        of 255, for its coverage to be trusted.
    region_margin_px : margin (px) of the region around a marker's last blob
        in which :func:`track_markers` looks for it in the next frame (0: always
        search the whole image); it must exceed ``EDGE_MARGIN_PX``. It sets the
        speed, not the result: a marker outside its region is found by the
        full-frame search.
    """

    max_color_angle_deg: float = 8.0
    min_value: float = 0.08
    min_area_px: int = DETECTOR_MIN_AREA_PX
    min_area_fraction: float = 0.8
    radius_to_separation: float = MARKER_RADIUS_M / MARKER_SEPARATION_M
    reject_border: bool = True
    subpixel_edges: bool = True
    fill_convex: bool = True
    unmix_tolerance: float = 0.05
    region_margin_px: int = 48

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "detector") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        require_positive(f"{prefix}.max_color_angle_deg", self.max_color_angle_deg)
        if self.max_color_angle_deg >= 90.0:
            raise ValueError(
                f"{prefix}.max_color_angle_deg must be < 90, got {self.max_color_angle_deg!r}"
            )
        require_nonnegative(f"{prefix}.min_value", self.min_value)
        if self.min_value > 1.0:
            raise ValueError(f"{prefix}.min_value must be <= 1, got {self.min_value!r}")
        if isinstance(self.min_area_px, bool) or not isinstance(
            self.min_area_px, int | np.integer
        ):
            raise ValueError(f"{prefix}.min_area_px must be an integer, got {self.min_area_px!r}")
        if self.min_area_px < 1:
            raise ValueError(f"{prefix}.min_area_px must be >= 1, got {self.min_area_px!r}")
        require_nonnegative(f"{prefix}.min_area_fraction", self.min_area_fraction)
        if self.min_area_fraction > 1.0:
            raise ValueError(
                f"{prefix}.min_area_fraction must be <= 1, got {self.min_area_fraction!r}"
            )
        require_positive(f"{prefix}.radius_to_separation", self.radius_to_separation)
        for name in ("reject_border", "subpixel_edges", "fill_convex"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be a bool, got {getattr(self, name)!r}")
        require_positive(f"{prefix}.unmix_tolerance", self.unmix_tolerance)
        margin = self.region_margin_px
        if isinstance(margin, bool) or not isinstance(margin, int | np.integer):
            raise ValueError(f"{prefix}.region_margin_px must be an integer, got {margin!r}")
        if margin != 0 and margin <= EDGE_MARGIN_PX:
            raise ValueError(
                f"{prefix}.region_margin_px must be 0 (off) or > EDGE_MARGIN_PX = "
                f"{EDGE_MARGIN_PX}, got {margin!r}"
            )


@dataclass
class Blob:
    """The largest connected component of one marker's colour mask.

    Attributes
    ----------
    area_px : area (px): the number of its pixels, edge pixels counted by
        their coverage when sub-pixel edges are on (0 when no pixel has the
        colour).
    centroid_px : ``[u, v]`` (px) from the principal point (NaN if empty).
    touches_border : whether a pixel of the blob is on the image border.
    box_px : ``(row0, row1, col0, col1)``, the rows ``row0 <= i < row1`` and
        columns ``col0 <= j < col1`` (pixel indices of the image) that hold the
        blob's pixels; ``(0, 0, 0, 0)`` if empty.
    """

    area_px: float
    centroid_px: np.ndarray
    touches_border: bool
    box_px: tuple[int, int, int, int] = (0, 0, 0, 0)


def _as_colors(colors_rgb: Sequence[Sequence[float]] | np.ndarray) -> np.ndarray:
    colors = np.asarray(colors_rgb, dtype=float)
    if colors.ndim != 2 or colors.shape[1] != 3:
        raise ValueError(f"colors_rgb must have shape (r, 3), got {colors.shape}")
    norms = np.linalg.norm(colors, axis=1)
    if np.any(~np.isfinite(norms)) or np.any(norms <= 0):
        raise ValueError("colors_rgb must be finite and non-zero")
    return colors / norms[:, None]


def _check_image(rgba: np.ndarray) -> np.ndarray:
    image = np.asarray(rgba)
    if image.ndim != 3 or image.shape[2] not in (3, 4):
        raise ValueError(f"rgba must have shape (H, W, 4) or (H, W, 3), got {image.shape}")
    return image


def sphere_image_ellipse(
    p_CS: np.ndarray, radius_m: float, f_px: float
) -> tuple[np.ndarray, float, float]:
    """The image of a sphere under the pinhole ``ξ = f·[x/z, y/z]``: an ellipse.

    The sphere (centre S, radius R) is seen inside the cone of half-angle
    ``ρ = asin(R/|p_CS|)`` around the line of sight ŝ = p_CS/|p_CS|, which makes
    the angle α with the optical axis. The ellipse's major axis is radial
    (along the image direction of ŝ), its edges there at ``f·tan(α ± ρ)``, so

        centre = f·(tan(α + ρ) + tan(α − ρ))/2 = f·sin 2α / (cos 2α + cos 2ρ)
        a = f·sin ρ cos ρ / (cos²α − sin²ρ)   (radial semi-axis)
        b = f·sin ρ / sqrt(cos²α − sin²ρ)    (tangential semi-axis)

    The filled ellipse's area centroid is its centre, farther from the principal
    point than the projection ``f·tan α`` of S: the perspective bias of a centroid
    detector (docs/paper.md#detector-design).

    Parameters
    ----------
    p_CS : (3,) position of the sphere's centre in the camera frame C (m).
    radius_m : sphere radius R (m), smaller than |p_CS|.
    f_px : focal length (px).

    Returns
    -------
    centre_px : (2,) ``[u, v]`` of the ellipse centre (px from the principal point).
    a_px, b_px : radial and tangential semi-axes (px).

    Raises
    ------
    ValueError
        If the sphere is not entirely in front of the camera (α + ρ ≥ 90°).
    """
    p = np.asarray(p_CS, dtype=float).reshape(3)
    require_positive("radius_m", radius_m)
    require_positive("f_px", f_px)
    d = float(np.linalg.norm(p))
    if d <= radius_m:
        raise ValueError(f"the camera is inside the sphere (|p_CS| = {d} <= {radius_m})")
    rho = np.arcsin(radius_m / d)
    lateral = float(np.hypot(p[0], p[1]))
    alpha = np.arctan2(lateral, p[2])
    if alpha + rho >= 0.5 * np.pi:
        raise ValueError("the sphere must lie entirely in front of the camera (α + ρ < 90°)")
    radial = 0.5 * (np.tan(alpha + rho) + np.tan(alpha - rho))
    direction = p[:2] / lateral if lateral > 0 else np.zeros(2)
    k = np.cos(alpha) ** 2 - np.sin(rho) ** 2
    a = f_px * np.sin(rho) * np.cos(rho) / k
    b = f_px * np.sin(rho) / np.sqrt(k)
    return f_px * radial * direction, float(a), float(b)


def color_masks(
    rgba: np.ndarray,
    colors_rgb: Sequence[Sequence[float]] | np.ndarray,
    params: DetectorParams | None = None,
) -> np.ndarray:
    """Colour masks (r, H, W) of the markers (step 1 of the module docstring).

    Parameters
    ----------
    rgba : (H, W, 4) or (H, W, 3) uint8 image.
    colors_rgb : (r, 3) marker colours (any positive scale).
    params : thresholds (defaults if None).
    """
    params = params if params is not None else DetectorParams()
    image = _check_image(rgba)
    colors = _as_colors(colors_rgb).astype(np.float32)
    # Per-channel float32 arithmetic (no (H·W, 3) temporaries): the angle test
    # p·ĉ >= cos(θmax)·|p| is squared, with p·ĉ > 0.
    r, g, b = (image[:, :, k].astype(np.float32) for k in range(3))
    norm2_cos2 = r * r
    norm2_cos2 += g * g
    norm2_cos2 += b * b
    norm2_cos2 *= np.float32(np.cos(np.radians(params.max_color_angle_deg)) ** 2)
    brightest = np.maximum(np.maximum(image[:, :, 0], image[:, :, 1]), image[:, :, 2])
    bright = brightest >= np.float32(255.0 * params.min_value)
    masks = np.empty((colors.shape[0], *image.shape[:2]), dtype=bool)
    for k, c in enumerate(colors):
        dot = c[0] * r + c[1] * g + c[2] * b
        masks[k] = (dot > 0) & (dot * dot >= norm2_cos2) & bright
    return masks


def largest_component(mask: np.ndarray) -> np.ndarray:
    """Boolean mask (H, W) of the largest 8-connected component of ``mask``.

    Only the bounding box of the mask's pixels is labelled (exact: every
    component lies inside it), by ``cv2.connectedComponentsWithStats``. An empty
    mask gives an empty mask.
    """
    import cv2

    out = np.zeros_like(mask, dtype=bool)
    rows_any = np.flatnonzero(mask.any(axis=1))
    if rows_any.size == 0:
        return out
    cols_any = np.flatnonzero(mask.any(axis=0))
    r0, r1 = rows_any[0], rows_any[-1] + 1
    c0, c1 = cols_any[0], cols_any[-1] + 1
    crop = np.ascontiguousarray(mask[r0:r1, c0:c1], dtype=np.uint8)
    count, labels, stats, _ = cv2.connectedComponentsWithStats(crop, connectivity=8)
    if count > 2:
        largest = 1 + int(np.argmax(stats[1:, cv2.CC_STAT_AREA]))
        out[r0:r1, c0:c1] = labels == largest
    else:
        out[r0:r1, c0:c1] = crop.astype(bool)
    return out


def _local_background(
    blob: np.ndarray, dilated: np.ndarray, ii: np.ndarray, jj: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """For each edge pixel (ii, jj), the first pixel outward from the blob's centroid that
    is beyond the ring (``dilated``), and whether one was found within the margin."""
    h, w = blob.shape
    ci, cj = np.nonzero(blob)
    di, dj = ii - ci.mean(), jj - cj.mean()
    norm = np.hypot(di, dj)
    norm[norm == 0] = 1.0
    si, sj = np.rint(di / norm).astype(int), np.rint(dj / norm).astype(int)
    bi, bj = ii.copy(), jj.copy()
    usable = np.zeros(ii.size, dtype=bool)
    for k in range(1, EDGE_MARGIN_PX + 1):
        ki, kj = ii + k * si, jj + k * sj
        inside = (ki >= 0) & (ki < h) & (kj >= 0) & (kj < w)
        ki, kj = np.clip(ki, 0, h - 1), np.clip(kj, 0, w - 1)
        found = ~usable & inside & ~dilated[ki, kj]
        bi[found], bj[found] = ki[found], kj[found]
        usable |= found
    return bi, bj, usable


def _unmix(
    p: np.ndarray, b: np.ndarray, color: np.ndarray, usable: np.ndarray, params: DetectorParams
) -> tuple[np.ndarray, np.ndarray]:
    """Coverage a = 1 − β of ``p ≈ α c + β b`` per pixel (rows of p, b: RGB), and whether
    the unmixing is trusted (see :func:`edge_weights`)."""
    c = np.asarray(color, dtype=np.float64).reshape(3)
    # Per-pixel 2×2 normal equations of p ≈ α c + β b (|c| = 1).
    cb = b @ c
    bb = np.einsum("ij,ij->i", b, b)
    pc = p @ c
    pb = np.einsum("ij,ij->i", p, b)
    det = bb - cb * cb
    ok = usable & (det > 1e-6 * np.maximum(bb, 1.0))
    det = np.where(ok, det, 1.0)
    alpha = (bb * pc - cb * pb) / det
    beta = (pb - cb * pc) / det
    residual = np.linalg.norm(p - alpha[:, None] * c - beta[:, None] * b, axis=1)
    a = np.clip(1.0 - beta, 0.0, 1.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        brightness = np.where(a > 0, alpha / a, 0.0)
    trusted = (
        ok
        & (residual <= 255.0 * params.unmix_tolerance)
        & ((a == 0.0) | (brightness >= 255.0 * params.min_value))
    )
    return a, trusted


def edge_weights(
    window: np.ndarray, blob: np.ndarray, color: np.ndarray, params: DetectorParams
) -> np.ndarray:
    """Fractional coverage (0..1) of the pixels of a window around one blob.

    ``window`` (h, w, 3 or 4, uint8; the first three channels are used) and
    ``blob`` (h, w) bool are a window of the image around the blob with a
    margin of ``EDGE_MARGIN_PX`` px where the image allows. Pixels of the
    blob's interior (all 8 neighbours in the blob) weigh 1 and pixels farther
    than one pixel from the blob weigh 0. A pixel of the edge band in between
    (the blob's boundary pixels and the ring of pixels around it) is unmixed
    as ``p = α·ĉ + β·b``, ĉ the unit marker colour and b its *local*
    background: the first pixel beyond the ring on the way out from the
    blob's centroid (8-neighbour steps, at most ``EDGE_MARGIN_PX``). Least
    squares in (α, β) give the coverage ``a = 1 − β`` clipped to [0, 1]
    (docs/paper.md#detector-design).

    The unmixing is trusted only when it explains the pixel (residual at most
    ``unmix_tolerance`` of 255), the marker brightness it implies, ``α/a``, is at
    least ``min_value``, and the local background lies beyond the ring; otherwise
    the pixel keeps its binary weight (1 in the blob, 0 outside).
    """
    blob = np.asarray(blob, dtype=bool)
    weights = blob.astype(np.float64)
    dilated, interior = _dilate(blob), _erode(blob, border_in_blob=True)
    ii, jj = np.nonzero(dilated & ~interior)
    if ii.size == 0:
        return weights
    bi, bj, usable = _local_background(blob, dilated, ii, jj)
    rgb = np.asarray(window)[:, :, :3].astype(np.float64)
    a, trusted = _unmix(rgb[ii, jj], rgb[bi, bj], color, usable, params)
    weights[ii[trusted], jj[trusted]] = a[trusted]
    return weights


def _dilate(blob: np.ndarray) -> np.ndarray:
    """The 8-connected dilation of ``blob`` (bool), nothing beyond the border (``cv2.dilate``)."""
    import cv2

    u8 = np.ascontiguousarray(blob, dtype=np.uint8)
    return cv2.dilate(u8, _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=0).astype(bool)


def _erode(blob: np.ndarray, border_in_blob: bool) -> np.ndarray:
    """The 8-connected erosion of ``blob`` (bool), the pixels beyond the border counted in
    the blob (``border_in_blob``) or not (``cv2.erode``)."""
    import cv2

    u8 = np.ascontiguousarray(blob, dtype=np.uint8)
    value = 1 if border_in_blob else 0
    return cv2.erode(u8, _KERNEL, borderType=cv2.BORDER_CONSTANT, borderValue=value).astype(bool)


def convex_fill(blob: np.ndarray) -> np.ndarray:
    """``blob`` (h, w) bool plus the pixels whose centres lie in the convex hull of its pixels.

    The image of a sphere is convex: filling restores a notch bitten out of its rim by
    the target's mast, and leaves a straight cut (an obstacle's edge) and a digitized
    disc unchanged (docs/paper.md#detector-design). The hull is ``cv2.convexHull`` of the
    blob's boundary pixels; a pixel is in it when its centre is on the inner side of every
    edge (a tolerance of 1e-9 px keeps the pixels on the hull).
    """
    import cv2

    blob = np.asarray(blob, dtype=bool)
    boundary = blob & ~_erode(blob, border_in_blob=False)
    ii, jj = np.nonzero(boundary)
    if ii.size < 3 or np.ptp(ii) == 0 or np.ptp(jj) == 0:
        return blob
    points = np.column_stack([jj, ii]).astype(np.float32)
    hull = cv2.convexHull(points, clockwise=False).reshape(-1, 2).astype(np.float64)
    if len(hull) < 3:
        return blob
    r0, r1, c0, c1 = ii.min(), ii.max() + 1, jj.min(), jj.max() + 1
    gi, gj = np.mgrid[r0:r1, c0:c1]
    grid = np.column_stack([gj.ravel(), gi.ravel()]).astype(float)
    # Edge a → b of the hull: inside where the cross product (b − a) × (x − a) has the
    # sign of the hull's orientation (its signed area).
    edges = np.roll(hull, -1, axis=0) - hull
    area = 0.5 * np.sum(
        hull[:, 0] * np.roll(hull, -1, axis=0)[:, 1] - np.roll(hull, -1, axis=0)[:, 0] * hull[:, 1]
    )
    sign = 1.0 if area > 0 else -1.0
    lengths = np.hypot(edges[:, 0], edges[:, 1])
    cross = (
        edges[None, :, 0] * (grid[:, None, 1] - hull[None, :, 1])
        - edges[None, :, 1] * (grid[:, None, 0] - hull[None, :, 0])
    ) / lengths[None, :]
    inside = np.all(sign * cross >= -1e-9, axis=1)
    out = blob.copy()
    out[r0:r1, c0:c1] |= inside.reshape(gi.shape)
    return out


def largest_blob(
    mask: np.ndarray,
    rgba: np.ndarray | None = None,
    color: np.ndarray | None = None,
    params: DetectorParams | None = None,
) -> Blob:
    """Largest 8-connected component of ``mask`` (H, W): its area and area centroid.

    The component is first filled to its convex hull (:func:`convex_fill`,
    if ``params.fill_convex``). Without ``rgba`` (or with
    ``params.subpixel_edges`` false) every pixel then weighs 1; with the image
    ``rgba`` (H, W, 4) and the unit marker ``color`` the pixels at its edge
    weigh their fractional coverage (:func:`edge_weights`; the filled-in
    pixels keep weight 1), which makes the centroid of an anti-aliased image
    sub-pixel accurate. ``area_px`` is the sum of the weights and the centroid
    is the weighted mean of the pixel centres, ``[u, v]`` from the image centre
    ``((W − 1)/2, (H − 1)/2)``.
    """
    return component_blob(largest_component(mask), rgba, color, params)


def _box(component: np.ndarray, origin: tuple[int, int]) -> tuple[int, int, int, int] | None:
    """``(row0, row1, col0, col1)`` of the pixels of ``component`` in image indices, or None."""
    rows_any = np.flatnonzero(component.any(axis=1))
    if rows_any.size == 0:
        return None
    cols_any = np.flatnonzero(component.any(axis=0))
    oi, oj = origin
    return (
        int(rows_any[0] + oi),
        int(rows_any[-1] + 1 + oi),
        int(cols_any[0] + oj),
        int(cols_any[-1] + 1 + oj),
    )


def component_blob(
    component: np.ndarray,
    rgba: np.ndarray | None = None,
    color: np.ndarray | None = None,
    params: DetectorParams | None = None,
    *,
    origin: tuple[int, int] = (0, 0),
    image_shape: tuple[int, int] | None = None,
) -> Blob:
    """Area and area centroid of one connected ``component`` (bool), as :func:`largest_blob`.

    ``component`` and ``rgba`` may be a region of a larger image: ``origin`` is
    the (row, column) of the region's top-left pixel in the image and
    ``image_shape`` the image's (H, W) (default: the region is the image). The
    centroid, the box and the border test are then those of the image, and the
    numbers are exactly those of the whole image, provided that the region
    holds the window of the component (its box grown by ``EDGE_MARGIN_PX``,
    clipped to the image): :func:`track_markers` checks that.
    """
    import cv2

    params = params if params is not None else DetectorParams()
    h, w = component.shape if image_shape is None else image_shape
    box = _box(component, origin)
    if box is None:
        return Blob(0.0, np.full(2, np.nan), False)
    touches = bool(box[0] == 0 or box[2] == 0 or box[1] == h or box[3] == w)
    margin = EDGE_MARGIN_PX
    r0, r1 = max(box[0] - margin, 0), min(box[1] + margin, h)
    c0, c1 = max(box[2] - margin, 0), min(box[3] + margin, w)
    oi, oj = origin
    window = component[r0 - oi : r1 - oi, c0 - oj : c1 - oj]
    if params.fill_convex:
        filled = convex_fill(window)
        added = filled & ~window
        window = filled
    if rgba is not None and params.subpixel_edges:
        weights = edge_weights(rgba[r0 - oi : r1 - oi, c0 - oj : c1 - oj], window, color, params)
        if params.fill_convex:
            weights[added] = 1.0
    else:
        weights = window.astype(np.float64)
    moments = cv2.moments(np.ascontiguousarray(weights, dtype=np.float64))
    total = float(moments["m00"])
    centroid = np.array(
        [
            moments["m10"] / total + c0 - 0.5 * (w - 1),
            moments["m01"] / total + r0 - 0.5 * (h - 1),
        ]
    )
    return Blob(total, centroid, touches, box)


def detect_blobs(
    rgba: np.ndarray,
    colors_rgb: Sequence[Sequence[float]] | np.ndarray = MARKER_COLORS_RGB,
    params: DetectorParams | None = None,
) -> list[Blob]:
    """The largest blob of each marker colour (marker 1 first), before validity rules."""
    params = params if params is not None else DetectorParams()
    colors = _as_colors(colors_rgb)
    masks = color_masks(rgba, colors, params)
    return [
        largest_blob(mask, rgba, color, params) for mask, color in zip(masks, colors, strict=True)
    ]


def marker_validity(blobs: Sequence[Blob], params: DetectorParams | None = None) -> np.ndarray:
    """Validity (r,) bool of the blobs by the rules of the module docstring."""
    params = params if params is not None else DetectorParams()
    valid = np.array(
        [
            b.area_px >= params.min_area_px and not (params.reject_border and b.touches_border)
            for b in blobs
        ],
        dtype=bool,
    )
    if len(blobs) >= 2 and valid[0] and valid[1] and params.min_area_fraction > 0:
        d12 = float(np.linalg.norm(blobs[0].centroid_px - blobs[1].centroid_px))
        expected = np.pi * (params.radius_to_separation * d12) ** 2
        for k in (0, 1):
            if blobs[k].area_px < params.min_area_fraction * expected:
                valid[k] = False
    return valid


def detect_markers(
    rgba: np.ndarray,
    colors_rgb: Sequence[Sequence[float]] | np.ndarray = MARKER_COLORS_RGB,
    params: DetectorParams | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """Features and validity of the markers in one colour image.

    Parameters
    ----------
    rgba : (H, W, 4) uint8 image (row 0 at the top), e.g. ``ImageRgba8U.data``.
    colors_rgb : (r, 3) colours of the markers, marker 1 first (default: the
        model's red and blue, ``MARKER_COLORS_RGB``).
    params : thresholds (defaults if None).

    Returns
    -------
    features_px : (2r,) ``[u1, v1, u2, v2, …]`` (px from the principal point
        at the image centre, u right, v down); NaN for an invalid marker.
    valid : (r,) 1.0 if the marker is seen whole, else 0.0.
    """
    params = params if params is not None else DetectorParams()
    blobs = detect_blobs(rgba, colors_rgb, params)
    valid = marker_validity(blobs, params)
    features = np.full((len(blobs), 2), np.nan)
    for k, blob in enumerate(blobs):
        if valid[k]:
            features[k] = blob.centroid_px
    return features.reshape(-1), valid.astype(float)


def marker_regions(
    blobs: Sequence[Blob], valid: np.ndarray, image_shape: tuple[int, int], margin_px: int
) -> np.ndarray:
    """Regions (r, 4) int ``[row0, row1, col0, col1)`` in which to look for the markers next.

    The region of a valid marker is the box of its blob grown by ``margin_px``
    on each side and clipped to the image (``image_shape`` = (H, W)); a marker
    that is not valid, or a ``margin_px`` of 0, gets ``[-1, -1, -1, -1]`` (no
    region: :func:`track_markers` searches the whole image for it).
    """
    h, w = image_shape
    regions = np.full((len(blobs), 4), -1, dtype=int)
    if margin_px <= 0:
        return regions
    for k, blob in enumerate(blobs):
        if valid[k]:
            r0, r1, c0, c1 = blob.box_px
            regions[k] = (
                max(r0 - margin_px, 0),
                min(r1 + margin_px, h),
                max(c0 - margin_px, 0),
                min(c1 + margin_px, w),
            )
    return regions


def _clear_of_sides(
    box: tuple[int, int, int, int], region: np.ndarray, image_shape: tuple[int, int]
) -> bool:
    """Whether the window of a blob (its box grown by ``EDGE_MARGIN_PX``) lies in ``region``.

    A side of the region on the image border always counts as clear. Then the
    blob is a whole connected component of the image's mask (none of its
    pixels is next to a side), and its window is that of the full image.
    """
    h, w = image_shape
    r0, r1, c0, c1 = (int(x) for x in region)
    m = EDGE_MARGIN_PX
    return (
        (r0 == 0 or box[0] - m >= r0)
        and (r1 == h or box[1] + m <= r1)
        and (c0 == 0 or box[2] - m >= c0)
        and (c1 == w or box[3] + m <= c1)
    )


def _region_blob(
    image: np.ndarray, region: np.ndarray, color: np.ndarray, params: DetectorParams
) -> Blob | None:
    """The largest blob of ``color`` in ``region`` of the image, or None if it is not clear
    of the region's sides (or there is none)."""
    r0, r1, c0, c1 = (int(x) for x in region)
    crop = image[r0:r1, c0:c1]
    component = largest_component(color_masks(crop, color[None, :], params)[0])
    box = _box(component, (r0, c0))
    if box is None or not _clear_of_sides(box, region, image.shape[:2]):
        return None
    return component_blob(
        component, crop, color, params, origin=(r0, c0), image_shape=image.shape[:2]
    )


def _search_full_frame(
    blobs: list[Blob | None],
    image: np.ndarray,
    colors: np.ndarray,
    markers: np.ndarray,
    params: DetectorParams,
) -> None:
    """Sets ``blobs[k]`` for each k in ``markers`` to the largest blob of its colour in
    the whole image (as :func:`detect_blobs`)."""
    if markers.size == 0:
        return
    masks = color_masks(image, colors[markers], params)
    for mask, k in zip(masks, markers, strict=True):
        blobs[k] = largest_blob(mask, image, colors[k], params)


@dataclass
class Tracking:
    """One frame of :func:`track_markers`.

    Attributes
    ----------
    features_px : (2r,) as :func:`detect_markers` (px; NaN for an invalid marker).
    valid : (r,) 1.0 / 0.0 per marker.
    regions : (r, 4) int, the regions for the next frame (:func:`marker_regions`).
    full_frame : (r,) bool, the markers that were searched for in the whole image.
    """

    features_px: np.ndarray
    valid: np.ndarray
    regions: np.ndarray
    full_frame: np.ndarray


def track_markers(
    rgba: np.ndarray,
    regions: np.ndarray,
    colors_rgb: Sequence[Sequence[float]] | np.ndarray = MARKER_COLORS_RGB,
    params: DetectorParams | None = None,
) -> Tracking:
    """:func:`detect_markers`, looking for each marker first in a region around its last blob.

    A marker k with a region (``regions[k]``, from the previous frame's
    :attr:`Tracking.regions`; a row of −1 for none) is looked for in it: the
    largest blob of its colour there is kept if it is clear of the region's
    sides (it is then a whole blob of the image, measured exactly as in the
    full image). A marker without a region, whose blob is not clear of the
    sides or not found, or that is not valid by :func:`marker_validity`, is
    searched for in the whole image, so the region never loses a marker that
    the full-frame search finds. The result is :func:`detect_markers`'s,
    number for number, unless a blob of a marker's colour larger than the
    marker's lies outside its region (the full-frame search would take that
    one instead; our scenes have no other object of the markers' colours).
    """
    params = params if params is not None else DetectorParams()
    image = _check_image(rgba)
    colors = _as_colors(colors_rgb)
    r = colors.shape[0]
    regions = np.asarray(regions, dtype=int)
    if regions.shape != (r, 4):
        raise ValueError(f"regions must have shape ({r}, 4), got {regions.shape}")
    blobs: list[Blob | None] = [
        None if region[0] < 0 else _region_blob(image, region, colors[k], params)
        for k, region in enumerate(regions)
    ]
    full = np.array([blob is None for blob in blobs])
    _search_full_frame(blobs, image, colors, np.flatnonzero(full), params)
    valid = marker_validity(blobs, params)
    again = np.flatnonzero(~full & ~valid)
    if again.size:
        _search_full_frame(blobs, image, colors, again, params)
        valid = marker_validity(blobs, params)
        full[again] = True
    features = np.full((r, 2), np.nan)
    for k, blob in enumerate(blobs):
        if valid[k]:
            features[k] = blob.centroid_px
    next_regions = marker_regions(blobs, valid, image.shape[:2], params.region_margin_px)
    return Tracking(features.reshape(-1), valid.astype(float), next_regions, full)


class MarkerDetector(FeatureCamera):
    """Detects the markers in the camera's colour image, discrete at ``camera.rate_hz``.

    The timing is that of ``GeometricCamera``: a periodic discrete update at
    ``k / rate_hz`` (offset 0) evaluates the input image (an ``RgbdSensor``
    renders it then), runs :func:`detect_markers` and pushes the result into a
    buffer of ``latency_frames + 1`` frames; the outputs show the oldest one.

    Input ports
    -----------
    color_image : abstract ``ImageRgba8U`` of ``camera.width_px × camera.height_px``.

    Output ports (functions of the discrete state only: no direct feedthrough)
    ------------
    features_px : (2r) ``[u1, v1, u2, v2, …]`` (px), NaN for invalid markers and
        before the first frame reaches the output.
    valid : (r) 1.0 / 0.0 per marker.
    frame_index : (1) index k of the frame on the outputs, −1 before the first.

    Detection is :func:`track_markers`: each marker is looked for first in a
    region around its blob of the previous frame (kept in a discrete state
    group, :meth:`regions`; ``detector.region_margin_px`` = 0 turns this off
    and every frame is :func:`detect_markers` on the whole image).

    The detections get the pixel noise of the geometric camera
    (``camera.noise_std_px``, seeded by ``camera.seed`` and the frame index:
    ``camera.pixel_noise``); set it to 0 for the detector's own accuracy.
    The faults of ``FeatureCamera`` (drops, lost markers) apply as well.
    """

    def __init__(
        self,
        camera: CameraParams | None = None,
        detector: DetectorParams | None = None,
        colors_rgb: Sequence[Sequence[float]] | np.ndarray = MARKER_COLORS_RGB,
    ):
        super().__init__()
        self._camera = camera if camera is not None else CameraParams()
        self._camera.validate()
        self._detector = detector if detector is not None else DetectorParams()
        self._detector.validate()
        self._colors = _as_colors(colors_rgb)
        r = self._camera.num_markers
        if self._colors.shape[0] != r:
            raise ValueError(
                f"colors_rgb must have camera.num_markers = {r} rows, got {self._colors.shape[0]}"
            )
        self._image_port = self.DeclareAbstractInputPort(
            "color_image",
            AbstractValue.Make(ImageRgba8U(self._camera.width_px, self._camera.height_px)),
        )
        self._declare_frames(self._camera)
        self._regions = self.DeclareDiscreteState(np.full(4 * r, -1.0))
        self._lens = self._camera.lens

    @property
    def camera_params(self) -> CameraParams:
        return self._camera

    @property
    def detector_params(self) -> DetectorParams:
        return self._detector

    def regions(self, context: Context) -> np.ndarray:
        """The regions (r, 4) int in which the next frame looks for the markers (−1: none)."""
        regions = context.get_discrete_state(self._regions).get_value()
        return regions.reshape(-1, 4).astype(int)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        image: ImageRgba8U = self._image_port.Eval(context)
        if image.width() != self._camera.width_px or image.height() != self._camera.height_px:
            raise ValueError(
                f"color_image must be {self._camera.width_px}×{self._camera.height_px} px, "
                f"got {image.width()}×{image.height()}"
            )
        if self._detector.region_margin_px > 0:
            regions = context.get_discrete_state(self._regions).get_value()
            tracking = track_markers(
                image.data, regions.reshape(-1, 4), self._colors, self._detector
            )
            features, valid = tracking.features_px, tracking.valid
            discrete_state.get_mutable_vector(self._regions).SetFromVector(
                tracking.regions.reshape(-1).astype(float)
            )
        else:
            features, valid = detect_markers(image.data, self._colors, self._detector)
        noise = pixel_noise(self._camera, self._frame_count(context))
        lens = self._lens
        if lens is None:
            features = features + noise
        else:  # the noise in the lens's image, then its features in the ideal camera
            from mmvs_drake.vision.calibration import pixels_to_features

            centre = 0.5 * (np.array([self._camera.width_px, self._camera.height_px]) - 1.0)
            pixels = features.reshape(-1, 2) + centre + noise.reshape(-1, 2)
            features = pixels_to_features(
                pixels, lens, self._camera.focal_px, self._camera.undistort
            ).reshape(-1)
        self._push_frame(context, discrete_state, features, valid)
