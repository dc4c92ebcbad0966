"""Tests of the adaptive dynamic compensator, mmvs_drake.control.adaptive_compensator.

Closed-form checks of eqs. (16)-(18), (22), (24), the modes, and closed-loop
runs with the reduced robot whose χ is known exactly.
"""

import time
from dataclasses import dataclass

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import (
    BasicVector,
    Context,
    DiagramBuilder,
    EventStatus,
    LeafSystem,
)
from pydrake.systems.primitives import VectorLogSink

from mmvs_drake.control.adaptive_compensator import (
    AdaptiveCompensator,
    AdaptiveParams,
    compensator_step,
    control_regressor,
    full_chi,
    inertia_matrix,
    lyapunov,
    num_channels,
    num_parameters,
    sigma_term,
    update_rate,
)
from mmvs_drake.robot.martins import (
    CHI_P3DX_WITHOUT_LASER,
    martins_coriolis_matrix,
    martins_mass_matrix,
    martins_regressor,
)
from mmvs_drake.robot.reduced_plant import ReducedPlantParams, ReducedRobot

CHI = CHI_P3DX_WITHOUT_LASER  # the heaviest published Pioneer set
#: "An error of 25 % in model parameters", alternating in sign.
ERROR_25 = 1.0 + 0.25 * np.array([1.0, -1.0, 1.0, -1.0, 1.0, -1.0])
TAU = np.array([0.05, 0.1, 0.2])


# --------------------------------------------------------------------------
# Closed forms
# --------------------------------------------------------------------------


def test_platform_regressor_by_hand():
    sigma = np.array([0.3, -0.2, 9.0, 9.0, 9.0])  # arm entries must be ignored
    v = np.array([0.5, 0.4, 7.0, 7.0, 7.0])
    v_c = np.array([0.6, 0.1, 8.0, 8.0, 8.0])
    phi = control_regressor(sigma, v, v_c, "platform")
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
        control_regressor(sigma, v, v, "platform"), martins_regressor(sigma[:2], v[:2])
    )


def test_full_regressor_by_hand():
    sigma = np.array([0.3, -0.2, 0.5, -0.7, 1.1])
    v = np.array([0.5, 0.4, 0.1, 0.2, 0.3])
    v_c = np.array([0.6, 0.1, -0.4, 0.9, 0.25])
    phi = control_regressor(sigma, v, v_c, "full")
    assert phi.shape == (5, 12)
    np.testing.assert_array_equal(phi[:2, :6], control_regressor(sigma, v, v_c, "platform"))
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
        inertia_matrix(chi_full, "full"), np.diag([CHI[0], CHI[1], 0.05, 0.1, 0.2])
    )
    np.testing.assert_array_equal(inertia_matrix(CHI, "platform"), np.diag(CHI[:2]))
    assert (num_channels("platform"), num_parameters("platform")) == (2, 6)
    assert (num_channels("full"), num_parameters("full")) == (5, 12)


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
    base = dict(
        chi_hat0=list(CHI * ERROR_25),
        gamma_inv=[1.0, 2.0, 0.5, 1.0, 3.0, 1.5],
        Gamma=[1e-3] * 6,
        rate_hz=50.0,
    )
    base.update(kwargs)
    return AdaptiveParams(**base)


def test_zoh_step_by_hand():
    p = _params()
    T = 0.02
    chi_hat = np.asarray(p.chi_hat0)
    v_c = np.array([0.3, 0.2, 0.1, -0.1, 0.05])
    v_c_prev = np.array([0.29, 0.21, 0.0, 0.0, 0.0])
    v = np.array([0.25, 0.3, 0.2, 0.2, 0.2])
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev)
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
    first = compensator_step(p, chi_hat, v_c, v, None)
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
    step = compensator_step(p, chi_hat, v_c, v, v_c_prev, D_prev)
    np.testing.assert_allclose(step.sigma[:2], sigma, rtol=1e-14)
    np.testing.assert_allclose(step.chi_hat, chi_next, rtol=1e-14)
    np.testing.assert_allclose(step.v_ref[:2], phi @ chi_next, rtol=1e-14)
    np.testing.assert_array_equal(step.v_ref[2:], v_c[2:])
    np.testing.assert_allclose(step.v_tilde, v_c - v, rtol=1e-15)  # measured, at t_k


def test_modes_none_and_fixed_step():
    v_c = np.array([0.3, 0.2, 0.1, -0.1, 0.05])
    v = np.array([0.25, 0.3, 0.2, 0.2, 0.2])
    chi0 = CHI * ERROR_25
    none = compensator_step(_params(mode="none"), chi0, v_c, v, v_c * 0.9)
    np.testing.assert_array_equal(none.v_ref, v_c)
    np.testing.assert_array_equal(none.chi_hat, chi0)
    fixed = compensator_step(_params(mode="fixed"), chi0, v_c, v, v_c * 0.9)
    np.testing.assert_array_equal(fixed.chi_hat, chi0)
    phi = control_regressor(fixed.sigma, v, v_c, "platform")
    np.testing.assert_allclose(fixed.v_ref[:2], phi @ chi0, rtol=1e-14)


# --------------------------------------------------------------------------
# The LeafSystem
# --------------------------------------------------------------------------


