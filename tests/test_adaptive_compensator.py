"""Tests of the adaptive dynamic compensator, mmvs_drake.control.adaptive_compensator.

Closed-form checks of eqs. (16)-(18), (22), (24), the modes, and closed-loop
runs with the reduced robot whose χ is known exactly.
"""

from dataclasses import dataclass

import numpy as np
import pytest
from paper_robot import PIONEER, adaptive_params
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import Adder, VectorLogSink
from scipy.linalg import expm

from mmvs_drake.control.adaptive_compensator import (
    AdaptiveCompensator,
    AdaptiveParams,
    compensator_step,
    control_regressor,
    dead_zone,
    full_chi,
    inertia_matrix,
    joint_chi_box,
    lyapunov,
    num_channels,
    num_parameters,
    parameter_channels,
    project_chi,
    ramp_to_zero,
    reference_filter_derivative,
    reference_filter_step,
    sigma_term,
    update_rate,
)
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.martins import (
    CHI_P3DX_WITHOUT_LASER,
    martins_coriolis_matrix,
    martins_mass_matrix,
    martins_regressor,
)
from mmvs_drake.robot.plant_params import ReducedPlantParams
from mmvs_drake.robot.reduced_plant import SymbolicReducedRobot
from mmvs_drake.scenarios.scenario import load_scenario

CHI = CHI_P3DX_WITHOUT_LASER  # the heaviest published Pioneer set
#: "An error of 25 % in model parameters", alternating in sign.
ERROR_25 = 1.0 + 0.25 * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
TAU = np.array([0.05, 0.1, 0.2])
#: Velocity limits far from the closed-loop runs that test the law itself (m/s, rad/s).
FAR_LIMITS = np.full(5, 100.0)
LIMITS = robot_limits(PIONEER).velocity  # [0.7 m/s, 2.44 rad/s, 1, 1, 1 rad/s]
#: χ̂'s box of the ``platform`` adaptation: the robot's (its layer's).
PLATFORM_BOX = (list(adaptive_params().chi_min), list(adaptive_params().chi_max))
#: χ̂'s box of the ``full`` adaptation: the platform's, then the joints' (joint_chi_box).
FULL_BOX = tuple(
    platform + joints
    for platform, joints in zip(PLATFORM_BOX, joint_chi_box(PIONEER.num_arm_joints), strict=True)
)


# --------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------


def test_platform_regressor_by_hand():
    sigma = np.array([0.3, -0.2, 9.0, 9.0, 9.0])  # arm entries must be ignored
    v = np.array([0.5, 0.4, 7.0, 7.0, 7.0])
    v_c = np.array([0.6, 0.1, 8.0, 8.0, 8.0])
    phi = control_regressor(sigma, v, v_c, "platform", PIONEER)
    expected = np.array(
        [
            [0.3, 0.0, -0.4 * 0.1, 0.6, 0.0, 0.0],
            [0.0, -0.2, 0.0, 0.0, 0.4 * 0.6, 0.1],
        ]
    )
    np.testing.assert_array_equal(phi, expected)
    # Φ χ = M σ + C(v) v_c, eq. (16) with the Martins matrices.
    np.testing.assert_allclose(
        phi @ CHI,
        martins_mass_matrix(CHI) @ sigma[:2] + martins_coriolis_matrix(CHI, v[:2]) @ v_c[:2],
        rtol=1e-14,
    )
    # With v_c = v it is the identification regressor.
    np.testing.assert_array_equal(
        control_regressor(sigma, v, v, "platform", PIONEER), martins_regressor(sigma[:2], v[:2])
    )


def test_full_regressor_by_hand():
    sigma = np.array([0.3, -0.2, 0.5, -0.7, 1.1])
    v = np.array([0.5, 0.4, 0.1, 0.2, 0.3])
    v_c = np.array([0.6, 0.1, -0.4, 0.9, 0.25])
    phi = control_regressor(sigma, v, v_c, "full", PIONEER)
    assert phi.shape == (5, 12)
    np.testing.assert_array_equal(
        phi[:2, :6], control_regressor(sigma, v, v_c, "platform", PIONEER)
    )
    np.testing.assert_array_equal(phi[:2, 6:], 0.0)
    np.testing.assert_array_equal(phi[2:, :6], 0.0)
    expected_arm = np.zeros((3, 6))
    expected_arm[0, 0:2] = [0.5, -0.4]
    expected_arm[1, 2:4] = [-0.7, 0.9]
    expected_arm[2, 4:6] = [1.1, 0.25]
    np.testing.assert_array_equal(phi[2:, 6:], expected_arm)
    # For first-order joint servos (a_i = τ_i, b_i = 1): θ̇_ref,i = τ_i σ_i + θ̇_c,i.
    chi_full = full_chi(CHI, TAU)
    np.testing.assert_array_equal(chi_full[6:], [0.05, 1.0, 0.1, 1.0, 0.2, 1.0])
    np.testing.assert_allclose((phi @ chi_full)[2:], TAU * sigma[2:] + v_c[2:], rtol=1e-15)
    np.testing.assert_array_equal(
        inertia_matrix(chi_full, "full", PIONEER), np.diag([CHI[0], CHI[1], 0.05, 0.1, 0.2])
    )
    np.testing.assert_array_equal(inertia_matrix(CHI, "platform", PIONEER), np.diag(CHI[:2]))
    assert (num_channels("platform", PIONEER), num_parameters("platform", PIONEER)) == (2, 6)
    assert (num_channels("full", PIONEER), num_parameters("full", PIONEER)) == (5, 12)


def test_sigma_term_by_hand():
    sigma = sigma_term([0.1, -0.2], [0.05, -0.3], [4.0, 4.0], [1.0, 2.0])
    np.testing.assert_allclose(
        sigma, [0.1 + 1.0 * np.tanh(0.2), -0.2 + 2.0 * np.tanh(-0.6)], rtol=1e-15
    )
    # Saturation at L_v for large errors, K_v ṽ for small ones.
    big = sigma_term([0.0, 0.0], [100.0, -100.0], [4.0, 4.0], [1.0, 2.0])
    np.testing.assert_allclose(big, [1.0, -2.0], rtol=1e-12)
    small = sigma_term([0.0, 0.0], [1e-6, -2e-6], [4.0, 3.0], [1.0, 2.0])
    np.testing.assert_allclose(small, [4e-6, -6e-6], rtol=1e-10)


def test_update_rate_by_hand():
    phi = np.array([[0.3, 0.0, -0.04, 0.6, 0.0, 0.0], [0.0, -0.2, 0.0, 0.0, 0.24, 0.1]])
    H = [33.4, 16.7]
    v_tilde = np.array([0.02, -0.05])
    gamma_inv = [1.0, 2.0, 0.5, 1.0, 3.0, 1.5]
    Gamma = [1e-3, 0.0, 1e-2, 1e-3, 0.0, 1e-4]
    chi_hat = np.array([0.6, 0.2, -0.01, 1.0, -0.08, 1.1])
    h_v = [33.4 * 0.02, 16.7 * -0.05]  # H ṽ
    expected = [
        gamma_inv[j] * (phi[0, j] * h_v[0] + phi[1, j] * h_v[1] - Gamma[j] * chi_hat[j])
        for j in range(6)
    ]
    np.testing.assert_allclose(
        update_rate(phi, H, v_tilde, gamma_inv, Gamma, chi_hat), expected, rtol=1e-14
    )
    np.testing.assert_allclose(expected[0], 1.0 * (0.3 * 0.668 - 6e-4), rtol=1e-14)


