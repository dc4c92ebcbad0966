"""Tests of the colour-marker detector on synthetic images (no rendering)."""

from __future__ import annotations

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.sensors import ImageRgba8U

from mmvs_drake.robot.models import MARKER_COLORS_RGB
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.detector import (
    DetectorParams,
    MarkerDetector,
    detect_blobs,
    detect_markers,
    marker_regions,
    sphere_image_ellipse,
    track_markers,
)

H, W = 480, 640
SKY = (204.0, 229.0, 255.0)
RED = np.array([255.0, 0.0, 0.0])
BLUE = np.array([0.0, 0.0, 255.0])


def _features_of(cx: float, cy: float) -> np.ndarray:
    """Expected features of a disc centred at the continuous pixel point (cx, cy)."""
    return np.array([cx - 0.5 * (W - 1), cy - 0.5 * (H - 1)])


def make_image(
    discs: list[tuple[float, float, float, np.ndarray]],
    background=SKY,
    antialias: bool = True,
    shading: float = 0.4,
    supersample: int = 8,
    boxes: tuple = (),
) -> np.ndarray:
    """RGBA uint8 image of shaded discs (cx, cy, radius px, colour) over a background.

    The background is uniform, with the boxes ``(i0, i1, j0, j1, rgb)`` painted
    on it before the discs (they are behind the markers).

    The centre of pixel (i, j) is the point (j, i). With ``antialias`` every pixel
    is the mean over ``supersample²`` sub-pixel samples (area coverage); without,
    a pixel takes the colour at its centre. The disc is shaded like a sphere lit
    from the viewer: brightness ``shading + (1 − shading)·sqrt(1 − (d/R)²)``.
    """
    img = np.tile(np.asarray(background, dtype=float), (H, W, 1))
    for i0, i1, j0, j1, rgb in boxes:
        img[i0:i1, j0:j1] = rgb
    n = supersample if antialias else 1
    offsets = (np.arange(n) + 0.5) / n - 0.5 if antialias else np.zeros(1)
    for cx, cy, radius, color in discs:
        j0, j1 = max(int(cx - radius - 2), 0), min(int(cx + radius + 3), W)
        i0, i1 = max(int(cy - radius - 2), 0), min(int(cy + radius + 3), H)
        jj, ii = np.meshgrid(np.arange(j0, j1), np.arange(i0, i1))
        acc = np.zeros((*jj.shape, 3))
        for dx in offsets:
            for dy in offsets:
                d2 = ((jj + dx - cx) ** 2 + (ii + dy - cy) ** 2) / radius**2
                inside = d2 <= 1.0
                s = shading + (1.0 - shading) * np.sqrt(np.clip(1.0 - d2, 0.0, 1.0))
                sample = np.where(inside[..., None], s[..., None] * color, img[i0:i1, j0:j1])
                acc += sample
        img[i0:i1, j0:j1] = acc / offsets.size**2
    out = np.empty((H, W, 4), dtype=np.uint8)
    out[..., :3] = np.clip(np.round(img), 0, 255).astype(np.uint8)
    out[..., 3] = 255
    return out


def _pair(rng: np.random.Generator, radius: float) -> tuple[float, float, float, float]:
    """Random sub-pixel centres of marker 1 and, 10 radii below it, marker 2."""
    cx = rng.uniform(60.0, W - 60.0)
    cy = rng.uniform(40.0, H - 60.0 - 10 * radius)
    return cx, cy, cx + rng.uniform(-3.0, 3.0), cy + 10.0 * radius


def test_antialiased_shaded_discs_centroid_error_below_0p1_px():
    rng = np.random.default_rng(7)
    worst = 0.0
    for radius in (4.0, 6.0, 9.0, 14.0):
        for _ in range(6):
            c1x, c1y, c2x, c2y = _pair(rng, radius)
            img = make_image([(c1x, c1y, radius, RED), (c2x, c2y, radius, BLUE)])
            features, valid = detect_markers(img)
            np.testing.assert_array_equal(valid, [1.0, 1.0])
            expected = np.concatenate([_features_of(c1x, c1y), _features_of(c2x, c2y)])
            worst = max(worst, float(np.max(np.abs(features - expected))))
    assert worst < 0.1, worst
    # The sub-pixel edge weights matter: without them the error is several times larger.
    c1x, c1y, c2x, c2y = 200.37, 100.81, 201.12, 160.81
    img = make_image([(c1x, c1y, 6.0, RED), (c2x, c2y, 6.0, BLUE)])
    expected = np.concatenate([_features_of(c1x, c1y), _features_of(c2x, c2y)])
    soft = np.abs(detect_markers(img)[0] - expected).max()
    binary = np.abs(
        detect_markers(img, params=DetectorParams(subpixel_edges=False))[0] - expected
    ).max()
    assert soft < 0.05 < binary