def test_ports_state_and_rate():
    block = AdaptiveCompensator(_params(rate_hz=40.0))
    assert block.GetInputPort("v_c").size() == 5
    assert block.GetInputPort("v").size() == 5
    assert block.GetOutputPort("v_ref").size() == 5
    assert block.GetOutputPort("chi_hat").size() == 6
    assert block.GetOutputPort("v_tilde").size() == 5
    assert block.GetOutputPort("sigma").size() == 5
    assert not block.HasAnyDirectFeedthrough()
    attribute = block.GetUniquePeriodicDiscreteUpdateAttribute()
    assert attribute.period_sec() == pytest.approx(1 / 40.0)
    assert attribute.offset_sec() == 0.0
    full = AdaptiveCompensator(
        AdaptiveParams(
            adaptation="full",
            chi_hat0=list(full_chi(CHI, TAU)),
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            H=[33.4, 16.7, 5.0, 5.0, 5.0],
            K_v=[4.0] * 5,
            L_v=[1.0, 2.0, 2.0, 2.0, 2.0],
        )
    )
    assert full.GetOutputPort("chi_hat").size() == 12
    assert full.num_parameters == 12


def test_block_update_equals_the_step_function():
    p = _params(discretization="midpoint")
    block = AdaptiveCompensator(p)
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
        expected = compensator_step(p, chi_hat, v_c, v, v_c_prev, v_c_dot_prev)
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
        chi_hat = expected.chi_hat
        v_c_dot_prev = expected.v_c_dot if v_c_prev is not None else None
        v_c_prev = v_c
    block.set_chi_hat(context, CHI)
    np.testing.assert_array_equal(block.GetOutputPort("chi_hat").Eval(context), CHI)
    with pytest.raises(ValueError, match="chi_hat must have 6 entries"):
        block.set_chi_hat(context, CHI[:5])
    block.GetInputPort("v").FixValue(context, [np.nan, 0, 0, 0, 0])
    with pytest.raises(ValueError, match="inputs must be finite"):
        block.EvalUniquePeriodicDiscreteUpdate(context)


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
    wall_s: float


def _closed_loop(params: AdaptiveParams, duration: float, scale: float = 1.0) -> _Run:
    builder = DiagramBuilder()
    robot = builder.AddSystem(
        ReducedRobot(ReducedPlantParams(chi=list(CHI), joint_time_constants_s=list(TAU)))
    )
    block = builder.AddSystem(AdaptiveCompensator(params))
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
    start = time.perf_counter()
    simulator.AdvanceTo(duration)
    wall = time.perf_counter() - start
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
        wall_s=wall,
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
    run = _closed_loop(params, duration=90.0)
    err = _rel_error(run.chi_hat, CHI)
    last_10_s = run.t >= run.t[-1] - 10.0
    assert np.all(err[:, last_10_s] < 0.05), err[:, -1]
    assert np.max(err[:, -1]) < 0.05

    H = np.array(params.H)
    M_bar = inertia_matrix(CHI, "platform")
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
            control_regressor(run.sigma[:, k], run.v[:, k], run.v_c[:, k], "platform")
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
    assert run.wall_s < 15.0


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
    M_bar = inertia_matrix(CHI, "platform")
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
            control_regressor(run.sigma[:, k], run.v[:, k], run.v_c[:, k], "platform")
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
    params = AdaptiveParams(
        adaptation="full",
        chi_hat0=list(chi_true * np.concatenate([ERROR_25, ERROR_25])),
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
# Bad input
# --------------------------------------------------------------------------


@pytest.mark.parametrize("gain", ["H", "K_v", "L_v"])
def test_channel_gains_must_be_positive_definite_and_sized(gain):
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must have 2 entries"):
        AdaptiveParams(**{gain: [1.0, 1.0, 1.0]})
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must have 5 entries"):
        AdaptiveParams(
            adaptation="full",
            chi_hat0=[1.0] * 12,
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            **{g: [1.0] * (2 if g == gain else 5) for g in ("H", "K_v", "L_v")},
        )
    for bad in ([1.0, 0.0], [1.0, -2.0]):
        with pytest.raises(ValueError, match=rf"adaptive\.{gain} must be positive definite"):
            AdaptiveParams(**{gain: bad})
    with pytest.raises(ValueError, match=rf"adaptive\.{gain} must be finite"):
        AdaptiveParams(**{gain: [1.0, np.nan]})


def test_parameter_gains_must_be_sized_and_signed():
    with pytest.raises(ValueError, match=r"adaptive\.gamma_inv must have 6 entries"):
        AdaptiveParams(gamma_inv=[1.0] * 5)
    with pytest.raises(ValueError, match=r"adaptive\.gamma_inv must be positive definite"):
        AdaptiveParams(gamma_inv=[1.0] * 5 + [0.0])
    with pytest.raises(ValueError, match=r"adaptive\.Gamma must have 6 entries"):
        AdaptiveParams(Gamma=[0.0] * 7)
    with pytest.raises(ValueError, match=r"adaptive\.Gamma must have all diagonal entries >= 0"):
        AdaptiveParams(Gamma=[0.0] * 5 + [-1e-3])
    AdaptiveParams(Gamma=[0.0] * 6)  # Γ = 0 is allowed
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must have 6 entries"):
        AdaptiveParams(chi_hat0=[1.0] * 12)
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must have 12 entries"):
        AdaptiveParams(
            adaptation="full",
            gamma_inv=[1.0] * 12,
            Gamma=[0.0] * 12,
            H=[1.0] * 5,
            K_v=[1.0] * 5,
            L_v=[1.0] * 5,
        )
    with pytest.raises(ValueError, match=r"adaptive\.chi_hat0 must be finite"):
        AdaptiveParams(chi_hat0=[1.0] * 5 + [np.inf])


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
        AdaptiveParams(**kwargs)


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