def test_lyapunov_by_hand():
    v_tilde = np.array([0.1, -0.2])
    chi_tilde = np.array([0.1, 0.0, -0.2, 0.0, 0.0, 0.3])
    H = [33.4, 16.7]
    M_bar = np.diag([0.5, 0.2])
    gamma = np.array([1.0, 1.0, 2.0, 1.0, 1.0, 0.5])
    expected = 0.5 * (33.4 * 0.5 * 0.01 + 16.7 * 0.2 * 0.04) + 0.5 * (0.01 + 2 * 0.04 + 0.5 * 0.09)
    assert lyapunov(v_tilde, chi_tilde, H, M_bar, gamma) == pytest.approx(expected, rel=1e-14)
    assert lyapunov(v_tilde, chi_tilde, H, [0.5, 0.2], gamma) == pytest.approx(expected)


def _params(**kwargs) -> AdaptiveParams:
    """Parameters of the tests: these gains, the rest (χ̂'s box, the hold's deceleration)
    the paper robot's (its layer's, ``paper_robot.adaptive_params``)."""
    base = dict(
        chi_hat0=list(CHI * ERROR_25),
        gamma_inv=[1.0, 2.0, 0.5, 1.0, 3.0, 1.5],
        Gamma=[1e-3] * 6,
        H=[33.4, 16.7],
        K_v=[4.0, 4.0],
        L_v=[1.0, 2.0],
        rate_hz=50.0,
    )
    base.update(kwargs)
    return adaptive_params(**base)


def _checked(**kwargs) -> AdaptiveParams:
    """AdaptiveParams of ``kwargs`` validated for the paper's robot (whose sizes the
    bad-input tests use): checked at construction, then the robot-sized fields left out
    set to the robot's (its layer's; for ``full``, χ̂'s box :data:`FULL_BOX`), as a
    scenario's layers set them, and validated with the robot."""
    params = AdaptiveParams(**kwargs)
    robot_layer = adaptive_params()
    box = dict(zip(("chi_min", "chi_max"), FULL_BOX, strict=True))
    for name in AdaptiveParams.ROBOT_SIZED:
        if not len(getattr(params, name)):
            full_box = params.adaptation == "full" and name in box
            setattr(params, name, box[name] if full_box else getattr(robot_layer, name))
    params.validate("adaptive", PIONEER)
    return params


def test_zoh_step_by_hand():
    p = _params()
    T = 0.02
    chi_hat = np.asarray(p.chi_hat0)
    v_c = np.array([0.3, 0.2, 0.1, -0.1, 0.05])
    v_c_prev = np.array([0.29, 0.21, 0.0, 0.0, 0.0])
    v = np.array([0.25, 0.3, 0.2, 0.2, 0.2])
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev, robot=PIONEER)
    D = (v_c - v_c_prev) / T
    v_tilde = v_c - v
    sigma = D[:2] + np.array(p.L_v) * np.tanh(np.array(p.K_v) * v_tilde[:2] / np.array(p.L_v))
    w = v[1]
    uc, wc = v_c[:2]
    phi = np.array(
        [[sigma[0], 0, -w * wc, uc, 0, 0], [0, sigma[1], 0, 0, w * uc, wc]], dtype=float
    )
    chi_next = chi_hat + T * np.array(p.gamma_inv) * (
        phi.T @ (np.array(p.H) * v_tilde[:2]) - np.array(p.Gamma) * chi_hat
    )
    np.testing.assert_allclose(step.v_c_dot, D, rtol=1e-14)
    np.testing.assert_allclose(step.v_tilde, v_tilde, rtol=1e-15)
    np.testing.assert_allclose(step.sigma, [*sigma, 0, 0, 0], rtol=1e-14)
    np.testing.assert_allclose(step.chi_hat, chi_next, rtol=1e-14)
    # v_ref uses the updated estimate; the arm channels get v_c unchanged.
    np.testing.assert_allclose(step.v_ref[:2], phi @ chi_next, rtol=1e-14)
    np.testing.assert_array_equal(step.v_ref[2:], v_c[2:])
    # First sample: v̇_c = 0.
    first = compensator_step(p, chi_hat, v_c, v, None, robot=PIONEER)
    np.testing.assert_array_equal(first.v_c_dot, 0.0)
    np.testing.assert_allclose(first.sigma[:2], sigma - D[:2], rtol=1e-14)  # feedback part only


def test_midpoint_step_by_hand():
    p = _params(discretization="midpoint", Gamma=[0.0] * 6)
    T = 0.02
    chi_hat = np.asarray(p.chi_hat0)
    v_c = np.array([0.3, 0.2, 0.1, -0.1, 0.05])
    v_c_prev = np.array([0.29, 0.21, 0.0, 0.0, 0.0])
    D_prev = np.array([0.4, -0.6, 0.0, 0.0, 0.0])
    v = np.array([0.25, 0.3, 0.2, 0.2, 0.2])
    K, L = np.array(p.K_v), np.array(p.L_v)
    D = (v_c - v_c_prev)[:2] / T
    a = 2 * D - D_prev[:2]
    sigma_k = a + L * np.tanh(K * (v_c - v)[:2] / L)
    v_s = v[:2] + 0.5 * T * sigma_k
    v_c_s = v_c[:2] + 0.5 * T * D
    sigma = a + L * np.tanh(K * (v_c_s - v_s) / L)
    phi = np.array(
        [
            [sigma[0], 0, -v_s[1] * v_c_s[1], v_c_s[0], 0, 0],
            [0, sigma[1], 0, 0, v_s[1] * v_c_s[0], v_c_s[1]],
        ]
    )
    chi_next = chi_hat + T * np.array(p.gamma_inv) * (phi.T @ (np.array(p.H) * (v_c_s - v_s)))
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev, D_prev, robot=PIONEER)
    np.testing.assert_allclose(step.sigma[:2], sigma, rtol=1e-14)
    np.testing.assert_allclose(step.chi_hat, chi_next, rtol=1e-14)
    np.testing.assert_allclose(step.v_ref[:2], phi @ chi_next, rtol=1e-14)
    np.testing.assert_array_equal(step.v_ref[2:], v_c[2:])
    np.testing.assert_allclose(step.v_tilde, v_c - v, rtol=1e-15)  # measured, at t_k


def test_modes_none_and_fixed_step():
    v_c = np.array([0.3, 0.2, 0.1, -0.1, 0.05])
    v = np.array([0.25, 0.3, 0.2, 0.2, 0.2])
    chi0 = CHI * ERROR_25
    none = compensator_step(_params(mode="none"), chi0, v_c, v, v_c * 0.9, robot=PIONEER)
    np.testing.assert_array_equal(none.v_ref, v_c)
    np.testing.assert_array_equal(none.chi_hat, chi0)
    fixed = compensator_step(_params(mode="fixed"), chi0, v_c, v, v_c * 0.9, robot=PIONEER)
    np.testing.assert_array_equal(fixed.chi_hat, chi0)
    phi = control_regressor(fixed.sigma, v, v_c, "platform", PIONEER)
    np.testing.assert_allclose(fixed.v_ref[:2], phi @ chi0, rtol=1e-14)


# --------------------------------------------------------------------------
# The LeafSystem
# --------------------------------------------------------------------------


def test_ports_state_and_rate():
    block = AdaptiveCompensator(_params(rate_hz=40.0), robot=PIONEER)
    assert block.GetInputPort("v_c").size() == 5
    assert block.GetInputPort("v").size() == 5
    assert block.GetOutputPort("v_ref").size() == 5
    assert block.GetOutputPort("chi_hat").size() == 6
    assert block.GetOutputPort("v_tilde").size() == 5
    assert block.GetOutputPort("sigma").size() == 5
    assert block.GetInputPort("hold").size() == 1
    assert block.GetOutputPort("saturated").size() == 5
    np.testing.assert_array_equal(
        block.velocity_limits, robot_limits(PIONEER).velocity
    )  # the default
    assert not block.HasAnyDirectFeedthrough()
    attribute = block.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attribute.period_sec() == pytest.approx(1 / 40.0)
    assert attribute.offset_sec() == 0.0
    full = AdaptiveCompensator(
        adaptive_params(
            adaptation="full",
            chi_hat0=list(full_chi(CHI, TAU)),
            chi_min=FULL_BOX[0],
            chi_max=FULL_BOX[1],
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            H=[33.4, 16.7, 5.0, 5.0, 5.0],
            K_v=[4.0] * 5,
            L_v=[1.0, 2.0, 2.0, 2.0, 2.0],
        ),
        robot=PIONEER,
    )
    assert full.GetOutputPort("chi_hat").size() == 12
    assert full.num_parameters == 12


