"""The true features against the geometric camera's noise-free pinhole and a closed form."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RollPitchYaw

from mmvs_drake.vision.camera import CameraParams, geometric_camera_frame_by_marker
from mmvs_drake.vision.true_features import TrueFeatures, true_features_px


def test_true_features_are_the_noise_free_geometric_camera():
    rng = np.random.default_rng(7)
    params = CameraParams(noise_std_px=0.0, width_px=10_000, height_px=10_000)
    for _ in range(20):
        R_WC = RollPitchYaw(rng.uniform(-0.3, 0.3, 3)).ToRotationMatrix().matrix()
        p_WC = rng.uniform(-1.0, 1.0, 3)
        p_WM = (p_WC + R_WC @ np.array([0.1, -0.2, 2.5]) + rng.normal(0, 0.1, (2, 3))).ravel()
        camera, _ = geometric_camera_frame_by_marker(R_WC, p_WC, p_WM, params, 0)
        np.testing.assert_allclose(true_features_px(R_WC, p_WC, p_WM, 550.0), camera, atol=1e-9)


def test_a_marker_behind_the_camera_has_no_true_pixel_and_one_out_of_view_has_one():
    p_WM = np.array([[2.0, 0.0, 1.0], [0.0, 0.0, -1.0]])  # 63° off axis; behind
    xi = true_features_px(np.eye(3), np.zeros(3), p_WM, 500.0)
    np.testing.assert_allclose(xi[:2], [1000.0, 0.0])  # f·x/z, far outside a 640-px image
    assert np.all(np.isnan(xi[2:]))


def test_the_system_projects_its_inputs():
    system = TrueFeatures(focal_px=400.0)
    context = system.CreateDefaultContext()
    X_WC = RigidTransform(RollPitchYaw(0.0, 0.0, np.pi / 2), [1.0, 0.0, 0.0])
    system.GetInputPort("X_WC").FixValue(context, AbstractValue.Make(X_WC))
    p_WM = np.array([1.0, 0.0, 2.0, 1.0, 0.5, 4.0])
    system.GetInputPort("p_WM").FixValue(context, p_WM)
    # R_WC is a quarter turn about z: ᶜx = ʷy, ᶜy = −(ʷx − 1), ᶜz = ʷz.
    expected = [0.0, 0.0, 400.0 * 0.5 / 4.0, 0.0]
    got = system.GetOutputPort("features_true_px").Eval(context)
    np.testing.assert_allclose(got, expected, atol=1e-12)
    with pytest.raises(ValueError, match="focal_px"):
        TrueFeatures(focal_px=0.0)
