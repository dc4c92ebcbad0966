"""Tests of the minimum-norm visual kinematic controller, eq. (9).

The closed loop with perfect velocity tracking must obey eq. (13) in
normalized image coordinates, ξ̃̇/f = −L_K tanh(L_K⁻¹ K ξ̃/f); it is checked with
the Jacobians of eq. (7) and, independently, with finite differences of the
true projection through the real RobotKinematics.
"""

from __future__ import annotations

import numpy as np
import pytest
from paper_robot import PIONEER, kinematic_params
from pydrake.systems.analysis import Simulator
from scenes import F_PX, random_scene, true_features

from mmvs_drake.control.kinematic_controller import (
    LAWS,
    KinematicController,
    KinematicControllerParams,
    LawArrays,
    bound_velocity,
    compute_kinematic_command,
    dls_damping_squared,
    fast_command_from_valid_inputs,
    kinematic_control_law,
    normalized_visual_jacobians,
    predicted_marker_points,
    secondary_velocity,
    velocity_scale,
    virtual_features,
    weighted_pseudoinverse,
)
from mmvs_drake.robot.kinematics import RobotKinematics, q_dot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.models import MARKER_SEPARATION_M

LIMITS = robot_limits(PIONEER).velocity
#: The block takes the fast path; it equals the reference core to rounding
#: (test_fast_path_equals_the_reference), not bit for bit.
FAST_RTOL = 1e-9


@pytest.fixture(scope="module")
def kinematics() -> RobotKinematics:
    return RobotKinematics(PIONEER)


def _random_gains(rng):
    return dict(
        W=rng.uniform(0.5, 2.0, 5),
        K=rng.uniform(0.05, 0.3, 3),
        L_K=rng.uniform(0.1, 0.3, 3),
        D=rng.uniform(0.01, 0.3, 5),
        L_D=rng.uniform(0.1, 1.0, 5),
    )


def _closed_form_rate_px(params, xi_tilde_px):
    """ξ̇ (px/s) that eq. (13) predicts: f L_K tanh(L_K⁻¹ K ξ̃/f) (ξ̃̇ = −ξ̇)."""
    K, L_K = np.asarray(params.K), np.asarray(params.L_K)
    return F_PX * L_K * np.tanh(K * (xi_tilde_px / F_PX) / L_K)


# --------------------------------------------------------------------------------------------
# The weighted pseudo-inverse
# --------------------------------------------------------------------------------------------