def test_block_update_equals_the_step_function():
    p = _params(discretization="midpoint")
    block = AdaptiveCompensator(p, robot=PIONEER)
    context = block.CreateDefaultContext()
    np.testing.assert_array_equal(block.GetOutputPort("chi_hat").Eval(context), p.chi_hat0)
    np.testing.assert_array_equal(block.GetOutputPort("v_ref").Eval(context), 0.0)
    rng = np.random.default_rng(7)
    chi_hat = np.asarray(p.chi_hat0)
    v_c_prev = v_c_dot_prev = None
    for _ in range(4):
        v_c, v = rng.uniform(-0.5, 0.5, 5), rng.uniform(-0.5, 0.5, 5)
        block.GetInputPort("v_c").FixValue(context, v_c)
        block.GetInputPort("v").FixValue(context, v)
        expected = compensator_step(
            p, chi_hat, v_c, v, v_c_prev, v_c_dot_prev, velocity_limits=LIMITS, robot=PIONEER
        )
        updated = block.EvalUniquePeriodicDiscreteUpdate(context)
        context.SetDiscreteState(updated)
        np.testing.assert_array_equal(
            block.GetOutputPort("chi_hat").Eval(context), expected.chi_hat
        )
        np.testing.assert_array_equal(block.GetOutputPort("v_ref").Eval(context), expected.v_ref)
        np.testing.assert_array_equal(block.GetOutputPort("sigma").Eval(context), expected.sigma)
        np.testing.assert_array_equal(
            block.GetOutputPort("v_tilde").Eval(context), expected.v_tilde
        )
        np.testing.assert_array_equal(
            block.GetOutputPort("saturated").Eval(context), expected.saturated
        )
        chi_hat = expected.chi_hat
        v_c_dot_prev = expected.v_c_dot if v_c_prev is not None else None
        v_c_prev = v_c
    block.set_chi_hat(context, CHI)
    np.testing.assert_array_equal(block.GetOutputPort("chi_hat").Eval(context), CHI)
    with pytest.raises(ValueError, match="chi_hat must have 6 entries"):
        block.set_chi_hat(context, CHI[:5])
    # A non-finite v (a failed odometry) holds the sample: v_ref ramps to 0, χ̂ freezes.
    block.GetInputPort("v").FixValue(context, [np.nan, 0, 0, 0, 0])
    block.GetInputPort("v_c").FixValue(context, [0.2, 0.1, 0.0, 0.0, 0.0])
    context.SetDiscreteState(block._v_ref, [0.3, -0.002, 0.0, 0.0, 0.0])
    held = block.EvalUniquePeriodicDiscreteUpdate(context)
    np.testing.assert_array_equal(held.get_value(block._chi_hat), CHI)
    step = np.asarray(p.hold_deceleration) / p.rate_hz
    np.testing.assert_allclose(
        held.get_value(block._v_ref), [0.3 - step[0], 0.0, 0.0, 0.0, 0.0], atol=1e-15
    )


@pytest.mark.parametrize("mode", ["adaptive", "fixed"])
@pytest.mark.parametrize("acceleration", [None, robot_limits(PIONEER).acceleration])
@pytest.mark.parametrize("order, width", [(1, []), (2, [0.02, 0.05])])
def test_fast_path_equals_the_general_path(mode, acceleration, order, width):
    """The block's fast path (filtered_platform_step) and its general path (fast=False)
    hold the same state after every sample of a random run: steps and ramps of v_c up
    to beyond the limits (saturation, frozen channels), a narrow χ̂ box that the update
    leaves, holds and restarts; with the first- and the second-order reference filter (the
    latter with a dead zone)."""
    rng = np.random.default_rng(31 if acceleration is None else 32)
    p = _params(
        mode=mode, rate_hz=100.0, reference_filter_s=0.1, K_v=[10.0, 8.0],
        gamma_inv=[2.0, 2.0, 20.0, 20.0, 20.0, 20.0],
        chi_min=list(CHI * ERROR_25 - 0.02), chi_max=list(CHI * ERROR_25 + 0.02),
        reference_filter_order=order, dead_zone_width=width,
    )  # fmt: skip
    blocks = [
        AdaptiveCompensator(p, LIMITS, acceleration, fast=f, robot=PIONEER) for f in (True, False)
    ]
    assert blocks[0]._fast is not None and blocks[1]._fast is None
    contexts = [b.CreateDefaultContext() for b in blocks]
    saturated = held = 0
    v_c = np.zeros(5)
    for k in range(600):
        if k % 40 == 0:  # a new command level, at times beyond the limits
            v_c = rng.uniform(-1.0, 1.0, 5) * LIMITS * rng.choice([0.5, 1.5])
        v = v_c * rng.uniform(0.5, 1.1, 5) + rng.normal(0.0, 0.02, 5)
        hold = [1.0] if 300 <= k % 400 < 330 else [0.0]
        for block, context in zip(blocks, contexts, strict=True):
            for name, value in (("v_c", v_c), ("v", v), ("hold", hold)):
                block.GetInputPort(name).FixValue(context, value)
            context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
        fast, general = (c.get_discrete_state() for c in contexts)
        for i in range(general.num_groups()):
            np.testing.assert_allclose(
                fast.get_vector(i).get_value(), general.get_vector(i).get_value(),
                rtol=1e-12, atol=1e-15, err_msg=f"group {i} at sample {k}",
            )  # fmt: skip
        saturated += bool(blocks[1].GetOutputPort("saturated").Eval(contexts[1]).any())
        held += hold[0] > 0.5
    assert saturated > 50 and held == 30


def test_fast_path_covers_the_filtered_platform_law_only():
    covered = AdaptiveCompensator(_params(reference_filter_s=0.1), LIMITS, robot=PIONEER)
    assert covered._fast is not None
    for kwargs in (
        dict(reference_filter_s=0.0),
        dict(reference_filter_s=0.1, discretization="midpoint"),
        dict(reference_filter_s=0.1, mode="none"),
    ):
        assert AdaptiveCompensator(_params(**kwargs), LIMITS, robot=PIONEER)._fast is None, kwargs


@pytest.mark.parametrize("order", [1, 2])
def test_the_reference_filter_step_is_exact(order):
    """reference_filter_step over T with v_c held equals the matrix exponential of
    v_c/(τ s + 1) (order 1) or v_c/(τ s + 1)² (order 2, state [v_f, v̇_f])."""
    tau, T = 0.05, 0.01
    v_f, a_f, v_c = np.array([0.1, -0.3]), np.array([0.4, 0.2]), np.array([0.25, 0.1])
    got_v, got_a = reference_filter_step(v_f, a_f, v_c, 1 / T, tau, order)
    for i in range(2):
        if order == 1:
            A = np.array([[-1 / tau, 1 / tau], [0.0, 0.0]])  # [v_f, v_c]
            x = expm(A * T) @ [v_f[i], v_c[i]]
            assert got_v[i] == pytest.approx(x[0], rel=1e-12)
            assert got_a[i] == a_f[i]  # not a state of order 1
        else:
            A = np.array([[0.0, 1.0, 0.0], [-1 / tau**2, -2 / tau, 1 / tau**2], [0, 0, 0]])
            x = expm(A * T) @ [v_f[i], a_f[i], v_c[i]]
            np.testing.assert_allclose([got_v[i], got_a[i]], x[:2], rtol=1e-11)


