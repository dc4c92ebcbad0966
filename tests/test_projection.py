"""Projection and Jacobians of mmvs_drake.vision.projection against finite differences."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from mmvs_drake.vision.projection import (
    FEATURE_INDICES,
    NUM_FEATURES,
    NUM_MARKERS,
    image_jacobian,
    project,
    select_features,
    stack_image_jacobians,
    stack_target_jacobians,
    target_jacobian,
    visible,
    visual_jacobian,
)

F = 550.0
H = 1e-5  # finite-difference step (s)
RTOL = 1e-5


def _rotvec_exp(w: np.ndarray) -> np.ndarray:
    return Rotation.from_rotvec(w).as_matrix()


def _random_scene(rng: np.random.Generator, r: int = 2):
    """A random camera pose X_WC and r points in front of it (p_WP, p_CP)."""
    R_WC = Rotation.random(random_state=rng.integers(1 << 31)).as_matrix()
    p_WC = rng.uniform(-2.0, 2.0, 3)
    z = rng.uniform(0.6, 3.0, r)
    xy = rng.uniform(-0.35, 0.35, (r, 2)) * z[:, None]
    p_CP = np.column_stack([xy, z])
    p_WP = p_WC + p_CP @ R_WC.T
    return R_WC, p_WC, p_WP, p_CP


def _pixels(R_WC, p_WC, p_WP):
    p_CP = (p_WP - p_WC) @ R_WC  # rows: R_CW (p_WP - p_WC)
    return project(p_CP, F).reshape(-1)


def _rel_err(a: np.ndarray, b: np.ndarray) -> float:
    return float(np.linalg.norm(a - b) / np.linalg.norm(b))


def test_project_matches_pinhole_and_convention():
    p_CP = np.array([[0.1, -0.2, 2.0], [0.0, 0.0, 1.0], [-0.3, 0.15, 0.5]])
    xi = project(p_CP, F)
    np.testing.assert_allclose(xi, F * p_CP[:, :2] / p_CP[:, 2:], rtol=1e-15)
    # Non-inverting: a point to the right (+x) and below (+y) has u > 0, v > 0.
    assert project(np.array([0.1, 0.1, 1.0]), F)[0, 0] > 0
    assert project(np.array([0.1, 0.1, 1.0]), F)[0, 1] > 0
    # Marker 1 above marker 2 (smaller ᶜy, since +y is down) gives v1 < v2.
    xi12 = project(np.array([[0.0, -0.15, 1.5], [0.0, 0.15, 1.5]]), F)
    assert xi12[0, 1] < xi12[1, 1]


def test_visible_flags_behind_and_outside():
    p_CP = np.array(
        [
            [0.0, 0.0, 1.0],  # centre
            [0.0, 0.0, -1.0],  # behind
            [0.0, 0.0, 0.04],  # closer than min depth
            [320.0 / F, 0.0, 1.0],  # exactly on the right border: inside
            [321.0 / F, 0.0, 1.0],  # one pixel outside
            [0.0, -241.0 / F, 1.0],  # above the image
            [np.nan, 0.0, 1.0],
        ]
    )
    np.testing.assert_array_equal(
        visible(p_CP, F, 640, 480, 0.05), [True, False, False, True, False, False, False]
    )


@pytest.mark.parametrize("seed", [0, 1, 2, 3, 4])
def test_image_jacobian_matches_finite_differences_of_camera_motion(seed):
    rng = np.random.default_rng(seed)
    R_WC, p_WC, p_WP, p_CP = _random_scene(rng, r=2)
    xi = project(p_CP, F).reshape(-1)
    J_I = stack_image_jacobians(xi, p_CP[:, 2], F)
    assert J_I.shape == (4, 6)
    for i in range(6):
        V_C = np.zeros(6)
        V_C[i] = rng.uniform(0.5, 1.5) * rng.choice([-1.0, 1.0])

        def pose(t, V_C=V_C):
            # Linear and angular velocity expressed in C: p_WC moves along R_WC v_C;
            # the body-frame angular velocity multiplies on the right.
            return R_WC @ _rotvec_exp(V_C[3:] * t), p_WC + t * (R_WC @ V_C[:3])

        Rp, pp = pose(H)
        Rm, pm = pose(-H)
        fd = (_pixels(Rp, pp, p_WP) - _pixels(Rm, pm, p_WP)) / (2 * H)
        assert _rel_err(J_I @ V_C, fd) <= RTOL, i
        for k in range(2):
            single = image_jacobian(xi[2 * k : 2 * k + 2], p_CP[k, 2], F) @ V_C
            assert _rel_err(single, fd[2 * k : 2 * k + 2]) <= RTOL


def test_image_jacobian_differs_from_papers_inverting_form_only_in_signs():
    u, v, z = 37.0, -52.0, 1.7
    ours = image_jacobian([u, v], z, F)
    paper = np.array(
        [
            [F / z, 0, u / z, u * v / F, (F**2 + u**2) / F, v],
            [0, F / z, v / z, (F**2 + v**2) / F, u * v / F, -u],
        ]
    )
    np.testing.assert_allclose(np.abs(ours), np.abs(paper), rtol=1e-14)
    flipped = np.sign(ours) != np.sign(paper)
    np.testing.assert_array_equal(
        flipped, [[1, 0, 0, 0, 1, 0], [0, 1, 0, 0, 1, 0]]
    )  # translational diagonal and the u·v/f, (f²+u²)/f column


@pytest.mark.parametrize("seed", [10, 11, 12, 13])
def test_target_jacobian_matches_finite_differences_of_point_motion(seed):
    rng = np.random.default_rng(seed)
    R_WC, p_WC, p_WP, p_CP = _random_scene(rng, r=2)
    J_o = stack_target_jacobians(p_CP, R_WC.T, F)
    assert J_o.shape == (4, 3)
    for i in range(3):
        p_dot = np.zeros(3)
        p_dot[i] = 0.7
        fd = (_pixels(R_WC, p_WC, p_WP + H * p_dot) - _pixels(R_WC, p_WC, p_WP - H * p_dot)) / (
            2 * H
        )
        # Eq. (7) with a still camera: ξ̇ = −J_o ʷṗ.
        assert _rel_err(-J_o @ p_dot, fd) <= RTOL
        for k in range(2):
            single = -target_jacobian(p_CP[k], R_WC.T, F) @ p_dot
            assert _rel_err(single, fd[2 * k : 2 * k + 2]) <= RTOL


def _composed_fd(R_WC, p_WC, p_WP, V_W, p_dot):
    """FD of ξ: camera with [linear; angular] velocity V_W (in W), point P with p_dot."""

    def xi(t):
        R = _rotvec_exp(V_W[3:] * t) @ R_WC  # angular velocity in W: left multiplication
        return _pixels(R, p_WC + t * V_W[:3], p_WP + t * p_dot)

    return (xi(H) - xi(-H)) / (2 * H)


@pytest.mark.parametrize("seed", [20, 21, 22, 23])
def test_visual_jacobian_matches_finite_differences_of_composed_motion(seed):
    rng = np.random.default_rng(seed)
    R_WC, p_WC, p_WP, p_CP = _random_scene(rng, r=2)
    R_CW = R_WC.T
    J_g = rng.normal(size=(6, 5))
    v = rng.normal(size=5)
    xi = project(p_CP, F).reshape(-1)
    J_I = stack_image_jacobians(xi, p_CP[:, 2], F)
    J = visual_jacobian(J_I, R_CW, J_g)
    assert J.shape == (3, 5)
    fd = _composed_fd(R_WC, p_WC, p_WP, J_g @ v, np.zeros(3))
    assert _rel_err(J @ v, fd[list(FEATURE_INDICES)]) <= RTOL
    J_full = visual_jacobian(J_I, R_CW, J_g, select=False)
    assert _rel_err(J_full @ v, fd) <= RTOL

    # Simultaneous camera and target motion: ξ̇ = J v − J_o ʷṗ (eq. 7), both markers
    # moving with the target's velocity.
    p_dot = rng.normal(scale=0.3, size=3)
    fd_both = _composed_fd(R_WC, p_WC, p_WP, J_g @ v, p_dot)
    J_o = select_features(stack_target_jacobians(p_CP, R_CW, F))
    assert J_o.shape == (3, 3)
    assert _rel_err(J @ v - J_o @ p_dot, fd_both[list(FEATURE_INDICES)]) <= RTOL


def test_select_features_picks_u1_v1_v2():
    stacked = np.array([1.0, 2.0, 3.0, 4.0])  # [u1, v1, u2, v2]
    assert stacked.size == 2 * NUM_MARKERS
    selected = select_features(stacked)
    assert selected.size == NUM_FEATURES
    np.testing.assert_array_equal(selected, [1, 2, 4])
    with pytest.raises(ValueError, match="at least 4 rows"):
        select_features(np.zeros(3))


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match="f_px"):
        project(np.array([0.0, 0.0, 1.0]), 0.0)
    with pytest.raises(ValueError, match="f_px"):
        image_jacobian([0.0, 0.0], 1.0, -1.0)
    with pytest.raises(ValueError, match="z_m"):
        image_jacobian([0.0, 0.0], 0.0, F)
    with pytest.raises(ValueError, match="depths_m"):
        stack_image_jacobians(np.zeros(4), np.ones(3), F)