def test_binary_discs_centroid_error_is_that_of_pixel_sampling():
    """Without anti-aliasing the centroid is the binary blob's: mean error < 0.1 px."""
    rng = np.random.default_rng(11)
    errors = []
    for _ in range(40):
        radius = rng.uniform(6.0, 10.0)
        c1x, c1y, c2x, c2y = _pair(rng, radius)
        img = make_image([(c1x, c1y, radius, RED), (c2x, c2y, radius, BLUE)], antialias=False)
        features, valid = detect_markers(img)
        np.testing.assert_array_equal(valid, [1.0, 1.0])
        expected = np.concatenate([_features_of(c1x, c1y), _features_of(c2x, c2y)])
        errors.append(np.abs(features - expected))
    errors = np.array(errors)
    assert errors.mean() < 0.1
    assert errors.max() < 0.3


def test_shading_and_red_distractor_do_not_change_the_red_marker():
    """Dark shading is accepted; the robot's/target's dark-red bodies (≈11° away) are not red."""
    c1x, c1y, c2x, c2y = 320.3, 150.6, 320.9, 230.6
    discs = [(c1x, c1y, 8.0, RED), (c2x, c2y, 8.0, BLUE)]
    body = np.round(np.array([0.70, 0.10, 0.10]) * 255.0 * 0.6)  # a shaded red body
    # Behind marker 1, from its centre to the right, and touching it from the left.
    boxes = (
        (int(c1y) - 30, int(c1y) + 30, int(c1x), int(c1x) + 120, body),
        (int(c1y) - 5, int(c1y) + 5, int(c1x) - 60, int(c1x) - 8, body),
    )
    img = make_image(discs, shading=0.1, boxes=boxes)
    features, valid = detect_markers(img)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    expected = np.concatenate([_features_of(c1x, c1y), _features_of(c2x, c2y)])
    np.testing.assert_allclose(features, expected, atol=0.1)


def test_largest_blob_is_taken():
    discs = [(100.2, 100.7, 9.0, RED), (100.4, 190.7, 9.0, BLUE), (400.0, 300.0, 3.0, RED)]
    features, valid = detect_markers(make_image(discs))
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    np.testing.assert_allclose(features[:2], _features_of(100.2, 100.7), atol=0.1)


def test_absent_marker_is_invalid_with_nan_features():
    img = make_image([(300.5, 200.5, 8.0, RED)])
    features, valid = detect_markers(img)
    np.testing.assert_array_equal(valid, [1.0, 0.0])
    assert np.all(np.isfinite(features[:2])) and np.all(np.isnan(features[2:]))


def test_too_small_blob_is_invalid():
    img = make_image([(300.5, 200.5, 1.5, RED), (300.5, 215.5, 8.0, BLUE)])
    blobs = detect_blobs(img)
    assert blobs[0].area_px < DetectorParams().min_area_px
    features, valid = detect_markers(img)
    np.testing.assert_array_equal(valid, [0.0, 1.0])
    assert np.all(np.isnan(features[:2]))


def test_marker_touching_the_border_is_invalid_and_just_inside_is_valid():
    radius = 8.0
    # Marker 1 cut by the right border; marker 2 whole.
    cut = make_image([(W - 3.0, 100.5, radius, RED), (W - 30.0, 180.5, radius, BLUE)])
    features, valid = detect_markers(cut)
    np.testing.assert_array_equal(valid, [0.0, 1.0])
    assert np.all(np.isnan(features[:2]))
    # Three pixels inside the border: whole, valid and accurate.
    cx = W - 1 - radius - 3.0
    inside = make_image([(cx, 100.5, radius, RED), (W - 30.0, 180.5, radius, BLUE)])
    features, valid = detect_markers(inside)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    np.testing.assert_allclose(features[:2], _features_of(cx, 100.5), atol=0.1)
    # Without the border rule the cut marker fails the area rule; without both it is
    # reported, biased towards the inside of the image.
    _, valid = detect_markers(cut, params=DetectorParams(reject_border=False))
    np.testing.assert_array_equal(valid, [0.0, 1.0])
    lenient = DetectorParams(reject_border=False, min_area_fraction=0.0)
    features, valid = detect_markers(cut, params=lenient)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    assert features[0] < _features_of(W - 3.0, 100.5)[0] - 1.0