def test_the_second_order_filter_derivative_does_not_carry_the_commands_steps():
    """At a step Δ of v_c: order 1's v̇_f jumps by Δ/τ at once; order 2's is a state,
    continuous at the step, and its largest value is Δ/(e τ) (the critically damped
    response's peak, at t = τ)."""
    tau, T, delta = 0.05, 0.001, 0.1
    v0 = np.zeros(1)
    assert reference_filter_derivative(v0, v0, v0 + delta, tau, 1)[0] == pytest.approx(delta / tau)
    assert reference_filter_derivative(v0, v0, v0 + delta, tau, 2)[0] == 0.0
    v_f, a_f, peak = v0, v0, 0.0
    for _ in range(int(0.3 / T)):
        v_f, a_f = reference_filter_step(v_f, a_f, v0 + delta, 1 / T, tau, 2)
        peak = max(peak, float(a_f[0]))
    assert peak == pytest.approx(delta / (np.e * tau), rel=1e-3)
    assert v_f[0] == pytest.approx(delta * (1 - 7 * np.exp(-6)), rel=1e-6)  # at t = 6τ


def test_the_dead_zone_by_hand_and_in_the_update():
    """dead_zone(ṽ, δ) = ṽ − clip(ṽ, −δ, δ); the update (24) learns from it: an error
    inside the zone leaves χ̂ (Γ = 0) as it is, one outside it steps by the excess."""
    np.testing.assert_allclose(
        dead_zone([0.005, -0.02, 0.03], [0.01, 0.01, 0.0]), [0.0, -0.01, 0.03]
    )
    p = _params(rate_hz=50.0, Gamma=[0.0] * 6, dead_zone_width=[0.01, 0.02])
    free = _params(rate_hz=50.0, Gamma=[0.0] * 6)
    chi_hat = np.asarray(p.chi_hat0)
    v_c, v_c_prev = np.array([0.3, 0.2, 0.0, 0.0, 0.0]), np.array([0.29, 0.21, 0, 0, 0])
    inside = compensator_step(p, chi_hat, v_c, v_c - [0.008, -0.015, 0, 0, 0], v_c_prev,
                              robot=PIONEER)  # fmt: skip
    np.testing.assert_array_equal(inside.chi_hat, chi_hat)
    v = v_c - np.array([0.03, -0.05, 0.0, 0.0, 0.0])
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev, robot=PIONEER)
    phi = control_regressor(step.sigma, v, v_c, "platform", PIONEER)
    excess = np.array([0.02, -0.03])
    expected = chi_hat + 0.02 * np.asarray(p.gamma_inv) * (phi.T @ (np.asarray(p.H) * excess))
    np.testing.assert_allclose(step.chi_hat, expected, rtol=1e-13)
    # σ and v_ref keep the whole ṽ: only the update sees the zone.
    unzoned = compensator_step(free, chi_hat, v_c, v, v_c_prev, robot=PIONEER)
    np.testing.assert_array_equal(step.sigma, unzoned.sigma)
    with pytest.raises(ValueError, match="dead_zone_width"):
        AdaptiveParams(dead_zone_width=[-0.01, 0.0])
    with pytest.raises(ValueError, match="adaptive.dead_zone_width must have 2"):
        _params(dead_zone_width=[0.01]).validate("adaptive", PIONEER)
    with pytest.raises(ValueError, match="reference_filter_order"):
        AdaptiveParams(reference_filter_order=3)


# --------------------------------------------------------------------------
# Closed loop with the reduced robot (χ known exactly)
# --------------------------------------------------------------------------


def _reference(t: float, scale: float = 1.0) -> np.ndarray:
    """Persistently exciting v_c: sums of cosines in u, ω (v̇_c(0) = 0) and the joints.

    Full scale: |u| ≤ 0.6 m/s, |ω| ≤ 1.9 rad/s (a Pioneer 3AT does 0.7 m/s, 2.4 rad/s).
    """
    u = 0.4 * np.cos(0.8 * t) + 0.2 * np.cos(2.1 * t)
    w = 1.2 * np.cos(0.6 * t) + 0.7 * np.cos(1.7 * t)
    arm = [0.2 * np.cos(1.1 * t), 0.15 * np.cos(1.7 * t), 0.1 * np.cos(2.9 * t)]
    return scale * np.array([u, w, *arm])


class _Reference(LeafSystem):
    def __init__(self, scale: float):
        super().__init__()
        self._scale = scale
        self.DeclareVectorOutputPort("v_c", 5, self._calc)

    def _calc(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(_reference(context.get_time(), self._scale))


@dataclass
class _Run:
    t: np.ndarray  # sample times t_k (N)
    v: np.ndarray  # plant velocity at t_k (5×N)
    v_c: np.ndarray  # reference at t_k (5×N)
    chi_hat: np.ndarray  # χ̂_k used at t_k, before its update (l×N)
    v_tilde: np.ndarray  # ṽ_k (5×N)
    sigma: np.ndarray  # σ_k (5×N)
    v_ref: np.ndarray  # v_ref held from t_k (5×N)


def _closed_loop(
    params: AdaptiveParams, duration: float, scale: float = 1.0, limits=FAR_LIMITS
) -> _Run:
    builder = DiagramBuilder()
    robot = builder.AddSystem(
        SymbolicReducedRobot(
            ReducedPlantParams(chi=list(CHI), joint_time_constants_s=list(TAU)), PIONEER
        )
    )
    block = builder.AddSystem(AdaptiveCompensator(params, velocity_limits=limits, robot=PIONEER))
    source = builder.AddSystem(_Reference(scale))
    builder.Connect(source.get_output_port(), block.GetInputPort("v_c"))
    builder.Connect(robot.GetOutputPort("v"), block.GetInputPort("v"))
    builder.Connect(block.GetOutputPort("v_ref"), robot.GetInputPort("v_ref"))
    period = 1.0 / params.rate_hz
    logs = {}
    for name, port in [
        ("v", robot.GetOutputPort("v")),
        ("chi_hat", block.GetOutputPort("chi_hat")),
        ("v_tilde", block.GetOutputPort("v_tilde")),
        ("sigma", block.GetOutputPort("sigma")),
        ("v_ref", block.GetOutputPort("v_ref")),
    ]:
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), period))
        builder.Connect(port, logs[name].get_input_port())
    diagram = builder.Build()
    simulator = Simulator(diagram)
    robot.set_state(simulator.get_mutable_context(), np.zeros(6), _reference(0.0, scale))

    def monitor(root_context):  # a diverging loop fails at once instead of crawling
        v = robot.GetOutputPort("v").Eval(robot.GetMyContextFromRoot(root_context))
        if not np.all(np.abs(v) < 50.0):
            return EventStatus.Failed(None, f"closed loop diverged: v = {v}")
        return EventStatus.Succeeded()

    simulator.set_monitor(monitor)
    simulator.AdvanceTo(duration)
    data = {k: log.FindLog(simulator.get_context()) for k, log in logs.items()}
    t = data["v"].sample_times()
    # The logs publish before the discrete update at the same time: a block's
    # output logged at t_{k+1} is its value computed at t_k.
    run = _Run(
        t=t[:-1],
        v=data["v"].data()[:, :-1],
        v_c=np.column_stack([_reference(tk, scale) for tk in t[:-1]]),
        chi_hat=data["chi_hat"].data()[:, :-1],
        v_tilde=data["v_tilde"].data()[:, 1:],
        sigma=data["sigma"].data()[:, 1:],
        v_ref=data["v_ref"].data()[:, 1:],
    )
    # Check that alignment: ṽ_k = v_c(t_k) − v(t_k), χ̂_0 = χ̂(0).
    np.testing.assert_allclose(run.v_tilde, run.v_c - run.v, atol=1e-12)
    np.testing.assert_array_equal(run.chi_hat[:, 0], params.chi_hat0)
    return run


def _rel_error(chi_hat: np.ndarray, chi: np.ndarray) -> np.ndarray:
    return np.abs(chi_hat - chi[:, None]) / np.abs(chi)[:, None]