def test_weighted_pseudoinverse_is_the_weighted_right_inverse():
    rng = np.random.default_rng(1)
    for _ in range(20):
        J = rng.normal(size=(3, 5))
        W_diag = rng.uniform(0.2, 5.0, 5)
        J_pinv = weighted_pseudoinverse(J, W_diag, damping_threshold=1e-3, damping=1e-3)
        W_inv = np.diag(1.0 / W_diag)
        expected = W_inv @ J.T @ np.linalg.inv(J @ W_inv @ J.T)
        np.testing.assert_allclose(J_pinv, expected, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(J @ J_pinv, np.eye(3), atol=1e-12)
        # A full SPD weight gives the same formula.
        A = rng.normal(size=(5, 5))
        W_full = A @ A.T + 5 * np.eye(5)
        W_full_inv = np.linalg.inv(W_full)
        expected_full = W_full_inv @ J.T @ np.linalg.inv(J @ W_full_inv @ J.T)
        np.testing.assert_allclose(weighted_pseudoinverse(J, W_full), expected_full, rtol=1e-9)


def test_weighted_pseudoinverse_minimizes_the_weighted_norm():
    """Among solutions of J v = b, J# b has the least vᵀWv (perturb along the null space)."""
    rng = np.random.default_rng(2)
    J = rng.normal(size=(3, 5))
    W = rng.uniform(0.5, 3.0, 5)
    b = rng.normal(size=3)
    v = weighted_pseudoinverse(J, W) @ b
    null = np.linalg.svd(J)[2][3:].T
    for _ in range(20):
        other = v + null @ rng.normal(size=2)
        np.testing.assert_allclose(J @ other, b, atol=1e-12)
        assert other @ (W * other) > v @ (W * v)


def test_damped_least_squares_engages_near_singular_and_stays_finite():
    rng = np.random.default_rng(3)
    W = rng.uniform(0.5, 2.0, 5)
    eps, lam = 0.01, 0.01
    J_good = rng.normal(size=(3, 5))
    # Third row almost a combination of the first two: σ_min(J W^{-1/2}) ≈ 1e-9.
    for delta in (1e-9, 0.0):
        J = J_good.copy()
        J[2] = 0.3 * J[0] - 0.7 * J[1] + delta * rng.normal(size=5)
        sigma_min = np.linalg.svd(J / np.sqrt(W), compute_uv=False)[-1]
        assert sigma_min < eps
        lam_sq = lam**2 * (1 - (sigma_min / eps) ** 2)
        assert dls_damping_squared(sigma_min, eps, lam) == pytest.approx(lam_sq, rel=1e-12)
        J_pinv = weighted_pseudoinverse(J, W, eps, lam)
        W_inv = np.diag(1 / W)
        expected = W_inv @ J.T @ np.linalg.inv(J @ W_inv @ J.T + lam_sq * np.eye(3))
        np.testing.assert_allclose(J_pinv, expected, rtol=1e-8, atol=1e-10)
        assert np.all(np.isfinite(J_pinv))
        # Bounded by the threshold gain 1/ε on the W^{1/2} scale.
        assert np.linalg.norm(np.sqrt(W)[:, None] * J_pinv, 2) <= 1.0 / eps + 1e-9
        # The whole law stays finite too.
        g = _random_gains(rng)
        v_c, _, _ = kinematic_control_law(
            J, rng.normal(size=(3, 3)), rng.normal(size=3), rng.normal(size=3),
            rng.normal(size=5), W, g["K"], g["L_K"], g["D"], g["L_D"], eps, lam,
        )  # fmt: skip
        assert np.all(np.isfinite(v_c))
    # Undamped, the same J gives a huge (or infinite) gain: damping is what keeps it finite.
    J[2] = 0.3 * J[0] - 0.7 * J[1] + 1e-9 * rng.normal(size=5)
    assert np.linalg.norm(weighted_pseudoinverse(J, W), 2) > 1e6


def test_damped_pseudoinverse_is_continuous_at_the_threshold():
    rng = np.random.default_rng(4)
    W = np.ones(5)
    U, _, Vt = np.linalg.svd(rng.normal(size=(3, 5)), full_matrices=False)
    eps, lam = 0.01, 0.01
    below = U @ np.diag([2.0, 1.0, eps * (1 - 1e-9)]) @ Vt
    above = U @ np.diag([2.0, 1.0, eps * (1 + 1e-9)]) @ Vt
    np.testing.assert_allclose(
        weighted_pseudoinverse(below, W, eps, lam),
        weighted_pseudoinverse(above, W, eps, lam),
        atol=1e-5,
    )


# --------------------------------------------------------------------------------------------
# The control law on random matrices
# --------------------------------------------------------------------------------------------


def test_closed_loop_identity_on_random_matrices():
    """J v_c − J_o ṗ = L_K tanh(L_K⁻¹ K ξ̃): substituting (9) in (7) gives (13)."""
    rng = np.random.default_rng(5)
    for _ in range(50):
        g = _random_gains(rng)
        J, J_o = rng.normal(size=(3, 5)), rng.normal(size=(3, 3))
        p_dot, xi_tilde = rng.normal(size=3), rng.normal(scale=0.5, size=3)
        v0 = rng.normal(size=5)
        v_c, primary, secondary = kinematic_control_law(
            J, J_o, p_dot, xi_tilde, v0, g["W"], g["K"], g["L_K"], g["D"], g["L_D"], 1e-4, 1e-4
        )
        xi_dot = J @ v_c - J_o @ p_dot
        expected = g["L_K"] * np.tanh(g["K"] * xi_tilde / g["L_K"])
        np.testing.assert_allclose(xi_dot, expected, rtol=1e-10, atol=1e-12)
        np.testing.assert_allclose(v_c, primary + secondary, atol=1e-15)
        # Secondary: exactly the projection of the saturated v0.
        J_pinv = weighted_pseudoinverse(J, g["W"])
        sat = g["L_D"] * np.tanh(g["D"] * v0 / g["L_D"])
        np.testing.assert_allclose(secondary, (np.eye(5) - J_pinv @ J) @ sat, atol=1e-12)


def test_secondary_objectives_do_not_move_the_features():
    """J (I − J#J) v0 = 0 for random v0: the null-space term leaves ξ̇ unchanged."""
    rng = np.random.default_rng(6)
    for _ in range(50):
        g = _random_gains(rng)
        J = rng.normal(size=(3, 5))
        J_pinv = weighted_pseudoinverse(J, g["W"])
        v0 = rng.normal(scale=3.0, size=5)
        np.testing.assert_allclose(J @ (np.eye(5) - J_pinv @ J) @ v0, 0.0, atol=1e-12)
        _, _, secondary = kinematic_control_law(
            J, np.zeros((3, 3)), np.zeros(3), np.zeros(3), v0,
            g["W"], g["K"], g["L_K"], g["D"], g["L_D"],
        )  # fmt: skip
        assert np.linalg.norm(secondary) > 1e-3  # it does move the robot ...
        np.testing.assert_allclose(J @ secondary, 0.0, atol=1e-12)  # ... but not the image


def test_secondary_velocity_components():
    theta = np.array([0.1, 0.2, -0.3])
    theta_d = np.array([0.0, 0.6, -1.2])
    k_v = np.array([1.0, 2.0, 3.0])
    v0 = secondary_velocity(0.25, -0.4, theta, theta_d, k_v)
    np.testing.assert_allclose(v0, [-0.25, -0.4, -0.1, 0.8, -2.7])


# --------------------------------------------------------------------------------------------
# The closed loop with the real robot kinematics
# --------------------------------------------------------------------------------------------


def test_closed_loop_obeys_eq13_with_real_kinematics(kinematics):
    """ξ̇ from eq. (7) and from finite differences of the true projection, against (13)."""
    rng = np.random.default_rng(7)
    params = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    checked = 0
    while checked < 6:
        q, p_W1, p_W2, features, depths = random_scene(kinematics, rng)
        p_dot_W = rng.uniform(-0.3, 0.3, 3) * np.array([1, 1, 0.2])
        obstacle_v = rng.uniform(-0.5, 0.5, 2)  # exercises the null-space term too
        cmd = compute_kinematic_command(
            params, kinematics, q, features, np.ones(2), depths, p_dot_W, obstacle_v
        )
        if cmd.damping_squared > 0:
            continue  # eq. (13) is exact only for the undamped inverse
        checked += 1
        assert not cmd.stopped
        assert np.linalg.norm(cmd.secondary) > 1e-6
        xi = features[[0, 1, 3]]
        np.testing.assert_allclose(cmd.xi_px, xi)
        np.testing.assert_allclose(cmd.xi_tilde_px, np.asarray(params.xi_d) - xi)
        expected_rate = _closed_form_rate_px(params, cmd.xi_tilde_px)

        # (a) eq. (7) with the pixel Jacobians: ξ̇ = J v_c − J_o ṗ.
        X_WC = kinematics.X_WC(q)
        J_n, J_o_n = normalized_visual_jacobians(
            features, depths, X_WC.rotation().inverse().matrix(),
            kinematics.camera_jacobian(q), F_PX,
        )  # fmt: skip
        xi_dot_model = F_PX * (J_n @ cmd.v_c - J_o_n @ p_dot_W)
        np.testing.assert_allclose(xi_dot_model, expected_rate, rtol=1e-9, atol=1e-9)

        # (b) central differences of the true projection: robot moved by v_c
        # through the unicycle map, markers moved by ṗ.
        h = 1e-5
        q_rate = q_dot(q, cmd.v_c, PIONEER)
        f_plus, _ = true_features(
            kinematics, q + h * q_rate, p_W1 + h * p_dot_W, p_W2 + h * p_dot_W
        )
        f_minus, _ = true_features(
            kinematics, q - h * q_rate, p_W1 - h * p_dot_W, p_W2 - h * p_dot_W
        )
        xi_dot_fd = ((f_plus - f_minus) / (2 * h))[[0, 1, 3]]
        np.testing.assert_allclose(xi_dot_fd, expected_rate, rtol=1e-5, atol=1e-5)
        # ξ̃̇ = −ξ̇ (ξd constant): eq. (13) in normalized coordinates.
        K, L_K = np.asarray(params.K), np.asarray(params.L_K)
        np.testing.assert_allclose(
            -xi_dot_fd / F_PX, -L_K * np.tanh(K * (cmd.xi_tilde_px / F_PX) / L_K), atol=1e-8
        )


def _rk4_closed_form(xi_tilde0_n, K, L_K, T, steps=2000):
    """Independent integration of ξ̃̇ = −L_K tanh(L_K⁻¹ K ξ̃) (normalized)."""
    x, dt = np.array(xi_tilde0_n, dtype=float), T / steps
    rhs = lambda y: -L_K * np.tanh(K * y / L_K)  # noqa: E731
    for _ in range(steps):
        k1 = rhs(x)
        k2 = rhs(x + 0.5 * dt * k1)
        k3 = rhs(x + 0.5 * dt * k2)
        k4 = rhs(x + dt * k3)
        x = x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)
    return x


