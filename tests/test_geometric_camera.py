"""GeometricCamera: projection at the frame instants, frame rate, noise, latency, validity."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.camera import geometric_camera_frame
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem

from mmvs_drake.vision.camera import (
    CameraParams,
    GeometricCamera,
    geometric_camera_frame_by_marker,
)
from mmvs_drake.vision.occlusion import Cylinder
from mmvs_drake.vision.projection import project

T = 1.0 / 30.0


def _X_WC(t: float) -> RigidTransform:
    """A camera at 0.5 m height looking along +x of W, drifting and panning slowly."""
    # C: +z optical axis = W +x, +x right = W −y, +y down = W −z.
    R_WC0 = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    R = RollPitchYaw(0.0, 0.0, 0.2 * np.sin(t)).ToRotationMatrix().matrix() @ R_WC0
    return RigidTransform(RotationMatrix(R), np.array([0.1 * t, 0.05 * t, 0.5]))


def _p_WM(t: float) -> np.ndarray:
    """Two markers on a vertical mast 0.3 m apart, moving at 0.3 m/s."""
    base = np.array([1.5 + 0.3 * t, 0.2 * np.sin(t), 0.0])
    up = np.array([0.0, 0.0, 1.0])
    return np.concatenate([base + 0.65 * up, base + 0.35 * up])


class _Scene(LeafSystem):
    """Test source of X_WC(t) and p_WM(t)."""

    def __init__(self, X_WC_of_t=_X_WC, p_WM_of_t=_p_WM):
        super().__init__()
        self._X, self._p = X_WC_of_t, p_WM_of_t
        self.DeclareAbstractOutputPort(
            "X_WC",
            lambda: AbstractValue.Make(RigidTransform()),
            lambda c, out: out.set_value(self._X(c.get_time())),
        )
        self.DeclareVectorOutputPort(
            "p_WM", 6, lambda c, out: out.SetFromVector(self._p(c.get_time()))
        )


def _diagram(*cameras: GeometricCamera, scene: _Scene | None = None):
    builder = DiagramBuilder()
    scene = builder.AddSystem(scene or _Scene())
    for camera in cameras:
        builder.AddSystem(camera)
        builder.Connect(scene.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
        builder.Connect(scene.GetOutputPort("p_WM"), camera.GetInputPort("p_WM"))
    diagram = builder.Build()
    return diagram, Simulator(diagram)


def _outputs(camera, diagram, simulator):
    ctx = camera.GetMyContextFromRoot(simulator.get_context())
    return (
        camera.GetOutputPort("features_px").Eval(ctx).copy(),
        camera.GetOutputPort("valid").Eval(ctx).copy(),
        camera.GetOutputPort("frame_index").Eval(ctx)[0],
    )


def _expected_pixels(t: float, f: float) -> np.ndarray:
    X = _X_WC(t)
    p_CM = (_p_WM(t).reshape(2, 3) - X.translation()) @ X.rotation().matrix()
    return project(p_CM, f).reshape(-1)


def test_output_is_the_projection_at_frame_instants_and_is_held_between_frames():
    params = CameraParams(noise_std_px=0.0)
    camera = GeometricCamera(params)
    diagram, simulator = _diagram(camera)
    previous = None
    for k in range(20):
        values = []
        for frac in (0.01, 0.4, 0.7, 0.99):  # inside the interval (kT, (k+1)T)
            simulator.AdvanceTo((k + frac) * T)
            values.append(_outputs(camera, diagram, simulator))
        features, valid, index = values[0]
        np.testing.assert_allclose(features, _expected_pixels(k * T, params.focal_px), atol=1e-9)
        np.testing.assert_array_equal(valid, [1.0, 1.0])
        assert index == k
        for later in values[1:]:  # held: no change until the next frame
            np.testing.assert_array_equal(later[0], features)
        if previous is not None:  # the scene moves, so consecutive frames differ
            assert np.max(np.abs(features - previous)) > 1e-3
        previous = features
    # Image features are those of a moving scene: marker 1 (upper) has v1 < v2.
    assert features[1] < features[3]


def test_updates_happen_at_exactly_30_hz():
    camera = GeometricCamera(CameraParams())
    diagram, simulator = _diagram(camera)
    simulator.AdvanceTo(2.0 - 1e-9)
    # Frames at t = 0, T, …, 59T < 2 s: 60 frames; the one shown is index 59.
    assert _outputs(camera, diagram, simulator)[2] == 59
    attr = camera.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attr.period_sec() == pytest.approx(T, rel=1e-15)
    assert attr.offset_sec() == 0.0


def _static_scene():
    X = _X_WC(0.0)
    p = _p_WM(0.0)
    return _Scene(lambda t: X, lambda t: p)


def _noise_run(seed: int, n_frames: int) -> np.ndarray:
    camera = GeometricCamera(CameraParams(noise_std_px=0.5, seed=seed))
    diagram, simulator = _diagram(camera, scene=_static_scene())
    features = np.empty((n_frames, 4))
    for k in range(n_frames):
        simulator.AdvanceTo((k + 0.5) * T)
        features[k] = _outputs(camera, diagram, simulator)[0]
    return features - _expected_pixels(0.0, 550.0)


def test_noise_is_gaussian_with_the_given_std_and_reproducible():
    n = 1500
    noise = _noise_run(seed=7, n_frames=n)
    # Per coordinate: mean within 4 standard errors, std within 8 % (≈ 4.4 s.e.).
    for j in range(4):
        assert abs(noise[:, j].mean()) < 4 * 0.5 / np.sqrt(n)
        assert noise[:, j].std(ddof=1) == pytest.approx(0.5, rel=0.08)
    # Coordinates independent of one another and from frame to frame.
    corr = np.corrcoef(noise.T)
    assert np.max(np.abs(corr - np.eye(4))) < 4 / np.sqrt(n)
    lag1 = np.corrcoef(noise[1:, 0], noise[:-1, 0])[0, 1]
    assert abs(lag1) < 4 / np.sqrt(n)
    # Reproducible run to run with the same seed; different with another seed.
    np.testing.assert_array_equal(_noise_run(seed=7, n_frames=50), noise[:50])
    assert np.max(np.abs(_noise_run(seed=8, n_frames=50) - noise[:50])) > 0.1


@pytest.mark.parametrize("latency", [1, 3])
def test_latency_delays_the_output_by_whole_frames(latency):
    now = GeometricCamera(CameraParams(latency_frames=0, seed=3))
    late = GeometricCamera(CameraParams(latency_frames=latency, seed=3))
    diagram, simulator = _diagram(now, late)
    history = []
    for k in range(12):
        simulator.AdvanceTo((k + 0.5) * T)
        history.append(_outputs(now, diagram, simulator)[0])
        features, valid, index = _outputs(late, diagram, simulator)
        if k < latency:
            assert np.all(np.isnan(features))
            np.testing.assert_array_equal(valid, [0.0, 0.0])
            assert index == -1
        else:
            np.testing.assert_array_equal(features, history[k - latency])
            np.testing.assert_array_equal(valid, [1.0, 1.0])
            assert index == k - latency


def test_markers_behind_camera_or_outside_image_are_invalid_and_nan():
    params = CameraParams(noise_std_px=0.5)
    R_WC = _X_WC(0.0).rotation().matrix()  # looking along +x of W, camera at z = 0.5
    p_WC = np.array([0.0, 0.0, 0.5])
    cases = {
        "behind": [[-1.0, 0.0, 0.65], [1.5, 0.0, 0.35]],
        "too close": [[0.04, 0.0, 0.5], [1.5, 0.0, 0.35]],
        "left of image": [[1.0, 0.6, 0.5], [1.5, 0.0, 0.35]],  # u = −330 px
        "below image": [[1.5, 0.0, 0.65], [1.0, 0.0, 0.05]],  # v = +247.5 px
    }
    for name, p_WM in cases.items():
        features, valid = geometric_camera_frame_by_marker(R_WC, p_WC, np.array(p_WM), params, 0)
        bad = 1 if name == "below image" else 0
        good = 1 - bad
        assert valid[bad] == 0.0, name
        assert np.all(np.isnan(features[2 * bad : 2 * bad + 2])), name
        assert valid[good] == 1.0, name
        assert np.all(np.isfinite(features[2 * good : 2 * good + 2])), name
    # And through the LeafSystem.
    X = RigidTransform(RotationMatrix(R_WC), p_WC)
    p_WM = np.array([-1.0, 0.0, 0.65, 1.5, 0.0, 0.35])
    camera = GeometricCamera(params)
    diagram, simulator = _diagram(camera, scene=_Scene(lambda t: X, lambda t: p_WM))
    simulator.AdvanceTo(0.5 * T)
    features, valid, _ = _outputs(camera, diagram, simulator)
    np.testing.assert_array_equal(valid, [0.0, 1.0])
    assert np.all(np.isnan(features[:2])) and np.all(np.isfinite(features[2:]))


def test_frame_by_marker_equals_the_numpy_oracle():
    """The block's per-marker frame gives the numpy oracle's features (bit for bit, NaN where
    invalid) and validity: markers in view, behind, too close, outside the image, too far
    to be detected, not finite, and hidden by an occluder."""
    rng = np.random.default_rng(4)
    occluders: tuple[Cylinder, ...] = (((2.0, 0.0), 0.3, 1.0),)
    seen_counts = np.zeros(3)
    for k in range(400):
        params = CameraParams(noise_std_px=0.5, seed=k, occlusion=k % 2 == 0)
        R_WC = RollPitchYaw(*rng.uniform(-0.3, 0.3, 3)).ToRotationMatrix().matrix()
        R_WC = R_WC @ _X_WC(0.0).rotation().matrix()
        p_WC = np.array([0.0, 0.0, 0.5])
        p_WM = rng.uniform([-1.0, -3.0, 0.0], [12.0, 3.0, 1.0], (2, 3))
        if k % 50 == 0:
            p_WM[k % 2, rng.integers(3)] = np.nan
        args = (R_WC, p_WC, p_WM, params, k, occluders)
        expected, expected_valid = geometric_camera_frame(*args)
        features, valid = geometric_camera_frame_by_marker(*args)
        np.testing.assert_array_equal(features, expected)
        np.testing.assert_array_equal(valid, expected_valid)
        seen_counts[int(valid.sum())] += 1
    assert np.all(seen_counts > 20)  # none, one and both markers seen, many times each


def test_no_direct_feedthrough():
    camera = GeometricCamera()
    assert not camera.HasAnyDirectFeedthrough()


@pytest.mark.parametrize(
    "field, value",
    [
        ("focal_px", 0.0),
        ("focal_px", -550.0),
        ("width_px", 0),
        ("height_px", -1),
        ("rate_hz", 0.0),
        ("noise_std_px", -0.1),
        ("latency_frames", -1),
        ("latency_frames", 1.5),
        ("num_markers", 0),
    ],
)
def test_bad_params_name_the_field(field, value):
    with pytest.raises(ValueError, match=f"camera.{field}"):
        CameraParams(**{field: value})


def test_params_load_from_yaml_and_revalidate():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(
        schema=CameraParams, data="{focal_px: 600.0, latency_frames: 2, seed: 5}"
    )
    assert (params.focal_px, params.latency_frames, params.seed) == (600.0, 2, 5)
    bad = yaml_load_typed(schema=CameraParams, data="{rate_hz: 0.0}")
    with pytest.raises(ValueError, match="camera.rate_hz"):
        bad.validate()