def test_adaptation_converges_and_lyapunov_never_increases():
    """Γ = 0: χ̂ → χ (all 6 within 5 %), and V of eq. (22) is non-increasing.

    ``midpoint`` at 200 Hz keeps the sampled loop's parameter bias far below
    5 % (``zoh`` leaves an O(T) bias, see the module docstring). The
    tolerance on V: per sample, V may rise by at most (T ω̄ₙ)² V_k, the
    one-sample lag of the ṽ/χ̃ exchange, ω̄ₙ² = max_k λ_max(γ^{-1/2} Φ_kᵀ H
    M̄⁻¹ Φ_k γ^{-1/2}); it vanishes as T². Measured: the largest rise is
    ≈ 0.18 of that bound.
    """
    gamma_inv = np.array([1.0, 1.0, 1.0, 1.0, 3.0, 1.0])
    params = _params(
        gamma_inv=list(gamma_inv), Gamma=[0.0] * 6, rate_hz=200.0, discretization="midpoint"
    )
    # At 65 % of the full-scale reference the compensated v_ref (up to 0.48 m/s, 1.34 rad/s)
    # stays inside the robot's servo envelope, so the plant is the Martins model the law
    # assumes (at full scale v_ref reaches 1.06 m/s, beyond the 0.735 m/s no-load speed).
    run = _closed_loop(params, duration=90.0, scale=0.65)
    err = _rel_error(run.chi_hat, CHI)
    last_10_s = run.t >= run.t[-1] - 10.0
    assert np.all(err[:, last_10_s] < 0.05), err[:, -1]
    assert np.max(err[:, -1]) < 0.05

    H = np.array(params.H)
    M_bar = inertia_matrix(CHI, "platform", PIONEER)
    V = np.array(
        [
            lyapunov(run.v_tilde[:2, k], run.chi_hat[:, k] - CHI, H, M_bar, 1.0 / gamma_inv)
            for k in range(run.t.size)
        ]
    )
    g_half = np.sqrt(gamma_inv)
    w_n2 = max(
        np.linalg.eigvalsh(
            (g_half[:, None] * phi.T) @ np.diag(H / np.diag(M_bar)) @ (phi * g_half[None, :])
        ).max()
        for phi in (
            control_regressor(run.sigma[:, k], run.v[:, k], run.v_c[:, k], "platform", PIONEER)
            for k in range(run.t.size)
        )
    )
    T = 1.0 / params.rate_hz
    tolerance = T**2 * w_n2  # ≈ 0.02 at 200 Hz
    assert tolerance < 0.05
    dV = np.diff(V)
    assert np.all(dV <= tolerance * V[:-1]), np.max(dV / (tolerance * V[:-1]))
    # All rises together (mostly in the first second, while χ̃ is large): measured 1.5 % of V(0).
    assert np.sum(np.maximum(dV, 0.0)) < 0.05 * V[0]
    assert V[-1] < 1e-4 * V[0]


def _sym_hc_min_eig(H: np.ndarray, omegas: np.ndarray) -> float:
    """min over ω of λ_min(sym(H C̄(ω))), the plant's own damping in V̇."""
    return min(
        np.linalg.eigvalsh(
            0.5 * (H[:, None] * martins_coriolis_matrix(CHI, [0.0, w]))
            + 0.5 * (H[:, None] * martins_coriolis_matrix(CHI, [0.0, w])).T
        ).min()
        for w in omegas
    )


def test_sigma_modification_keeps_the_estimate_bounded():
    """Γ > 0 from a 25 % error: V ≤ max(V(0), ρ/λ) (eq. 33), hence a bound on χ̃.

    ρ = ½ χᵀΓχ and λ = min(2 α₁/λ_max(H M̄), minᵢ Γᵢ γᵢ⁻¹) from V̇ ≤ −λV + ρ
    (module docstring), α₁ = min over the run of λ_min(sym(H C̄(ω))).
    """
    gamma_inv = np.ones(6)
    Gamma = np.full(6, 0.02)
    params = _params(gamma_inv=list(gamma_inv), Gamma=list(Gamma), rate_hz=30.0)
    run = _closed_loop(params, duration=120.0, scale=0.5)
    H = np.array(params.H)
    M_bar = inertia_matrix(CHI, "platform", PIONEER)
    gamma = 1.0 / gamma_inv
    alpha_1 = _sym_hc_min_eig(H, run.v[1])
    assert alpha_1 > 0
    lam = min(2 * alpha_1 / np.max(H * np.diag(M_bar)), np.min(Gamma * gamma_inv))
    rho = 0.5 * CHI @ (Gamma * CHI)
    V = np.array(
        [
            lyapunov(run.v_tilde[:2, k], run.chi_hat[:, k] - CHI, H, M_bar, gamma)
            for k in range(run.t.size)
        ]
    )
    bound = max(V[0], rho / lam)
    assert np.all(V <= bound)
    chi_bound = np.sqrt(2 * bound / gamma)  # |χ̃_i| ≤ sqrt(2 V / γ_i)
    assert np.all(np.abs(run.chi_hat - CHI[:, None]) <= chi_bound[:, None])
    # Beyond the (loose) theoretical bound: the leakage does not undo the adaptation.
    initial = np.sqrt(np.sum(gamma * (run.chi_hat[:, 0] - CHI) ** 2))
    final = np.sqrt(np.sum(gamma * (run.chi_hat[:, -1] - CHI) ** 2))
    assert final < 0.5 * initial


def _rms_platform_error(run: _Run, t_from: float) -> float:
    keep = run.t >= t_from
    return float(np.sqrt(np.mean(run.v_tilde[:2, keep] ** 2)))


def test_adaptation_tracks_better_than_no_or_fixed_compensation():
    """Default gains at 30 Hz, 25 % initial error, same reference; RMS of ṽ (u, ω) after 20 s."""
    adaptive = _closed_loop(_params(rate_hz=30.0, gamma_inv=[1.0] * 6), 60.0, scale=0.5)
    none = _closed_loop(_params(rate_hz=30.0, mode="none"), 60.0, scale=0.5)
    fixed = _closed_loop(_params(rate_hz=30.0, mode="fixed"), 60.0, scale=0.5)
    rms = {
        name: _rms_platform_error(run, 20.0)
        for name, run in [("adaptive", adaptive), ("none", none), ("fixed", fixed)]
    }
    # Measured: 0.0015, 0.095 and 0.055 (m/s, rad/s mixed), ratios 0.016 and 0.028.
    assert rms["adaptive"] < 0.1 * rms["none"], rms
    assert rms["adaptive"] < 0.2 * rms["fixed"], rms
    # Mode "none" sends v_c itself, sampled and held; χ̂ stays χ̂(0).
    np.testing.assert_array_equal(none.v_ref, none.v_c)
    np.testing.assert_array_equal(none.chi_hat, none.chi_hat[:, :1] * np.ones_like(none.chi_hat))
    # Platform adaptation: the arm channels get v_c unchanged.
    np.testing.assert_array_equal(adaptive.v_ref[2:], adaptive.v_c[2:])


def test_fixed_mode_holds_the_initial_estimate():
    params = _params(mode="fixed", rate_hz=30.0)
    run = _closed_loop(params, 5.0, scale=0.5)
    np.testing.assert_array_equal(
        run.chi_hat, np.tile(np.asarray(params.chi_hat0)[:, None], run.t.size)
    )
    phi_chi = np.column_stack(
        [
            control_regressor(run.sigma[:, k], run.v[:, k], run.v_c[:, k], "platform", PIONEER)
            @ np.asarray(params.chi_hat0)
            for k in range(run.t.size)
        ]
    )
    np.testing.assert_allclose(run.v_ref[:2], phi_chi, rtol=1e-12, atol=1e-14)


