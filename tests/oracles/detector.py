"""The colour detector's image operations in scipy: the oracle of the OpenCV ones.

``mmvs_drake.vision.detector`` labels components, dilates, erodes, fills convex hulls and
takes centroids with OpenCV (``cv2.connectedComponentsWithStats``, ``cv2.dilate``,
``cv2.erode``, ``cv2.convexHull``, ``cv2.moments``); these are the ``scipy.ndimage`` /
``scipy.spatial`` versions it replaced, kept to compare the features on the same frames
(tests/test_detector.py, tests/test_real_vision_rendered.py). :func:`use_scipy` swaps them
into the detector.
"""

import contextlib

import numpy as np

from mmvs_drake.vision import detector
from mmvs_drake.vision.detector import (
    EDGE_MARGIN_PX,
    Blob,
    DetectorParams,
    _box,
    _local_background,
    _unmix,
)

_EIGHT_CONNECTED = np.ones((3, 3), dtype=bool)


def largest_component(mask: np.ndarray) -> np.ndarray:
    """Boolean mask (H, W) of the largest 8-connected component of ``mask``.

    Only the bounding box of the mask's pixels is labelled (exact: every
    component lies inside it). An empty mask gives an empty mask.
    """
    from scipy import ndimage

    out = np.zeros_like(mask, dtype=bool)
    rows_any = np.flatnonzero(mask.any(axis=1))
    if rows_any.size == 0:
        return out
    cols_any = np.flatnonzero(mask.any(axis=0))
    r0, r1 = rows_any[0], rows_any[-1] + 1
    c0, c1 = cols_any[0], cols_any[-1] + 1
    crop = mask[r0:r1, c0:c1]
    labels, count = ndimage.label(crop, structure=_EIGHT_CONNECTED)
    if count > 1:
        sizes = np.bincount(labels.ravel())
        sizes[0] = 0
        crop = labels == int(np.argmax(sizes))
    out[r0:r1, c0:c1] = crop
    return out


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
    from scipy import ndimage

    blob = np.asarray(blob, dtype=bool)
    weights = blob.astype(np.float64)
    dilated = ndimage.binary_dilation(blob, structure=_EIGHT_CONNECTED)
    interior = ndimage.binary_erosion(blob, structure=_EIGHT_CONNECTED, border_value=1)
    ii, jj = np.nonzero(dilated & ~interior)
    if ii.size == 0:
        return weights
    bi, bj, usable = _local_background(blob, dilated, ii, jj)
    rgb = np.asarray(window)[:, :, :3].astype(np.float64)
    a, trusted = _unmix(rgb[ii, jj], rgb[bi, bj], color, usable, params)
    weights[ii[trusted], jj[trusted]] = a[trusted]
    return weights


def convex_fill(blob: np.ndarray) -> np.ndarray:
    """``blob`` (h, w) bool plus the pixels whose centres lie in the convex hull of its pixels.

    The image of a sphere is convex: filling restores a notch bitten out of its rim by
    the target's mast, and leaves a straight cut (an obstacle's edge) and a digitized
    disc unchanged (docs/paper.md#detector-design).
    """
    from scipy import ndimage
    from scipy.spatial import ConvexHull, QhullError

    blob = np.asarray(blob, dtype=bool)
    boundary = blob & ~ndimage.binary_erosion(blob, structure=_EIGHT_CONNECTED)
    ii, jj = np.nonzero(boundary)
    if ii.size < 3 or np.ptp(ii) == 0 or np.ptp(jj) == 0:
        return blob
    points = np.column_stack([jj, ii]).astype(float)
    try:
        hull = ConvexHull(points)
    except QhullError:
        return blob
    r0, r1, c0, c1 = ii.min(), ii.max() + 1, jj.min(), jj.max() + 1
    gi, gj = np.mgrid[r0:r1, c0:c1]
    grid = np.column_stack([gj.ravel(), gi.ravel()]).astype(float)
    # Facets n·x + d <= 0 inside; a small tolerance keeps pixels on the hull.
    inside = np.all(grid @ hull.equations[:, :2].T + hull.equations[:, 2] <= 1e-9, axis=1)
    out = blob.copy()
    out[r0:r1, c0:c1] |= inside.reshape(gi.shape)
    return out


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
    total = float(weights.sum())
    ii, jj = np.nonzero(weights)
    ww = weights[ii, jj]
    centroid = np.array(
        [
            (ww @ (jj + c0)) / total - 0.5 * (w - 1),
            (ww @ (ii + r0)) / total - 0.5 * (h - 1),
        ]
    )
    return Blob(total, centroid, touches, box)


@contextlib.contextmanager
def use_scipy():
    """The detector with these scipy operations instead of its OpenCV ones."""
    names = ("largest_component", "edge_weights", "convex_fill", "component_blob")
    saved = {name: getattr(detector, name) for name in names}
    try:
        for name in names:
            setattr(detector, name, globals()[name])
        yield
    finally:
        for name, function in saved.items():
            setattr(detector, name, function)