def test_lyapunov_function_decreases_along_a_trajectory(kinematics):
    """V = ½ξ̃ᵀξ̃ (eq. 14) decreases with v = v_c, the target moving; ξ̃(T) matches (13)."""
    rng = np.random.default_rng(8)
    params = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    q = np.array([0.0, 0.0, 0.0, -0.1, 0.6, -1.2])
    X_WC = kinematics.X_WC(q)
    p_W1 = X_WC @ np.array([0.05, -0.15, 1.5])
    p_W2 = p_W1 - np.array([0.0, 0.0, MARKER_SEPARATION_M])
    p_dot_W = np.array([0.15, 0.05, 0.0])  # target driving on the floor
    features, depths = true_features(kinematics, q, p_W1, p_W2)
    xi0 = features[[0, 1, 3]]
    params.xi_d = list(xi0 + rng.uniform(-40, 40, 3))

    dt, T = 0.002, 4.0
    V = []
    for _ in range(round(T / dt)):
        features, depths = true_features(kinematics, q, p_W1, p_W2)
        cmd = compute_kinematic_command(
            params, kinematics, q, features, np.ones(2), depths, p_dot_W, np.zeros(2)
        )
        assert not cmd.stopped and cmd.damping_squared == 0.0
        V.append(0.5 * float(cmd.xi_tilde_px @ cmd.xi_tilde_px))
        # Heun (RK2) step of the robot with v = v_c held, the target at constant speed.
        q_mid = q + dt * q_dot(q, cmd.v_c, PIONEER)
        q = q + 0.5 * dt * (q_dot(q, cmd.v_c, PIONEER) + q_dot(q_mid, cmd.v_c, PIONEER))
        p_W1, p_W2 = p_W1 + dt * p_dot_W, p_W2 + dt * p_dot_W
    features, _ = true_features(kinematics, q, p_W1, p_W2)
    xi_tilde_T = np.asarray(params.xi_d) - features[[0, 1, 3]]
    V = np.array(V)
    assert np.all(np.diff(V) < 0), "V must decrease at every step (eq. 15)"
    assert V[-1] < 0.4 * V[0]
    K, L_K = np.asarray(params.K), np.asarray(params.L_K)
    xi_tilde0_n = (np.asarray(params.xi_d) - xi0) / F_PX
    expected = F_PX * _rk4_closed_form(xi_tilde0_n, K, L_K, T)
    # The command is held over each step (sampled), so agreement is O(dt).
    np.testing.assert_allclose(xi_tilde_T, expected, atol=0.05)