def test_midpoint_removes_most_of_the_sampling_bias():
    """At 30 Hz, Γ = 0: ``midpoint`` converges much closer to χ than ``zoh``."""
    common = dict(gamma_inv=[1.0, 1.0, 1.0, 1.0, 3.0, 1.0], Gamma=[0.0] * 6, rate_hz=30.0)
    zoh = _closed_loop(_params(**common), 90.0, scale=0.75)
    mid = _closed_loop(_params(discretization="midpoint", **common), 90.0, scale=0.75)
    err_zoh = np.max(_rel_error(zoh.chi_hat[:, -1:], CHI))
    err_mid = np.max(_rel_error(mid.chi_hat[:, -1:], CHI))
    assert err_mid < 0.05
    assert err_mid < 0.2 * err_zoh, (err_mid, err_zoh)


def test_full_adaptation_identifies_the_joint_servos():
    chi_true = full_chi(CHI, TAU)
    params = adaptive_params(
        adaptation="full",
        chi_hat0=list(chi_true * np.concatenate([ERROR_25, ERROR_25])),
        chi_min=FULL_BOX[0],
        chi_max=FULL_BOX[1],
        gamma_inv=[1.0, 1.0, 1.0, 1.0, 3.0, 1.0] + [1.0] * 6,
        Gamma=[0.0] * 12,
        H=[33.4, 16.7, 20.0, 20.0, 20.0],
        K_v=[4.0] * 5,
        L_v=[1.0, 2.0, 2.0, 2.0, 2.0],
        rate_hz=100.0,
        discretization="midpoint",
    )
    run = _closed_loop(params, 60.0)
    err = _rel_error(run.chi_hat[:, -1:], chi_true)[:, 0]
    assert np.all(err < 0.05), err


# --------------------------------------------------------------------------
# Safety: saturation, hold, projection
# --------------------------------------------------------------------------


def test_ramp_to_zero_and_projection_by_hand():
    a = np.array([0.5, 1.5, 2.0, 2.0, 2.0])
    T = 0.01
    v_ref = np.array([0.6, -0.004, 0.0, -1.0, 0.015])
    np.testing.assert_allclose(
        ramp_to_zero(v_ref, a, T), [0.595, 0.0, 0.0, -0.98, 0.0], rtol=1e-14, atol=1e-17
    )
    lo, hi = PLATFORM_BOX
    chi = np.array([1.7, 0.01, -0.3, 1.0, 0.25, 0.4])
    np.testing.assert_array_equal(project_chi(chi, lo, hi), [1.0, 0.05, -0.2, 1.0, 0.2, 0.5])
    np.testing.assert_array_equal(parameter_channels("platform", PIONEER), [0, 1, 0, 0, 1, 1])
    np.testing.assert_array_equal(parameter_channels("full", PIONEER)[6:], [2, 2, 3, 3, 4, 4])


def test_saturation_clips_v_ref_in_every_mode():
    v_c = np.array([0.9, -3.0, 1.4, -0.2, -1.2])  # u, ω, θ̇1, θ̇3 beyond the limits
    v = np.zeros(5)
    clipped = np.clip(v_c, -LIMITS, LIMITS)
    none = compensator_step(
        _params(mode="none"), CHI, v_c, v, v_c, velocity_limits=LIMITS, robot=PIONEER
    )
    np.testing.assert_array_equal(none.v_ref, clipped)
    np.testing.assert_array_equal(none.saturated, [1, 1, 1, 0, 1])
    fixed = compensator_step(
        _params(mode="fixed"), CHI, v_c, v, v_c, velocity_limits=LIMITS, robot=PIONEER
    )
    phi = control_regressor(fixed.sigma, v, v_c, "platform", PIONEER)
    # v = 0: v_ref = M σ + diag(θ4, θ6) v_c with σ = L_v tanh(K_v v_c / L_v), beyond both limits.
    unclipped = [
        CHI[0] * np.tanh(4.0 * 0.9) + CHI[3] * 0.9,
        CHI[1] * 2.0 * np.tanh(-4.0 * 3.0 / 2.0) - CHI[5] * 3.0,
    ]
    np.testing.assert_allclose(phi @ CHI, unclipped, rtol=1e-14)
    np.testing.assert_array_equal(fixed.v_ref, [0.7, -2.44, 1.0, -0.2, -1.0])
    # The block clips the unfiltered arm channels of the filtered law as well.
    block = AdaptiveCompensator(
        _params(reference_filter_s=0.1), velocity_limits=LIMITS, robot=PIONEER
    )
    context = block.CreateDefaultContext()
    block.GetInputPort("v_c").FixValue(context, v_c)
    block.GetInputPort("v").FixValue(context, v)
    context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
    v_ref = block.GetOutputPort("v_ref").Eval(context)
    np.testing.assert_array_less(np.abs(v_ref), LIMITS + 1e-15)
    np.testing.assert_array_equal(v_ref[2:], [1.0, -0.2, -1.0])
    np.testing.assert_array_equal(block.GetOutputPort("saturated").Eval(context), [1, 1, 1, 0, 1])


def test_parameters_of_a_saturated_channel_do_not_adapt():
    """u beyond its limit: θ1, θ3, θ4 keep χ̂_k; θ2, θ5, θ6 take the Euler step (24)."""
    p = _params(rate_hz=50.0)
    chi_hat = np.asarray(p.chi_hat0)
    v_c = np.array([0.69, 0.5, 0.0, 0.0, 0.0])
    v_c_prev = np.array([0.6, 0.52, 0.0, 0.0, 0.0])
    v = np.array([0.5, 0.45, 0.0, 0.0, 0.0])
    free = compensator_step(p, chi_hat, v_c, v, v_c_prev, robot=PIONEER)
    assert free.v_ref[0] > LIMITS[0] and abs(free.v_ref[1]) < LIMITS[1]
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev, velocity_limits=LIMITS, robot=PIONEER)
    u_params, w_params = [0, 2, 3], [1, 4, 5]
    np.testing.assert_array_equal(step.chi_hat[u_params], chi_hat[u_params])
    np.testing.assert_array_equal(step.chi_hat[w_params], free.chi_hat[w_params])
    assert np.all(step.chi_hat[w_params] != chi_hat[w_params])
    np.testing.assert_array_equal(step.v_ref[0], LIMITS[0])
    np.testing.assert_allclose(step.v_ref[1], free.v_ref[1], rtol=1e-15)
    np.testing.assert_array_equal(step.saturated, [1, 0, 0, 0, 0])


def test_an_update_that_leaves_the_box_lands_on_its_boundary():
    gamma_inv = np.array([50.0, 0.01, 0.01, 50.0, 0.01, 0.01])
    p = _params(rate_hz=50.0, gamma_inv=list(gamma_inv), Gamma=[0.0] * 6)
    chi_hat = np.asarray(p.chi_hat0)
    v_c = np.array([0.3, 0.2, 0.0, 0.0, 0.0])
    v = np.array([-0.3, -0.2, 0.0, 0.0, 0.0])
    step = compensator_step(p, chi_hat, v_c, v, v_c, robot=PIONEER)
    phi = control_regressor(step.sigma, v, v_c, "platform", PIONEER)
    euler = chi_hat + 0.02 * gamma_inv * (phi.T @ (np.array(p.H) * (v_c - v)[:2]))
    lo, hi = np.array(p.chi_min), np.array(p.chi_max)
    inside = [1, 2, 4, 5]
    assert euler[0] > hi[0] and euler[3] > hi[3]
    assert np.all((lo[inside] < euler[inside]) & (euler[inside] < hi[inside]))
    assert step.chi_hat[0] == hi[0] and step.chi_hat[3] == hi[3]
    np.testing.assert_allclose(step.chi_hat[inside], euler[inside], rtol=1e-14)


def _held_block(tau: float = 0.1):
    """A block after 20 tracking samples at fixed inputs (v_ref ≠ 0), then held."""
    p = _params(rate_hz=100.0, reference_filter_s=tau)
    block = AdaptiveCompensator(p, velocity_limits=LIMITS, robot=PIONEER)
    context = block.CreateDefaultContext()
    v_c, v = np.array([0.4, -0.5, 0.3, -0.2, 0.1]), np.array([0.35, -0.4, 0.25, -0.1, 0.05])
    block.GetInputPort("v_c").FixValue(context, v_c)
    block.GetInputPort("v").FixValue(context, v)
    block.GetInputPort("hold").FixValue(context, [0.0])
    for _ in range(20):
        context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
    return p, block, context


