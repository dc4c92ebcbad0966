"""Reconstruction of the markers from the image of the vertical mast."""

import numpy as np
import pytest
from oracles.reconstruction import reconstruct_markers
from pydrake.math import RigidTransform, RotationMatrix
from scipy.spatial.transform import Rotation

from mmvs_drake.vision.projection import project, visible
from mmvs_drake.vision.reconstruction import (
    DegenerateReconstructionError,
    ReconstructionParams,
    TargetReconstructor,
    reconstruct_markers_closed_form,
    target_point,
    target_point_noise_std_m,
)

F = 550.0
DH = 0.30


def _solve(features_px, X_WC: RigidTransform):
    """The package's reconstruction (the block's) at the pose X_WC."""
    return reconstruct_markers_closed_form(
        features_px, F, X_WC.rotation().matrix(), X_WC.translation(), DH
    )


def _random_view(rng: np.random.Generator):
    """A random camera pose and mast with both markers seen, not end-on (≥ 20 px apart)."""
    while True:
        R_WC = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
        z = rng.uniform(0.8, 3.0)
        p_C2 = np.array([*rng.uniform(-0.4, 0.4, 2) * z, z])
        p_W2 = rng.uniform(-3.0, 3.0, 3)
        p_WC = p_W2 - R_WC @ p_C2
        p_WM = np.vstack([p_W2 + np.array([0.0, 0.0, DH]), p_W2])
        p_CM = (p_WM - p_WC) @ R_WC
        xi = project(p_CM, F)
        if visible(p_CM, F, 640, 480, 0.05).all() and np.linalg.norm(xi[0] - xi[1]) > 20:
            return RigidTransform(RotationMatrix(R_WC), p_WC), p_WM, p_CM, xi.reshape(-1)


def test_exact_from_noise_free_features_at_random_poses():
    rng = np.random.default_rng(0)
    for _ in range(200):
        X_WC, p_WM, p_CM, xi = _random_view(rng)
        p_hat, z_hat = _solve(xi, X_WC)
        np.testing.assert_allclose(p_hat, p_WM, atol=1e-9)
        np.testing.assert_allclose(z_hat, p_CM[:, 2], rtol=1e-9)


def _normalized_depth_errors(sigma_px: float, n: int, seed: int) -> np.ndarray:
    """Depth errors divided by the first-order scale z·√2·σ / (pixel distance of the markers)."""
    rng = np.random.default_rng(seed)
    out = []
    for _ in range(n):
        X_WC, _, p_CM, xi = _random_view(rng)
        noisy = xi + rng.normal(0.0, sigma_px, 4)
        _, z_hat = _solve(noisy, X_WC)
        scale = p_CM[:, 2] * np.sqrt(2) * sigma_px / np.linalg.norm(xi[:2] - xi[2:])
        out.append((z_hat - p_CM[:, 2]) / scale)
    return np.asarray(out)


def test_degrades_gracefully_with_pixel_noise():
    e = _normalized_depth_errors(0.5, 400, seed=1)
    # Depth error is of the first-order size z·√2σ/d (d: pixel distance of the markers)
    # and never blows up: RMS ≤ 1.2, every error < 5 of these units.
    rms = np.sqrt(np.mean(e**2))
    assert 0.8 < rms < 1.2
    assert np.max(np.abs(e)) < 5.0
    # Linear in the noise: ten times less noise, same normalized error (seeded, same draws).
    e_small = _normalized_depth_errors(0.05, 400, seed=1)
    assert np.sqrt(np.mean(e_small**2)) == pytest.approx(rms, rel=0.05)
    # Concrete figure for the paper's setting: mast 1.3 m in front, fronto-parallel,
    # 0.5 px noise → depth std ≈ z²·√2σ/(f·Δh) ≈ 7.2 mm (checked within 15 %).
    rng = np.random.default_rng(2)
    R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along +x
    X_WC = RigidTransform(RotationMatrix(R_WC), [0.0, 0.0, 0.5])
    p_WM = np.array([[1.3, 0.0, 0.5 + DH / 2], [1.3, 0.0, 0.5 - DH / 2]])
    xi = project((p_WM - X_WC.translation()) @ R_WC, F).reshape(-1)
    z = np.array([_solve(xi + rng.normal(0, 0.5, 4), X_WC)[1][0] for _ in range(2000)])
    assert z.std() == pytest.approx(1.3**2 * np.sqrt(2) * 0.5 / (F * DH), rel=0.15)