# --------------------------------------------------------------------------------------------
# The fast path against the reference
# --------------------------------------------------------------------------------------------


def _assert_same_command(fast, reference):
    for name in ("v_c", "primary", "secondary", "xi_px", "xi_tilde_px"):
        np.testing.assert_allclose(
            getattr(fast, name), getattr(reference, name), rtol=FAST_RTOL, atol=1e-13
        )
    for name in ("manipulability", "arm_manipulability", "condition_number", "scale"):
        assert getattr(fast, name) == pytest.approx(
            getattr(reference, name), rel=FAST_RTOL, abs=1e-15, nan_ok=True
        ), name
    assert fast.damping_squared == pytest.approx(reference.damping_squared, rel=1e-7, abs=1e-15)
    assert (fast.stopped, fast.searching) == (reference.stopped, reference.searching)


def test_fast_path_equals_the_reference(kinematics):
    """The block's fast path (closed-form rows, one 3×3 solve, eigenvalues of J W⁻¹ Jᵀ) gives
    the reference's command: tracking with W = I and random weights and gains, damped
    and undamped, bounded and not, the search on virtual features, for each primary law."""
    rng = np.random.default_rng(21)
    theta_d = list(kinematics.optimal_arm_angles())
    damped = bounded = 0
    for trial in range(120):
        gains = {} if trial % 2 else {k: list(v) for k, v in _random_gains(rng).items()}
        law = LAWS[trial % len(LAWS)]  # every primary law (issue 12's baselines) too
        params = kinematic_params(theta_d=theta_d, law=law, **gains)
        arrays = LawArrays.from_params(params, PIONEER)
        q, p_W1, p_W2, features, depths = random_scene(kinematics, rng)
        p_dot, obstacle_v = rng.normal(0, 0.3, 3), rng.normal(0, 0.3, 2)
        limits = LIMITS * (0.05 if trial % 3 == 0 else 1.0)
        valid = np.ones(2) if trial % 5 else np.zeros(2)  # every fifth: the search
        target = 0.5 * (p_W1 + p_W2) + rng.normal(0, 0.05, 3)
        args = (params, kinematics, q, features, valid, depths, p_dot, obstacle_v, limits)
        extra = dict(target_p_W_hat=target, lost_time_s=0.04)
        reference = compute_kinematic_command(*args, **extra)
        fast = compute_kinematic_command(*args, **extra, fast=arrays)
        _assert_same_command(fast, reference)
        damped += reference.damping_squared > 0
        bounded += reference.scale < 1.0
    assert damped >= 5 and bounded >= 20


def test_fast_path_hands_a_singular_undamped_jacobian_to_the_reference(kinematics):
    """Both markers at one pixel and depth, no damping: J W⁻¹ Jᵀ is singular, and the
    reference's Moore–Penrose truncation decides (the fast path returns None)."""
    params = kinematic_params(
        theta_d=list(kinematics.optimal_arm_angles()), damping_threshold=0.0, damping=0.0
    )
    q = np.array([0.0, 0.0, 0.2, 0.1, 0.6, -1.2])
    features, depths = np.array([10.0, -20.0, 10.0, -20.0]), np.array([1.5, 1.5])
    args = (params, kinematics, q, features, np.ones(2), depths, np.zeros(3), np.zeros(2))
    camera = kinematics.camera_kinematics(q)
    arrays = LawArrays.from_params(params, PIONEER)
    assert (
        fast_command_from_valid_inputs(
            params, arrays, camera, q, features, depths, np.zeros(3), np.zeros(2),
            camera.arm_manipulability, LIMITS,
        )
        is None
    )  # fmt: skip
    reference = compute_kinematic_command(*args, LIMITS)
    _assert_same_command(compute_kinematic_command(*args, LIMITS, fast=arrays), reference)
    assert np.all(np.isfinite(reference.v_c))