def _sample(block, context, v_c=None, v=None, hold=None) -> dict:
    for name, value in (("v_c", v_c), ("v", v), ("hold", hold)):
        if value is not None:
            block.GetInputPort(name).FixValue(context, value)
    context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
    names = ("v_ref", "chi_hat", "sigma", "saturated")
    return {n: block.GetOutputPort(n).Eval(context).copy() for n in names}


def test_hold_ramps_v_ref_to_zero_and_freezes_the_estimate():
    p, block, context = _held_block()
    v_ref0 = block.GetOutputPort("v_ref").Eval(context).copy()
    chi0 = block.GetOutputPort("chi_hat").Eval(context).copy()
    assert np.all(np.abs(v_ref0) > 0.05)
    rng = np.random.default_rng(3)
    step = np.array(p.hold_deceleration) / p.rate_hz  # |Δv_ref| per sample
    for k in range(1, 201):  # 2 s, with v_c = 0 and any measured v
        out = _sample(block, context, v_c=np.zeros(5), v=rng.uniform(-0.5, 0.5, 5), hold=[1.0])
        expected = np.sign(v_ref0) * np.maximum(np.abs(v_ref0) - k * step, 0.0)
        np.testing.assert_allclose(out["v_ref"], expected, rtol=1e-12, atol=1e-15)
        np.testing.assert_array_equal(out["chi_hat"], chi0)
        np.testing.assert_array_equal(out["sigma"], 0.0)
    np.testing.assert_array_equal(out["v_ref"], 0.0)


def test_restart_after_a_hold_is_bumpless():
    """Restart: v_f = v (measured), so ṽ = 0, σ = (v_c − v)/τ_f, v_ref = Φ(σ, v, v) χ̂."""
    p, block, context = _held_block(tau=0.1)
    v = np.array([0.3, -0.35, 0.2, 0.0, 0.0])
    for _ in range(5):
        held = _sample(block, context, v=v, hold=[1.0])
    v_c = np.array([0.32, -0.33, 0.1, 0.1, 0.1])
    out = _sample(block, context, v_c=v_c, hold=[0.0])
    sigma = (v_c - v)[:2] / 0.1  # L_v tanh(0) = 0
    np.testing.assert_allclose(out["sigma"][:2], sigma, rtol=1e-12)
    # ṽ = 0 at the restart: only the leakage moves χ̂.
    leak = 1.0 - np.array(p.gamma_inv) * np.array(p.Gamma) / p.rate_hz
    np.testing.assert_allclose(out["chi_hat"], held["chi_hat"] * leak, rtol=1e-14)
    phi = control_regressor(sigma, v, v, "platform", PIONEER)
    np.testing.assert_allclose(out["v_ref"][:2], phi @ out["chi_hat"], rtol=1e-12)
    np.testing.assert_array_equal(out["v_ref"][2:], v_c[2:])
    # A command equal to the present motion resumes it without a step: v_ref = C(v) v.
    _sample(block, context, v=v, hold=[1.0])
    same = _sample(block, context, v_c=v, hold=[0.0])
    np.testing.assert_array_equal(same["sigma"], 0.0)
    np.testing.assert_allclose(
        same["v_ref"][:2],
        control_regressor(np.zeros(2), v, v, "platform", PIONEER) @ same["chi_hat"],
        rtol=1e-12,
    )


#: Features lost from 5 s to 15 s: the kinematic controller stops (v_c = 0, hold = 1).
LOSS_S = (5.005, 15.005)  # between the 100 Hz samples
#: A constant push on the robot while it is stopped, as an offset of its servo
#: references (m/s, rad/s): a slope, a bump. It keeps ṽ ≠ 0 while v_c = 0.
PUSH = np.array([0.05, 0.1, 0.0, 0.0, 0.0])