def test_target_point_noise_is_the_first_order_propagation():
    """The reconstructed midpoint's noise along the line of sight (W x here) and across it
    (W y), by Monte Carlo through the closed form, against target_point_noise_std_m: within
    10 % (2000 draws at 0.5 and 2 px, 1.65 m: the depth of Experiment II's ξd)."""
    rng = np.random.default_rng(5)
    R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along +x
    X_WC = RigidTransform(RotationMatrix(R_WC), [0.0, 0.0, 0.5])
    z0 = 1.65
    p_WM = np.array([[z0, 0.0, 0.5 + DH / 2], [z0, 0.0, 0.5 - DH / 2]])
    xi = project((p_WM - X_WC.translation()) @ R_WC, F).reshape(-1)
    for sigma in (0.5, 2.0):
        points = np.array(
            [target_point(_solve(xi + rng.normal(0, sigma, 4), X_WC)[0]) for _ in range(2000)]
        )
        along, across = target_point_noise_std_m(z0, sigma, F, DH)
        assert points[:, 0].std() == pytest.approx(along, rel=0.1)
        assert points[:, 1].std() == pytest.approx(across, rel=0.1)
    assert target_point_noise_std_m(z0, 0.5, F, DH)[0] == pytest.approx(0.01167, abs=1e-5)


def test_degenerate_geometry_raises():
    X_WC = RigidTransform()  # C = W: looking along W's +z, i.e. straight up the mast
    with pytest.raises(DegenerateReconstructionError, match="parallel"):
        _solve(np.array([10.0, 20.0, 10.0, 20.0]), X_WC)
    with pytest.raises(DegenerateReconstructionError, match="not finite"):
        _solve(np.array([np.nan, 0.0, 1.0, 2.0]), X_WC)
    # Camera looking along +x: marker 1 imaged *below* marker 2 cannot be the upper one.
    R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    X = RigidTransform(RotationMatrix(R_WC), [0.0, 0.0, 0.5])
    with pytest.raises(DegenerateReconstructionError, match="behind"):
        _solve(np.array([0.0, 60.0, 0.0, -60.0]), X)


def test_closed_form_equals_the_numpy_oracle():
    """The closed form (normal equations, cross-product degeneracy test) gives the SVD and
    lstsq oracle's positions and depths, with and without pixel noise, and refuses
    the same degenerate inputs with the same errors."""
    rng = np.random.default_rng(5)
    for k in range(300):
        X_WC, _, _, xi = _random_view(rng)
        xi = xi + (rng.normal(0.0, 2.0, 4) if k % 2 else 0.0)
        args = (F, X_WC.rotation().matrix(), X_WC.translation(), DH)
        p_ref, z_ref = reconstruct_markers(xi, *args)
        p_fast, z_fast = reconstruct_markers_closed_form(xi, *args)
        np.testing.assert_allclose(p_fast, p_ref, rtol=0, atol=1e-10)
        np.testing.assert_allclose(z_fast, z_ref, rtol=1e-10)
    R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along +x
    cases = [
        (np.eye(3), [10.0, 20.0, 10.0, 20.0], "parallel"),  # along the mast
        (np.eye(3), [10.0, 20.0, 10.0 + 1e-3, 20.0], "parallel"),  # 1.8e-6 rad apart
        (np.eye(3), [np.nan, 0.0, 1.0, 2.0], "not finite"),
        (R_WC, [0.0, 60.0, 0.0, -60.0], "behind"),
    ]
    for R, xi, match in cases:
        X = RigidTransform(RotationMatrix(R), [0.0, 0.0, 0.5])
        with pytest.raises(DegenerateReconstructionError, match=match):
            reconstruct_markers(np.array(xi), F, R, X.translation(), DH)
        with pytest.raises(DegenerateReconstructionError, match=match):
            reconstruct_markers_closed_form(np.array(xi), F, R, X.translation(), DH)
    # 2.4e-6 rad apart, just above the threshold: both solve (a mast 2.3 km away).
    xi = np.array([10.0, 20.0, 10.0 + 1.3e-3, 20.0])
    _, z_ref = reconstruct_markers(xi, F, np.eye(3), np.array([0.0, 0.0, 0.5]), DH)
    _, z_fast = reconstruct_markers_closed_form(xi, F, np.eye(3), np.array([0.0, 0.0, 0.5]), DH)
    np.testing.assert_allclose(z_fast, z_ref, rtol=1e-3)  # cond(A) ≈ 1e6 here