# --------------------------------------------------------------------------------------------
# The LeafSystem
# --------------------------------------------------------------------------------------------


def _make_controller(kinematics, params=None, num_valid=2):
    params = params or kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    system = KinematicController(params, kinematics, num_valid=num_valid)
    context = system.CreateDefaultContext()
    return system, context, params


def _fix_inputs(system, context, q, features, valid, depths, p_dot, obstacle_v=None):
    system.GetInputPort("q").FixValue(context, q)
    system.GetInputPort("features_px").FixValue(context, features)
    system.GetInputPort("valid").FixValue(context, valid)
    system.GetInputPort("depths_m").FixValue(context, depths)
    system.GetInputPort("target_v_W_hat").FixValue(context, p_dot)
    if obstacle_v is not None:
        system.GetInputPort("obstacle_v").FixValue(context, obstacle_v)


def _update(system, context):
    """Runs the periodic discrete update once and stores the result in the context."""
    context.SetDiscreteState(system.EvalUniquePeriodicDiscreteUpdate(context))


def _output(system, context, name):
    return system.GetOutputPort(name).Eval(context)


def test_leaf_system_holds_the_command_of_the_core(kinematics):
    rng = np.random.default_rng(9)
    system, context, params = _make_controller(kinematics)
    q, _, _, features, depths = random_scene(kinematics, rng)
    p_dot, obstacle_v = np.array([0.1, -0.05, 0.0]), np.array([0.2, -0.3])
    _fix_inputs(system, context, q, features, np.ones(2), depths, p_dot, obstacle_v)
    assert system.num_input_ports() == 7
    sizes = {
        "v_c": 5, "v_c_primary": 5, "v_c_secondary": 5, "v_c_scale": 1, "manipulability": 1,
        "arm_manipulability": 1, "condition_number": 1, "dls_damping_squared": 1,
        "xi_px": 3, "xi_tilde_px": 3, "searching": 1, "stopped": 1, "lost_time_s": 1,
    }  # fmt: skip
    for name, size in sizes.items():
        assert system.GetOutputPort(name).size() == size

    simulator = Simulator(system, context)
    simulator.Initialize()  # the initialization event computes v_c at t = 0
    expected = compute_kinematic_command(
        params, kinematics, q, features, np.ones(2), depths, p_dot, obstacle_v, LIMITS
    )
    np.testing.assert_allclose(_output(system, context, "v_c"), expected.v_c, rtol=FAST_RTOL)
    np.testing.assert_allclose(
        _output(system, context, "v_c_primary"), expected.primary, rtol=FAST_RTOL
    )
    np.testing.assert_allclose(
        _output(system, context, "v_c_secondary"), expected.secondary, rtol=FAST_RTOL
    )
    assert np.linalg.norm(expected.v_c) > 1e-3
    J_n, _ = normalized_visual_jacobians(
        features, depths, kinematics.X_WC(q).rotation().inverse().matrix(),
        kinematics.camera_jacobian(q), F_PX,
    )  # fmt: skip
    w = _output(system, context, "manipulability")[0]
    assert w == pytest.approx(np.sqrt(np.linalg.det(J_n @ J_n.T)), rel=1e-10)
    assert _output(system, context, "condition_number")[0] == pytest.approx(
        np.linalg.cond(J_n), rel=1e-10
    )
    assert _output(system, context, "arm_manipulability")[0] == pytest.approx(
        kinematics.arm_manipulability(q[3:])
    )
    assert _output(system, context, "stopped")[0] == 0.0

    # Held between samples: new inputs only show after the next update at 1/rate.
    simulator.AdvanceTo(0.25 / params.rate_hz)  # runs the periodic update of t = 0
    np.testing.assert_allclose(_output(system, context, "v_c"), expected.v_c, rtol=FAST_RTOL)
    features2 = features + 5.0
    system.GetInputPort("features_px").FixValue(context, features2)
    simulator.AdvanceTo(0.75 / params.rate_hz)
    np.testing.assert_allclose(_output(system, context, "v_c"), expected.v_c, rtol=FAST_RTOL)
    simulator.AdvanceTo(1.25 / params.rate_hz)  # past the update at t = 1/rate
    expected2 = compute_kinematic_command(
        params, kinematics, q, features2, np.ones(2), depths, p_dot, obstacle_v, LIMITS
    )
    np.testing.assert_allclose(_output(system, context, "v_c"), expected2.v_c, rtol=FAST_RTOL)