def test_half_occluded_marker_is_invalid():
    radius = 8.0
    c1x, c1y, c2x, c2y = 320.5, 150.5, 320.5, 150.5 + 10 * radius
    img = make_image([(c1x, c1y, radius, RED), (c2x, c2y, radius, BLUE)])
    features, valid = detect_markers(img)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    # A grey occluder covering the right half of marker 2.
    img[:, int(c2x) + 1 :, :3][int(c2y) - 20 : int(c2y) + 20] = 128
    features, valid = detect_markers(img)
    np.testing.assert_array_equal(valid, [1.0, 0.0])
    assert np.all(np.isnan(features[2:]))
    np.testing.assert_allclose(features[:2], _features_of(c1x, c1y), atol=0.1)


def test_sphere_image_ellipse_matches_a_rasterized_cone():
    """Centre and semi-axes of a sphere's image against sampling the tangent cone."""
    f = 550.0
    for p_CS in ([0.0, 0.0, 1.0], [0.35, -0.22, 0.8], [-0.9, 0.4, 1.3]):
        p = np.asarray(p_CS)
        radius = 0.03
        centre, a, b = sphere_image_ellipse(p, radius, f)
        # Sample the image plane (pixels) densely around the projection.
        proj = f * p[:2] / p[2]
        span = 2.0 * a + 5.0
        g = np.linspace(-span, span, 1201)
        uu, vv = np.meshgrid(proj[0] + g, proj[1] + g)
        rays = np.stack([uu / f, vv / f, np.ones_like(uu)], axis=-1)
        cos_angle = rays @ p / (np.linalg.norm(rays, axis=-1) * np.linalg.norm(p))
        inside = cos_angle >= np.cos(np.arcsin(radius / np.linalg.norm(p)))
        cell = (g[1] - g[0]) ** 2
        np.testing.assert_allclose(
            [uu[inside].mean(), vv[inside].mean()], centre, atol=0.01 + 1e-3 * a
        )
        np.testing.assert_allclose(inside.sum() * cell, np.pi * a * b, rtol=5e-3)
    # On the optical axis the image is a circle of radius f·tan ρ centred on 0.
    centre, a, b = sphere_image_ellipse([0.0, 0.0, 2.0], 0.03, f)
    np.testing.assert_allclose(centre, [0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose([a, b], f * np.tan(np.arcsin(0.015)), rtol=1e-12)
    with pytest.raises(ValueError, match="in front"):
        sphere_image_ellipse([1.0, 0.0, 0.01], 0.03, f)


NO_REGIONS = np.full((2, 4), -1)


def _track(images: list[np.ndarray], params: DetectorParams | None = None):
    """track_markers over the frames in order, from no regions: the list of its results."""
    regions, out = NO_REGIONS, []
    for img in images:
        out.append(track_markers(img, regions, params=params))
        regions = out[-1].regions
    return out


def test_region_search_gives_the_full_frame_detections_number_for_number():
    """Markers moving 0.5–40 px per frame: found in their regions, features bit-identical."""
    rng = np.random.default_rng(5)
    steps = np.concatenate([[0.0], rng.uniform(0.5, 40.0, 9)])
    x = 150.0 + np.cumsum(steps)
    images = [
        make_image([(cx, 150.3 + 0.2 * k, 8.0, RED), (cx + 0.6, 230.7, 8.0, BLUE)])
        for k, cx in enumerate(x)
    ]
    tracked = _track(images)
    for img, t in zip(images, tracked, strict=True):
        features, valid = detect_markers(img)
        np.testing.assert_array_equal(t.features_px, features)
        np.testing.assert_array_equal(t.valid, valid)
    assert tracked[0].full_frame.all()  # no region before the first frame
    assert not any(t.full_frame.any() for t in tracked[1:])
    # The region of a marker is its blob's box grown by the margin, in image indices.
    margin = DetectorParams().region_margin_px
    r0, r1, c0, c1 = detect_blobs(images[-1])[0].box_px
    np.testing.assert_array_equal(
        tracked[-1].regions[0], [r0 - margin, r1 + margin, c0 - margin, c1 + margin]
    )
    assert r0 < 150.3 + 0.2 * 9 < r1 and c0 < x[-1] < c1


def test_a_marker_outside_its_region_is_found_by_the_full_frame_search():
    margin = DetectorParams().region_margin_px
    first = make_image([(200.5, 150.5, 8.0, RED), (200.5, 230.5, 8.0, BLUE)])
    # The target jumps by more than the margin (the regions hold none of the markers), or
    # by just less than the margin plus a radius (the regions cut them: not clear of a side).
    for jump in (margin + 30.0, margin + 4.0):
        second = make_image([(200.5 + jump, 150.5, 8.0, RED), (200.5 + jump, 230.5, 8.0, BLUE)])
        tracked = _track([first, second])
        np.testing.assert_array_equal(tracked[1].full_frame, [True, True])
        np.testing.assert_array_equal(tracked[1].features_px, detect_markers(second)[0])
        np.testing.assert_array_equal(tracked[1].valid, [1.0, 1.0])


def test_lost_and_partly_hidden_markers_are_searched_in_the_full_frame():
    radius = 8.0
    whole = make_image([(320.5, 150.5, radius, RED), (320.5, 230.5, radius, BLUE)])
    lost = make_image([(320.5, 150.5, radius, RED)])
    half = whole.copy()
    half[210:251, 321:, :3] = 128  # a grey occluder over the right half of marker 2
    back = make_image([(322.5, 151.5, radius, RED), (322.5, 231.5, radius, BLUE)])
    images = [whole, lost, lost, half, back]
    tracked = _track(images)
    expected_full = [[True, True], [False, True], [False, True], [False, True], [False, True]]
    for img, t, full in zip(images, tracked, expected_full, strict=True):
        features, valid = detect_markers(img)
        np.testing.assert_array_equal(t.features_px, features)
        np.testing.assert_array_equal(t.valid, valid)
        np.testing.assert_array_equal(t.full_frame, full)
    # Marker 2 lost or partly hidden: it has no region, so it is looked for everywhere.
    np.testing.assert_array_equal(tracked[1].valid, [1.0, 0.0])
    np.testing.assert_array_equal(tracked[3].valid, [1.0, 0.0])
    np.testing.assert_array_equal(tracked[3].regions[1], [-1, -1, -1, -1])
    assert np.all(tracked[4].regions >= 0)


def test_region_search_keeps_the_marker_when_a_larger_blob_of_its_colour_appears_elsewhere():
    """The one case where the two differ (documented in track_markers)."""
    first = make_image([(200.5, 150.5, 6.0, RED), (200.5, 210.5, 6.0, BLUE)])
    second = make_image([(200.5, 150.5, 6.0, RED), (200.5, 210.5, 6.0, BLUE), (500, 300, 9, RED)])
    tracked = _track([first, second])
    np.testing.assert_allclose(tracked[1].features_px[:2], _features_of(200.5, 150.5), atol=0.1)
    np.testing.assert_array_equal(tracked[1].valid, [1.0, 1.0])
    # The full-frame search takes the larger blob; the area rule then rejects both markers.
    np.testing.assert_allclose(
        detect_blobs(second)[0].centroid_px, _features_of(500, 300), atol=0.1
    )
    np.testing.assert_array_equal(detect_markers(second)[1], [0.0, 0.0])


def test_marker_regions_are_clipped_to_the_image_and_off_with_a_zero_margin():
    img = make_image([(5.5, 150.5, 4.0, RED), (300.5, 440.5, 8.0, BLUE)])
    blobs = detect_blobs(img)
    regions = marker_regions(blobs, np.array([True, True]), (H, W), 48)
    r0, r1, _, c1 = blobs[0].box_px
    np.testing.assert_array_equal(regions[0], [r0 - 48, r1 + 48, 0, c1 + 48])
    np.testing.assert_array_equal(regions[1][:2], [blobs[1].box_px[0] - 48, H])
    none = marker_regions(blobs, np.array([True, False]), (H, W), 48)
    np.testing.assert_array_equal(none[1], [-1, -1, -1, -1])
    off = DetectorParams(region_margin_px=0)
    assert np.all(marker_regions(blobs, np.array([True, True]), (H, W), 0) == -1)
    tracked = _track([img, img], off)
    assert tracked[1].full_frame.all()
    with pytest.raises(ValueError, match="regions"):
        track_markers(img, np.zeros((3, 4)))


@pytest.mark.parametrize(
    ("field", "value"),
    [
        ("max_color_angle_deg", 0.0),
        ("max_color_angle_deg", 95.0),
        ("min_value", 1.5),
        ("min_area_px", 0),
        ("min_area_px", 2.5),
        ("min_area_fraction", 1.2),
        ("radius_to_separation", -0.1),
        ("reject_border", "yes"),
        ("unmix_tolerance", 0.0),
        ("region_margin_px", 3),
        ("region_margin_px", 20.5),
        ("region_margin_px", True),
    ],
)
def test_bad_detector_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"detector.{field}"):
        DetectorParams(**{field: value})


def test_bad_inputs_raise():
    with pytest.raises(ValueError, match="rgba"):
        detect_markers(np.zeros((10, 10), dtype=np.uint8))
    with pytest.raises(ValueError, match="colors_rgb"):
        detect_markers(np.zeros((10, 10, 4), dtype=np.uint8), colors_rgb=[[1.0, 0.0]])
    with pytest.raises(ValueError, match="num_markers"):
        MarkerDetector(CameraParams(num_markers=3), colors_rgb=MARKER_COLORS_RGB)


def _image(rgba: np.ndarray) -> ImageRgba8U:
    image = ImageRgba8U(rgba.shape[1], rgba.shape[0])
    image.mutable_data[:] = rgba
    return image


@pytest.mark.parametrize("latency", [0, 2])
def test_marker_detector_system_timing_and_latency(latency):
    """Frame k is taken at k/rate and reaches the outputs ``latency`` frames later."""
    params = CameraParams(noise_std_px=0.0, latency_frames=latency, rate_hz=10.0)
    detector = MarkerDetector(params)
    simulator = Simulator(detector)
    context = simulator.get_mutable_context()
    port = detector.GetInputPort("color_image")
    images = [
        make_image([(300.5 + 20 * k, 150.5, 7.0, RED), (301.0 + 20 * k, 220.5, 7.0, BLUE)])
        for k in range(5)
    ]
    expected = [detect_markers(img)[0] for img in images]
    simulator.Initialize()
    features = detector.GetOutputPort("features_px")
    frame_index = detector.GetOutputPort("frame_index")
    assert np.all(np.isnan(features.Eval(context)))
    for k, img in enumerate(images):
        port.FixValue(context, _image(img))
        simulator.AdvanceTo((k + 0.5) / params.rate_hz)  # takes frame k at k / rate
        shown = k - latency
        assert frame_index.Eval(context)[0] == (shown if shown >= 0 else -1)
        if shown >= 0:
            np.testing.assert_array_equal(features.Eval(context), expected[shown])
            np.testing.assert_array_equal(detector.GetOutputPort("valid").Eval(context), [1, 1])
        else:
            assert np.all(np.isnan(features.Eval(context)))


def test_marker_detector_keeps_the_regions_in_its_context():
    images = [
        make_image([(300.5 + 9 * k, 150.5, 7.0, RED), (301.0 + 9 * k, 220.5, 7.0, BLUE)])
        for k in range(3)
    ]
    expected = _track(images)
    for margin in (DetectorParams().region_margin_px, 0):
        params = CameraParams(noise_std_px=0.0, rate_hz=10.0)
        detector = MarkerDetector(params, DetectorParams(region_margin_px=margin))
        simulator = Simulator(detector)
        context = simulator.get_mutable_context()
        np.testing.assert_array_equal(detector.regions(context), NO_REGIONS)
        for k, img in enumerate(images):
            detector.GetInputPort("color_image").FixValue(context, _image(img))
            simulator.AdvanceTo((k + 0.5) / params.rate_hz)
            features = detector.GetOutputPort("features_px").Eval(context)
            np.testing.assert_array_equal(features, expected[k].features_px)
            regions = expected[k].regions if margin else NO_REGIONS
            np.testing.assert_array_equal(detector.regions(context), regions)


def test_marker_detector_rejects_a_wrong_image_size():
    detector = MarkerDetector(CameraParams(noise_std_px=0.0))
    simulator = Simulator(detector)
    context = simulator.get_mutable_context()
    detector.GetInputPort("color_image").FixValue(context, ImageRgba8U(320, 240))
    with pytest.raises(ValueError, match="640×480"):
        simulator.AdvanceTo(0.01)