def test_target_point_is_the_midpoint():
    p_WM = np.array([[1.0, 2.0, 0.8], [1.0, 2.0, 0.5]])
    np.testing.assert_allclose(target_point(p_WM), [1.0, 2.0, 0.65])


def test_leaf_system_outputs_and_invalid_inputs():
    rng = np.random.default_rng(5)
    X_WC, p_WM, p_CM, xi = _random_view(rng)
    system = TargetReconstructor(ReconstructionParams(marker_separation_m=DH), focal_px=F)
    assert system.HasDirectFeedthrough(0, 0)
    ctx = system.CreateDefaultContext()
    system.GetInputPort("features_px").FixValue(ctx, xi)
    system.GetInputPort("valid").FixValue(ctx, [1.0, 1.0])
    system.GetInputPort("X_WC").FixValue(ctx, X_WC)
    np.testing.assert_allclose(system.GetOutputPort("p_WM").Eval(ctx), p_WM.reshape(-1), atol=1e-9)
    np.testing.assert_allclose(system.GetOutputPort("depths_m").Eval(ctx), p_CM[:, 2], rtol=1e-9)
    np.testing.assert_allclose(
        system.GetOutputPort("target_p_W").Eval(ctx), p_WM.mean(axis=0), atol=1e-9
    )
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 1.0
    # One marker not seen → invalid, NaN.
    system.GetInputPort("valid").FixValue(ctx, [1.0, 0.0])
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 0.0
    assert np.all(np.isnan(system.GetOutputPort("target_p_W").Eval(ctx)))
    assert np.all(np.isnan(system.GetOutputPort("depths_m").Eval(ctx)))
    # Degenerate geometry → invalid, NaN.
    system.GetInputPort("valid").FixValue(ctx, [1.0, 1.0])
    system.GetInputPort("features_px").FixValue(ctx, [5.0, 5.0, 5.0, 5.0])
    assert system.GetOutputPort("valid").Eval(ctx)[0] == 0.0
    assert np.all(np.isnan(system.GetOutputPort("p_WM").Eval(ctx)))


@pytest.mark.parametrize("value", [0.0, -0.3])
def test_bad_separation_names_the_field(value):
    with pytest.raises(ValueError, match="reconstruction.marker_separation_m"):
        ReconstructionParams(marker_separation_m=value)


def test_bad_focal_names_the_field():
    with pytest.raises(ValueError, match="camera.focal_px"):
        TargetReconstructor(focal_px=-1.0)


def test_params_load_from_yaml_and_revalidate():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(schema=ReconstructionParams, data="{marker_separation_m: 0.25}")
    assert params.marker_separation_m == 0.25
    bad = yaml_load_typed(schema=ReconstructionParams, data="{marker_separation_m: 0.0}")
    with pytest.raises(ValueError, match="reconstruction.marker_separation_m"):
        bad.validate()