def test_unconnected_obstacle_port_reads_zero_and_switches_work(kinematics):
    rng = np.random.default_rng(10)
    q, _, _, features, depths = random_scene(kinematics, rng)
    p_dot = np.zeros(3)
    theta_d = list(kinematics.optimal_arm_angles())
    system, context, params = _make_controller(kinematics)
    _fix_inputs(system, context, q, features, np.ones(2), depths, p_dot)  # no obstacle_v
    _update(system, context)
    expected = compute_kinematic_command(
        params, kinematics, q, features, np.ones(2), depths, p_dot, np.zeros(2), LIMITS
    )
    np.testing.assert_allclose(_output(system, context, "v_c"), expected.v_c, rtol=FAST_RTOL)
    # Both secondary objectives off: no null-space term at all.
    off = kinematic_params(theta_d=theta_d, use_obstacle_avoidance=False, use_manipulability=False)
    cmd = compute_kinematic_command(
        off, kinematics, q, features, np.ones(2), depths, p_dot, np.array([1.0, 1.0])
    )
    np.testing.assert_allclose(cmd.secondary, 0.0, atol=1e-15)
    # Obstacle term alone: v0 = [−u_obs, ω_obs, 0, 0, 0] projected.
    obs_only = kinematic_params(theta_d=theta_d, use_manipulability=False)
    cmd = compute_kinematic_command(
        obs_only, kinematics, q, features, np.ones(2), depths, p_dot, np.array([0.3, -0.5])
    )
    assert np.linalg.norm(cmd.secondary) > 1e-4


@pytest.mark.parametrize(
    "case", ["marker_2_invalid", "marker_1_invalid", "nan_feature", "bad_depth", "nan_velocity"]
)
def test_safe_stop_with_invalid_inputs(kinematics, case):
    rng = np.random.default_rng(11)
    q, _, _, features, depths = random_scene(kinematics, rng)
    valid, p_dot = np.ones(2), np.array([0.2, 0.0, 0.0])
    if case == "marker_2_invalid":
        valid = np.array([1.0, 0.0])
    elif case == "marker_1_invalid":
        valid = np.array([0.0, 1.0])
    elif case == "nan_feature":
        features = features.copy()
        features[2] = np.nan
    elif case == "bad_depth":
        depths = np.array([depths[0], 0.0])
    elif case == "nan_velocity":
        p_dot = np.array([np.nan, 0.0, 0.0])
    system, context, _ = _make_controller(kinematics)
    _fix_inputs(system, context, q, features, valid, depths, p_dot, np.array([0.3, 0.3]))
    # Start from a nonzero held command, then update with the bad input.
    context.get_mutable_discrete_state(0).SetFromVector(np.ones(5))
    _update(system, context)
    v_c = _output(system, context, "v_c")
    np.testing.assert_array_equal(v_c, np.zeros(5))
    assert _output(system, context, "stopped")[0] == 1.0
    assert np.all(np.isfinite(_output(system, context, "v_c_secondary")))


def test_single_valid_flag(kinematics):
    rng = np.random.default_rng(12)
    q, _, _, features, depths = random_scene(kinematics, rng)
    system, context, _ = _make_controller(kinematics, num_valid=1)
    for flag, stopped in ((1.0, 0.0), (0.0, 1.0)):
        _fix_inputs(system, context, q, features, [flag], depths, np.zeros(3), np.zeros(2))
        _update(system, context)
        assert _output(system, context, "stopped")[0] == stopped
        assert (np.linalg.norm(_output(system, context, "v_c")) > 0) == (flag == 1.0)


# --------------------------------------------------------------------------------------------
# The bound on v_c
# --------------------------------------------------------------------------------------------


def test_bound_velocity_scales_the_whole_vector_by_one_factor():
    """s = min(1, min_i l_i/|v_i|): the binding component lands on its limit, the rest ∥ v."""
    limits = np.array([0.7, 2.44, 1.0, 1.0, 1.0])
    v = np.array([-9.76, 0.5, 0.2, -3.0, 0.1])
    bounded, s = bound_velocity(v, limits)
    assert s == pytest.approx(min(0.7 / 9.76, 1.0 / 3.0))
    np.testing.assert_allclose(bounded, s * v, rtol=1e-15)
    assert np.all(np.abs(bounded) <= limits * (1 + 1e-12))
    assert abs(bounded[0]) == pytest.approx(0.7)  # u binds: 0.7/9.76 < 1/3
    assert np.linalg.norm(np.cross(bounded[:3], v[:3])) < 1e-12  # parallel
    inside = np.array([0.5, -2.0, 0.9, -0.9, 0.0])
    np.testing.assert_array_equal(bound_velocity(inside, limits)[0], inside)
    assert velocity_scale(inside, limits) == 1.0
    assert velocity_scale(np.array([0.0, 10.0]), np.array([np.inf, 2.0])) == pytest.approx(0.2)


def test_command_over_the_limits_is_the_unbounded_one_scaled(kinematics):
    """The law's command, including J_o ʷṗ, comes out s·v_c (same image-space direction)."""
    rng = np.random.default_rng(21)
    params = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    checked = 0
    while checked < 5:
        q, _, _, features, depths = random_scene(kinematics, rng)
        p_dot = rng.uniform(-1.5, 1.5, 3) * np.array([1, 1, 0])  # a fast target
        args = (params, kinematics, q, features, np.ones(2), depths, p_dot, np.zeros(2))
        free, bounded = compute_kinematic_command(*args), compute_kinematic_command(*args, LIMITS)
        s = min(1.0, float(np.min(LIMITS / np.abs(free.v_c))))
        if s > 0.99:
            continue
        checked += 1
        assert bounded.scale == pytest.approx(s, rel=1e-12)
        np.testing.assert_allclose(bounded.v_c, s * free.v_c, rtol=1e-12)
        np.testing.assert_allclose(bounded.primary, s * free.primary, rtol=1e-12)
        np.testing.assert_allclose(bounded.primary + bounded.secondary, bounded.v_c, atol=1e-12)
        assert np.max(np.abs(bounded.v_c) / LIMITS) == pytest.approx(1.0)
        np.testing.assert_allclose(bounded.xi_tilde_px, free.xi_tilde_px)