class _LostTarget(LeafSystem):
    """v_c = the reference at half scale, but 0 during LOSS_S, with hold = 1 and the push."""

    def __init__(self):
        super().__init__()
        self.DeclareVectorOutputPort("v_c", 5, self._v_c)
        self.DeclareVectorOutputPort("hold", 1, self._hold)
        self.DeclareVectorOutputPort("push", 5, self._push)

    @staticmethod
    def _lost(context: Context) -> bool:
        return LOSS_S[0] <= context.get_time() < LOSS_S[1]

    def _v_c(self, context: Context, output: BasicVector) -> None:
        lost = self._lost(context)
        output.SetFromVector(np.zeros(5) if lost else _reference(context.get_time(), 0.5))

    def _hold(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector([1.0 if self._lost(context) else 0.0])

    def _push(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(PUSH if self._lost(context) else np.zeros(5))


def _lost_target_run(hold_wired: bool, duration: float = 25.0) -> dict:
    """The scenarios' gains (100 Hz, τ_f = 0.1 s, K_v = 10) on the reduced robot, robot limits."""
    params = _params(
        gamma_inv=[2.0, 2.0, 20.0, 20.0, 20.0, 20.0],
        Gamma=[1e-4, 1e-4, 1e-5, 1e-5, 1e-5, 1e-5],
        K_v=[10.0, 10.0],
        rate_hz=100.0,
        reference_filter_s=0.1,
    )
    builder = DiagramBuilder()
    robot = builder.AddSystem(
        SymbolicReducedRobot(
            ReducedPlantParams(chi=list(CHI), joint_time_constants_s=list(TAU)), PIONEER
        )
    )
    block = builder.AddSystem(AdaptiveCompensator(params, velocity_limits=LIMITS, robot=PIONEER))
    source = builder.AddSystem(_LostTarget())
    pushed = builder.AddSystem(Adder(2, 5))
    builder.Connect(source.GetOutputPort("v_c"), block.GetInputPort("v_c"))
    if hold_wired:
        builder.Connect(source.GetOutputPort("hold"), block.GetInputPort("hold"))
    builder.Connect(robot.GetOutputPort("v"), block.GetInputPort("v"))
    builder.Connect(block.GetOutputPort("v_ref"), pushed.get_input_port(0))
    builder.Connect(source.GetOutputPort("push"), pushed.get_input_port(1))
    builder.Connect(pushed.get_output_port(), robot.GetInputPort("v_ref"))
    ports = {
        "v_ref": block.GetOutputPort("v_ref"),
        "chi_hat": block.GetOutputPort("chi_hat"),
        "v_tilde": block.GetOutputPort("v_tilde"),
    }
    logs = {}
    for name, port in ports.items():
        logs[name] = builder.AddSystem(VectorLogSink(port.size(), 1.0 / params.rate_hz))
        builder.Connect(port, logs[name].get_input_port())
    simulator = Simulator(builder.Build())
    robot.set_state(simulator.get_mutable_context(), np.zeros(6), _reference(0.0, 0.5))
    simulator.AdvanceTo(duration)
    data = {name: log.FindLog(simulator.get_context()) for name, log in logs.items()}
    run = {name: log.data() for name, log in data.items()}
    run["t"] = data["v_ref"].sample_times()
    run["params"] = params
    return run


def test_a_long_hold_neither_winds_up_the_estimate_nor_the_command():
    """Features lost for 10 s (v_c = 0) while the robot is pushed: with ``hold`` wired,
    χ̂ stays put, v_ref ramps to 0 at the bounded deceleration and stays there, and
    tracking resumes; without it, θ̂1 and θ̂2 wind up (the measured failure of
    Experiment II: χ̂ diverged to (469, −373), v_ref reached 3,300 m/s)."""
    run = _lost_target_run(hold_wired=True)
    t, v_ref, chi = run["t"], run["v_ref"], run["chi_hat"]
    decel = np.array(run["params"].hold_deceleration)
    # Logged at t_k: the value computed at t_{k−1} (see _closed_loop). k0: the last
    # sample before the loss; k0 + j: the j-th held sample, up to k1, the last one.
    k0, k1 = np.searchsorted(t, LOSS_S[0]), np.searchsorted(t, LOSS_S[1])
    assert np.all(np.abs(v_ref) <= LIMITS[:, None])
    np.testing.assert_array_equal(chi[:, k0 : k1 + 1], np.repeat(chi[:, [k0]], k1 + 1 - k0, 1))
    j = np.arange(1, k1 - k0 + 1)
    ramp = np.abs(v_ref[:, [k0]]) - decel[:, None] * j[None, :] / run["params"].rate_hz
    np.testing.assert_allclose(
        np.abs(v_ref[:, k0 + 1 : k1 + 1]), np.maximum(ramp, 0.0), atol=1e-12
    )
    stop = np.abs(v_ref[:, k0]) / decel
    assert np.all(stop < 1.0)  # stopped within 1 s of the loss
    lo, hi = np.array(run["params"].chi_min), np.array(run["params"].chi_max)
    assert np.all((chi >= lo[:, None]) & (chi <= hi[:, None]))
    # Tracking (of the filtered command) resumes: RMS of ṽ (u, ω) over the last 5 s,
    # measured 3e-4 (m/s, rad/s mixed).
    last = t >= t[-1] - 5.0
    assert np.sqrt(np.mean(run["v_tilde"][:2, last] ** 2)) < 5e-3
    # Without hold, the same loss winds θ̂1, θ̂2 up (measured 0.43 → 0.77, 0.21 → 0.89).
    wound = _lost_target_run(hold_wired=False, duration=LOSS_S[1])
    assert wound["chi_hat"][0, -1] > 1.5 * wound["chi_hat"][0, k0]
    assert wound["chi_hat"][1, -1] > 3.0 * wound["chi_hat"][1, k0]


# --------------------------------------------------------------------------
# Bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize("gain", ["H", "K_v", "L_v"])
def test_channel_gains_must_be_positive_definite_and_sized(gain):
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must have 2 entries"):
        _checked(**{gain: [1.0, 1.0, 1.0]})
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must have 5 entries"):
        _checked(
            adaptation="full",
            chi_hat0=[1.0] * 12,
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            **{g: [1.0] * (2 if g == gain else 5) for g in ("H", "K_v", "L_v")},
        )
    for bad in ([1.0, 0.0], [1.0, -2.0]):
        with pytest.raises(ValueError, match=rf"adaptive\.{gain} must be positive definite"):
            _checked(**{gain: bad})
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must be finite"):
        _checked(**{gain: [1.0, np.nan]})


def test_parameter_gains_must_be_sized_and_signed():
    with pytest.raises(ValueError, match=r"adaptive\.gamma_inv must have 6 entries"):
        _checked(gamma_inv=[1.0] * 5)
    with pytest.raises(ValueError, match=r"adaptive\.gamma_inv must be positive definite"):
        _checked(gamma_inv=[1.0] * 5 + [0.0])
    with pytest.raises(ValueError, match=r"adaptive\.Gamma must have 6 entries"):
        _checked(Gamma=[0.0] * 7)
    with pytest.raises(ValueError, match=r"adaptive\.Gamma must have all diagonal entries >= 0"):
        _checked(Gamma=[0.0] * 5 + [-1e-3])
    _checked(Gamma=[0.0] * 6)  # Γ = 0 is allowed
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must have 6 entries"):
        _checked(chi_hat0=[1.0] * 12)
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must have 12 entries"):
        _checked(
            adaptation="full",
            chi_hat0=[1.0] * 6,
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            H=[1.0] * 5,
            K_v=[1.0] * 5,
            L_v=[1.0] * 5,
        )
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must be finite"):
        _checked(chi_hat0=[1.0] * 5 + [np.inf])


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"mode": "adapt"}, r"adaptive\.mode must be one of"),
        ({"adaptation": "arm"}, r"adaptive\.adaptation must be one of"),
        ({"discretization": "euler"}, r"adaptive\.discretization must be one of"),
        ({"rate_hz": 0.0}, r"adaptive\.rate_hz must be > 0"),
        ({"rate_hz": -30.0}, r"adaptive\.rate_hz must be > 0"),
    ],
)
def test_bad_choices_name_the_field(kwargs, match):
    with pytest.raises(ValueError, match=match):
        _checked(**kwargs)


def test_params_load_from_yaml_and_validate_with_prefix():
    text = """
mode: fixed
chi_hat0: [0.6, 0.25, -0.01, 1.0, -0.1, 1.1]
H: [33.4, 16.7]
K_v: [3.0, 5.0]
rate_hz: 50.0
"""
    params = yaml_load_typed(schema=AdaptiveParams, data=text)
    params.validate()
    assert params.mode == "fixed" and params.K_v == [3.0, 5.0] and params.rate_hz == 50.0
    bad = yaml_load_typed(schema=AdaptiveParams, data="H: [33.4, -16.7]")
    with pytest.raises(ValueError, match=r"control\.adaptive\.H must be positive definite"):
        bad.validate(prefix="control.adaptive")


def test_box_and_hold_parameters_are_checked():
    lo, hi = PLATFORM_BOX
    with pytest.raises(ValueError, match=r"adaptive\.chi_min must have 6 entries"):
        _checked(chi_min=lo[:5])
    with pytest.raises(ValueError, match=r"adaptive\.chi_max must be finite"):
        _checked(chi_max=[*hi[:5], np.nan])
    with pytest.raises(ValueError, match=r"adaptive\.chi_min must be < chi_max"):
        _checked(chi_min=[*lo[:3], 2.0, *lo[4:]])
    with pytest.raises(ValueError, match=r"adaptive\.chi_min must be > 0 for the inertias"):
        _checked(chi_min=[0.0, *lo[1:]])
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must lie in \[chi_min, chi_max\]"):
        _checked(chi_hat0=[1.5, 0.2, 0.0, 1.0, 0.0, 1.0])
    with pytest.raises(ValueError) as raised:  # each entry outside, with its bounds, plainly
        _checked(chi_hat0=[1.5, 0.2, 0.0, 1.0, 0.0, 1.0])
    assert f"entries 0: 1.5 not in [{lo[0]:.6g}, {hi[0]:.6g}]:" in str(raised.value)
    assert "np." not in str(raised.value)
    with pytest.raises(ValueError, match=r"adaptive\.hold_deceleration must have 5 entries"):
        _checked(hold_deceleration=[0.5, 1.5])
    with pytest.raises(ValueError, match=r"adaptive\.hold_deceleration must be positive"):
        _checked(hold_deceleration=[0.5, 0.0, 2.0, 2.0, 2.0])
    with pytest.raises(ValueError, match=r"velocity_limits must have 5 entries"):
        AdaptiveCompensator(_checked(), velocity_limits=[0.7, 2.44], robot=PIONEER)
    block = AdaptiveCompensator(_checked(), robot=PIONEER)
    with pytest.raises(ValueError, match=r"chi_hat must lie in \[chi_min, chi_max\]"):
        block.set_chi_hat(block.CreateDefaultContext(), [1.5, 0.2, 0.0, 1.0, 0.0, 1.0])
    params = yaml_load_typed(
        schema=AdaptiveParams, data="chi_max: [0.9, 0.9, 0.1, 1.5, 0.1, 1.5]\n"
    )
    params.validate()
    assert params.chi_max[0] == 0.9
    # In a scenario the robot's layer gives the fields a later layer leaves out.
    adaptive = load_scenario(
        [], ["controller.adaptive.chi_max=[0.9, 0.9, 0.1, 1.5, 0.1, 1.5]"]
    ).controller.config.adaptive
    assert adaptive.chi_max == params.chi_max and adaptive.chi_min == lo