# --------------------------------------------------------------------------------------------
# Target search
# --------------------------------------------------------------------------------------------


def test_virtual_features_of_the_true_midpoint_are_thetrue_features(kinematics):
    rng = np.random.default_rng(22)
    for _ in range(5):
        q, p_W1, p_W2, features, depths = random_scene(kinematics, rng)
        p_WM = predicted_marker_points(0.5 * (p_W1 + p_W2), MARKER_SEPARATION_M)
        np.testing.assert_allclose(p_WM, np.vstack([p_W1, p_W2]), atol=1e-12)
        px, z = virtual_features(kinematics.X_WC(q), p_WM, F_PX)
        np.testing.assert_allclose(px, features, atol=1e-9)
        np.testing.assert_allclose(z, depths, atol=1e-12)


def test_search_runs_the_law_on_the_predicted_features_then_stops(kinematics):
    """Invalid features, p̂ = the markers' midpoint: the tracking command, bounded, searching."""
    rng = np.random.default_rng(23)
    params = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    q, p_W1, p_W2, features, depths = random_scene(kinematics, rng)
    p_dot, p_hat = np.array([0.3, -0.2, 0.0]), 0.5 * (p_W1 + p_W2)
    common = (params, kinematics, q)
    tracked = compute_kinematic_command(
        *common, features, np.ones(2), depths, p_dot, np.zeros(2), LIMITS
    )
    lost = (np.full(4, np.nan), np.zeros(2), np.full(2, np.nan), p_dot, np.zeros(2), LIMITS)
    search = compute_kinematic_command(*common, *lost, p_hat, lost_time_s=1.0)
    assert search.searching and not search.stopped
    np.testing.assert_allclose(search.v_c, tracked.v_c, rtol=1e-9, atol=1e-12)
    assert np.all(np.abs(search.v_c) <= LIMITS * (1 + 1e-12))
    assert np.all(np.isnan(search.xi_px))  # no measurement
    # Timed out, no estimate, or the prediction behind the camera: a safe stop.
    X_WC = kinematics.X_WC(q)
    behind = X_WC.multiply(np.array([0.0, 0.0, -1.0]))
    for p, t in ((p_hat, params.search_time_s + 0.04), (np.full(3, np.nan), 0.0), (behind, 0.0)):
        cmd = compute_kinematic_command(*common, *lost, p, lost_time_s=t)
        assert cmd.stopped and not cmd.searching
        np.testing.assert_array_equal(cmd.v_c, np.zeros(5))


def test_leaf_system_searches_for_search_time_s_then_stops_and_resumes(kinematics):
    rng = np.random.default_rng(24)
    params = kinematic_params(
        theta_d=list(kinematics.optimal_arm_angles()), rate_hz=25.0, search_time_s=0.2
    )
    system, context, _ = _make_controller(kinematics, params)
    q, p_W1, p_W2, features, depths = random_scene(kinematics, rng)
    p_hat = 0.5 * (p_W1 + p_W2)
    system.GetInputPort("target_p_W_hat").FixValue(context, p_hat)
    _fix_inputs(system, context, q, features, [1.0, 0.0], depths, np.zeros(3), np.zeros(2))
    flags = []
    for _ in range(8):
        _update(system, context)
        flags.append(
            [_output(system, context, n)[0] for n in ("searching", "stopped", "lost_time_s")]
        )
    flags = np.array(flags)
    # 0.2 s at 25 Hz: the updates at lost times 0.04 … 0.20 s search, the later ones stop.
    np.testing.assert_allclose(flags[:, 2], 0.04 * np.arange(1, 9), rtol=1e-12)
    np.testing.assert_array_equal(flags[:, 0], [1, 1, 1, 1, 1, 0, 0, 0])
    np.testing.assert_array_equal(flags[:, 1], 1 - flags[:, 0])
    np.testing.assert_array_equal(_output(system, context, "v_c"), np.zeros(5))
    system.GetInputPort("valid").FixValue(context, np.ones(2))  # back in view
    _update(system, context)
    assert _output(system, context, "searching")[0] == 0.0
    assert _output(system, context, "stopped")[0] == 0.0
    assert _output(system, context, "lost_time_s")[0] == 0.0
    assert np.linalg.norm(_output(system, context, "v_c")) > 0


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("W", [1.0, 1.0, 0.0, 1.0, 1.0], r"kinematic\.W must be positive definite"),
        ("W", [1.0, 1.0, 1.0], r"kinematic\.W must have 5 entries"),
        ("K", [0.12, -0.1, 0.12], r"kinematic\.K must be positive definite"),
        ("K", [0.12, 0.12], r"kinematic\.K must have 3 entries"),
        ("L_K", [0.15, 0.15, 0.0], r"kinematic\.L_K must be positive definite"),
        ("L_K", [0.15] * 5, r"kinematic\.L_K must have 3 entries"),
        ("D", [0.14, 0.2, 0.02, -0.02, 0.02], r"kinematic\.D must be positive definite"),
        ("D", [0.14, 0.2], r"kinematic\.D must have 5 entries"),
        ("L_D", [0.7, 1.0, 0.1, 0.1, 0.0], r"kinematic\.L_D must be positive definite"),
        ("L_D", [0.7] * 6, r"kinematic\.L_D must have 5 entries"),
        ("theta_d", [0.0, 0.6], r"kinematic\.theta_d must have 3 entries"),
        ("k_v", [1.0, 0.0, 1.0], r"kinematic\.k_v must be positive definite"),
        ("xi_d", [0.0, float("nan"), 1.0], r"kinematic\.xi_d must be finite"),
        ("focal_px", -1.0, r"kinematic\.focal_px must be > 0"),
        ("rate_hz", 0.0, r"kinematic\.rate_hz must be > 0"),
        ("damping", 0.0, r"kinematic\.damping must be > 0"),
        ("search_time_s", -1.0, r"kinematic\.search_time_s must be >= 0"),
        ("search_min_depth_m", 0.0, r"kinematic\.search_min_depth_m must be > 0"),
    ],
)
def test_bad_parameters_name_the_field(field, value, message):
    # A size is checked against the robot (here the paper's, whose v has 5 entries).
    with pytest.raises(ValueError, match=message):
        kinematic_params(**{field: value}).validate(robot=PIONEER)
    # Also when set after construction (as yaml_load_typed does) and validated again.
    params = kinematic_params()
    setattr(params, field, value)
    with pytest.raises(ValueError, match=message):
        params.validate(robot=PIONEER)


def test_controller_rejects_invalid_params(kinematics):
    params = kinematic_params()
    params.L_K = [0.15, -1.0, 0.15]
    with pytest.raises(ValueError, match=r"kinematic\.L_K must be positive definite"):
        KinematicController(params, kinematics)
    with pytest.raises(ValueError, match="num_valid"):
        KinematicController(kinematic_params(), kinematics, num_valid=3)


def test_params_load_with_yaml_load_typed():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(
        schema=KinematicControllerParams,
        data="W: [2.0, 2.0, 1.0, 1.0, 1.0]\nK: [0.1, 0.1, 0.1]\nuse_manipulability: false\n",
    )
    params.validate()
    assert params.W == [2.0, 2.0, 1.0, 1.0, 1.0] and params.K == [0.1, 0.1, 0.1]
    assert params.use_manipulability is False and params.L_K == [0.15, 0.15, 0.15]
    # Over the robot's complete parameters (its layer), a wrong size is named.
    bad = yaml_load_typed(
        schema=KinematicControllerParams,
        data="L_D: [0.7, 1.0, 0.1]\n",
        defaults=kinematic_params(),
    )
    with pytest.raises(ValueError, match=r"kinematic\.L_D must have 5 entries"):
        bad.validate(robot=PIONEER)


def test_a_target_out_of_reach_is_given_up_after_give_up_s_and_resumed_when_near():
    from mmvs_drake.control.kinematic_controller import KinematicCommand, out_of_reach_step

    params = kinematic_params(give_up_error_px=150.0, give_up_s=0.2)
    zero = np.zeros(5)

    def command(error_px, scale, stopped=False):
        c = KinematicCommand(zero, zero, zero, 0.0, 0.0, 1.0, 0.0, np.zeros(3),
                             np.array([error_px, 0.0, 0.0]), stopped=stopped)  # fmt: skip
        c.scale = scale
        return c

    state = (False, 0.0)
    for _ in range(4):  # bounded and 200 px off for 4 frames of 40 ms: not yet 0.2 s
        state = out_of_reach_step(*state, command(200.0, 0.5), params, 0.04)
    assert state == (False, pytest.approx(0.16))
    state = out_of_reach_step(*state, command(200.0, 0.5), params, 0.04)
    assert state[0]  # 0.2 s: given up
    # Far but not bounded resets the timer; given up stays until the error halves.
    assert out_of_reach_step(False, 0.16, command(200.0, 1.0), params, 0.04) == (False, 0.0)
    assert out_of_reach_step(True, 0.0, command(100.0, 0.5), params, 0.04)[0]
    assert not out_of_reach_step(True, 0.0, command(70.0, 0.5), params, 0.04)[0]
    # give_up_s = 0 disables the rule.
    off = kinematic_params(give_up_s=0.0)
    assert out_of_reach_step(False, 10.0, command(500.0, 0.1), off, 0.04) == (False, 0.0)
