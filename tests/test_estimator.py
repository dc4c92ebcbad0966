"""α-β estimator: closed-form α-β theory, track start, coasting, timing in a diagram."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, LeafSystem
from scipy.linalg import solve_discrete_are, solve_discrete_lyapunov

from mmvs_drake.vision.camera import CameraParams, GeometricCamera
from mmvs_drake.vision.estimator import (
    STATE_SIZE,
    AlphaBetaEstimator,
    AlphaBetaParams,
    acceleration_lag,
    alpha_beta_step,
    derived_gains,
    estimator_update,
    growing_memory_gains,
    kalata_gains,
    noise_variance_ratios,
)
from mmvs_drake.vision.projection import project
from mmvs_drake.vision.reconstruction import (
    ReconstructionParams,
    TargetReconstructor,
    reconstruct_markers_closed_form,
    target_point,
)

T = 1.0 / 30.0
F = 550.0
DH = 0.30
FIXED = AlphaBetaParams(growing_memory_start=False)
R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])  # looks along W +x
X_WC = RigidTransform(RotationMatrix(R_WC), [0.0, 0.0, 0.5])
UP = np.array([0.0, 0.0, 1.0])
V_TARGET = 0.3 * np.array([-np.cos(0.5), np.sin(0.5), 0.0])  # 0.3 m/s, oblique to the view


def _error_matrices(alpha, beta):
    """Filtered error e = [x − x̂, ẋ − v̂]: e⁺ = A e + B·(accel) − K·noise."""
    F_ = np.array([[1.0, T], [0.0, 1.0]])
    K = np.array([[alpha], [beta / T]])
    A = (np.eye(2) - K @ np.array([[1.0, 0.0]])) @ F_
    return A, K


def _run_fixed_gains(x_true, alpha, beta):
    """Filter a noise-free 1-D trajectory sampled at k T, starting at p̂ = x0, v̂ = 0."""
    x, v = x_true[0], 0.0
    xs, vs = [x], [v]
    for z in x_true[1:]:
        x, v = alpha_beta_step(x, v, z, T, alpha, beta)
        xs.append(float(x))
        vs.append(float(v))
    return np.array(xs), np.array(vs)


def test_default_gains_are_the_kalata_design_and_the_steady_kalman_gain():
    lam_default = 0.3 * T**2 / 0.007  # σ_a = 0.3 m/s², σ_n = 7 mm, T = 1/30 s
    alpha, beta = kalata_gains(lam_default)
    assert AlphaBetaParams().alpha == pytest.approx(alpha, abs=1e-4)
    assert AlphaBetaParams().beta == pytest.approx(beta, abs=1e-4)
    for lam in (0.01, lam_default, 0.5, 3.0):
        # Independent: steady Kalman gain of x⁺ = F x + G a (G = [T²/2, T]), z = x + n.
        sigma_n, sigma_a = 1.0, lam / T**2
        F_ = np.array([[1.0, T], [0.0, 1.0]])
        G = np.array([[T**2 / 2], [T]])
        H = np.array([[1.0, 0.0]])
        P = solve_discrete_are(F_.T, H.T, sigma_a**2 * G @ G.T, np.array([[sigma_n**2]]))
        K = (P @ H.T / (H @ P @ H.T + sigma_n**2)).ravel()
        a, b = kalata_gains(lam)
        np.testing.assert_allclose([a, b], [K[0], K[1] * T], rtol=1e-8)


def test_derived_gains_are_the_steady_kalman_filter_of_the_noise_and_manoeuvre():
    """derived_gains(σ_w, σ_v, T): the steady Kalman gain of the piecewise-constant white
    acceleration model (scipy's solve_discrete_are), at the noise of 0.5 to 5 px and the
    manoeuvres of Experiment II; more noise or a gentler target gives smaller gains."""
    T25 = 0.04
    F_ = np.array([[1.0, T25], [0.0, 1.0]])
    G = np.array([[T25**2 / 2], [T25]])
    H = np.array([[1.0, 0.0]])
    gains = []
    for sigma_w, sigma_v in [(0.05, 0.0117), (0.05, 0.117), (0.3, 0.0467), (0.01, 0.2)]:
        P = solve_discrete_are(F_.T, H.T, sigma_w**2 * G @ G.T, np.array([[sigma_v**2]]))
        K = (P @ H.T / (H @ P @ H.T + sigma_v**2)).ravel()
        alpha, beta = derived_gains(sigma_w, sigma_v, T25)
        np.testing.assert_allclose([alpha, beta], [K[0], K[1] * T25], rtol=1e-8)
        gains.append(alpha)
    assert gains[1] < gains[0] and gains[3] < gains[1]
    with pytest.raises(ValueError, match="noise_std_m"):
        derived_gains(0.05, 0.0, T25)


def test_closed_form_noise_ratios_equal_the_lyapunov_solution():
    for alpha, beta in [(0.2653, 0.0408), (0.5, 0.2), (0.9, 1.0), (1.0, 1.5)]:
        A, K = _error_matrices(alpha, beta)
        P = solve_discrete_lyapunov(A, K @ K.T)  # σ = 1
        rx, rv = noise_variance_ratios(alpha, beta, T)
        np.testing.assert_allclose([P[0, 0], P[1, 1]], [rx, rv], rtol=1e-9)


def test_ramp_is_tracked_with_zero_steady_state_error():
    k = np.arange(301)
    x_true = 1.0 + 0.3 * k * T
    xs, vs = _run_fixed_gains(x_true, FIXED.alpha, FIXED.beta)
    assert abs(vs[30] - 0.3) / 0.3 < 0.02  # < 2 % after one second from v̂ = 0, noise-free
    assert abs(vs[30] - 0.3) > 1e-4  # (and not already exact: the transient is real)
    assert np.max(np.abs(xs[-30:] - x_true[-30:])) < 1e-9
    assert np.max(np.abs(vs[-30:] - 0.3)) < 1e-8


@pytest.mark.parametrize("alpha, beta", [(0.2653, 0.0408), (0.6, 0.3)])
def test_constant_acceleration_leaves_the_closed_form_lag(alpha, beta):
    a = 0.25
    k = np.arange(901)
    t = k * T
    x_true, v_true = 0.5 * a * t**2, a * t
    xs, vs = _run_fixed_gains(x_true, alpha, beta)
    lag_x, lag_v = acceleration_lag(alpha, beta, T, a)
    np.testing.assert_allclose(x_true[-10:] - xs[-10:], lag_x, rtol=1e-6)
    np.testing.assert_allclose(v_true[-10:] - vs[-10:], lag_v, rtol=1e-6)
    assert lag_x == pytest.approx(a * T**2 * (1 - alpha) / beta)


def test_measured_noise_reduction_matches_closed_form():
    rng = np.random.default_rng(11)
    sigma, runs, steps = 0.007, 4000, 240
    alpha, beta = FIXED.alpha, FIXED.beta
    x = np.zeros(runs)
    v = np.zeros(runs)
    z_prev = rng.normal(0.0, sigma, runs)
    x[:] = z_prev
    for _ in range(steps):  # a still target: every estimate error is noise
        z = rng.normal(0.0, sigma, runs)
        x, v = alpha_beta_step(x, v, z, T, alpha, beta)
        raw = (z - z_prev) / T
        z_prev = z
    rx, rv = noise_variance_ratios(alpha, beta, T)
    assert np.var(x) / sigma**2 == pytest.approx(rx, rel=0.1)
    assert np.var(v) / sigma**2 == pytest.approx(rv, rel=0.1)
    assert np.var(raw) == pytest.approx(2 * sigma**2 / T**2, rel=0.1)
    # Noise reduction against raw differencing: β²/(α(4 − 2α − β)) ≈ 0.41 % of the variance.
    reduction = beta**2 / (alpha * (4 - 2 * alpha - beta))
    assert np.var(v) / np.var(raw) == pytest.approx(reduction, rel=0.12)
    assert reduction == pytest.approx(rv * T**2 / 2)


def test_growing_memory_start_is_the_least_squares_line():
    rng = np.random.default_rng(3)
    z = rng.normal(0.0, 0.01, (20, 3)) + np.outer(np.arange(20) * T, V_TARGET)
    s = estimator_update(np.zeros(STATE_SIZE), z[0], True, AlphaBetaParams())
    np.testing.assert_array_equal(s[:6], [*z[0], 0, 0, 0])
    for k in range(1, 20):
        s = estimator_update(s, z[k], True, AlphaBetaParams())
        alpha_n, beta_n = growing_memory_gains(k)
        if alpha_n >= AlphaBetaParams().alpha and beta_n >= AlphaBetaParams().beta:
            slope, icpt = np.polyfit(np.arange(k + 1) * T, z[: k + 1], 1)
            np.testing.assert_allclose(s[:3], icpt + slope * k * T, atol=1e-12)
            np.testing.assert_allclose(s[3:6], slope, atol=1e-10)
    assert growing_memory_gains(1) == (1.0, 1.0)


def _measured_target(t: float, rng, sigma_px: float) -> np.ndarray:
    """Midpoint of the reconstructed markers of a target at 1.3 m moving with V_TARGET."""
    base = np.array([1.3, 0.0, 0.0]) + V_TARGET * t
    p_WM = np.vstack([base + (0.5 + DH) * UP, base + 0.5 * UP])
    xi = project((p_WM - X_WC.translation()) @ R_WC, F).reshape(-1)
    noisy = xi + (rng.normal(0.0, sigma_px, 4) if sigma_px > 0 else 0.0)
    p_WM, _ = reconstruct_markers_closed_form(
        noisy, F, X_WC.rotation().matrix(), X_WC.translation(), DH
    )
    return target_point(p_WM)


def test_constant_velocity_target_through_the_camera_chain():
    frames = 31  # t = 0 … 1 s
    # Noise-free: the velocity error after one second is below 2 % (exact with the
    # growing-memory start, ≈ 1 % with fixed gains from v̂ = 0).
    for params, bound in [(AlphaBetaParams(), 1e-9), (FIXED, 0.02)]:
        s = np.zeros(STATE_SIZE)
        for k in range(frames):
            s = estimator_update(s, _measured_target(k * T, None, 0.0), True, params)
        assert np.linalg.norm(s[3:6] - V_TARGET) / 0.3 < bound
    # With the camera's default noise (0.5 px): unbiased, and the spread is the one the
    # α-β theory predicts from the measurement noise and the gain sequence.
    sigma_px = CameraParams().noise_std_px
    runs = 300
    rng = np.random.default_rng(7)
    v_end = np.empty((runs, 3))
    z_noise = np.empty((runs, frames, 3))
    z_true = np.array([_measured_target(k * T, None, 0.0) for k in range(frames)])
    for i in range(runs):
        s = np.zeros(STATE_SIZE)
        for k in range(frames):
            z = _measured_target(k * T, rng, sigma_px)
            z_noise[i, k] = z - z_true[k]
            s = estimator_update(s, z, True, AlphaBetaParams())
        v_end[i] = s[3:6]
    bias = np.linalg.norm(v_end.mean(axis=0) - V_TARGET) / 0.3
    assert bias < 0.02
    # Predicted velocity std per axis: the velocity estimate is linear in the
    # measurements, v̂ = Σ c_k z_k, with independent noise per frame whose variance
    # changes as the target approaches (depth noise ∝ z²); get c_k by filtering
    # unit impulses.
    params = AlphaBetaParams()
    c = np.empty(frames)
    for j in range(frames):
        s = np.zeros(STATE_SIZE)
        for k in range(frames):
            s = estimator_update(s, [float(k == j), 0, 0], True, params)
        c[j] = s[3]
    var_z = np.var(z_noise, axis=0)  # (frames, 3)
    predicted = np.sqrt(c**2 @ var_z)
    np.testing.assert_allclose(v_end.std(axis=0), predicted, rtol=0.15)
    # The figures: depth (x) noise ≈ 7 mm at 1.3 m; per-run velocity RMS error at 1 s.
    assert 0.006 < np.sqrt(var_z[0, 0]) < 0.0085
    rms = np.sqrt(np.mean(np.sum((v_end - V_TARGET) ** 2, axis=1))) / 0.3
    assert rms < 0.045  # ≈ 3 % of the speed per run at 1 s, mostly along the line of sight


def _estimator_context(params=None):
    est = AlphaBetaEstimator(params)
    return est, est.CreateDefaultContext()


def _step(est, ctx, z, valid):
    est.GetInputPort("p_W_measured").FixValue(ctx, np.asarray(z, dtype=float))
    est.GetInputPort("valid").FixValue(ctx, [1.0 if valid else 0.0])
    ctx.SetDiscreteState(est.EvalUniquePeriodicDiscreteUpdate(ctx).get_vector().get_value())
    return (
        est.GetOutputPort("p_W_hat").Eval(ctx).copy(),
        est.GetOutputPort("v_W_hat").Eval(ctx).copy(),
        est.GetOutputPort("coasting").Eval(ctx)[0],
    )


def test_initialization_and_coasting_when_invalid():
    est, ctx = _estimator_context()
    assert np.all(np.isnan(est.GetOutputPort("p_W_hat").Eval(ctx)))
    np.testing.assert_array_equal(est.GetOutputPort("v_W_hat").Eval(ctx), np.zeros(3))
    assert est.GetOutputPort("coasting").Eval(ctx)[0] == 1.0
    assert not est.HasAnyDirectFeedthrough()
    p, v, coasting = _step(est, ctx, [1.0, 2.0, 3.0], valid=False)  # nothing to track yet
    assert np.all(np.isnan(p)) and coasting == 1.0
    z0 = np.array([1.3, 0.1, 0.65])
    p, v, coasting = _step(est, ctx, z0, valid=True)  # the first valid one initializes
    np.testing.assert_array_equal(p, z0)
    np.testing.assert_array_equal(v, np.zeros(3))
    assert coasting == 0.0
    for k in range(1, 31):
        p, v, coasting = _step(est, ctx, z0 + V_TARGET * k * T, valid=True)
    np.testing.assert_allclose(v, V_TARGET, atol=1e-9)
    for _ in range(15):  # lost: coast on the prediction
        p_before, v_before = p, v
        p, v, coasting = _step(est, ctx, [np.nan] * 3, valid=False)
        np.testing.assert_allclose(p, p_before + T * v_before, rtol=1e-14)
        np.testing.assert_array_equal(v, v_before)
        assert coasting == 1.0
    np.testing.assert_allclose(p, z0 + V_TARGET * 45 * T, atol=1e-9)
    # valid = 1 with a NaN measurement is treated as invalid.
    p, v, coasting = _step(est, ctx, [np.nan, 0.0, 0.0], valid=True)
    assert coasting == 1.0 and np.all(np.isfinite(p))
    p, v, coasting = _step(est, ctx, z0 + V_TARGET * 47 * T, valid=True)
    assert coasting == 0.0
    np.testing.assert_allclose(p, z0 + V_TARGET * 47 * T, atol=1e-9)


@pytest.mark.parametrize("growing", [True, False])
def test_block_updates_by_estimator_update(growing):
    """The block's state is exactly estimator_update's over a run with noise, invalid and
    non-finite measurements, coasts beyond max_coast_s (dropped tracks) and restarts."""
    params = AlphaBetaParams(rate_hz=25.0, growing_memory_start=growing, max_coast_s=0.3)
    est = AlphaBetaEstimator(params)
    ctx = est.CreateDefaultContext()
    rng = np.random.default_rng(5)
    s = ctx.get_discrete_state_vector().CopyToVector()
    coasted = dropped = 0
    for k in range(600):
        z = np.array([1.0, -0.5, 0.45]) + 0.01 * k + rng.normal(0.0, 0.01, 3)
        valid = not (100 <= k % 200 < 120 or k % 37 == 0)
        if k % 53 == 0:
            z[rng.integers(3)] = np.nan  # valid but not finite: coasts
        reference = estimator_update(s, z, valid, params)
        _step(est, ctx, z, valid)
        np.testing.assert_array_equal(
            ctx.get_discrete_state_vector().CopyToVector(), reference, err_msg=f"sample {k}"
        )
        coasted += reference[6] > 0.5
        dropped += reference[7] < 0.5 and s[7] > 0.5
        s = reference
    assert coasted > 50 and dropped >= 2


def test_coasting_extrapolates_then_drops_the_track_after_max_coast_s():
    """Lost target: p̂_k = p̂_0 + k T v̂ for k·T ≤ max_coast_s, then NaN, v̂ = 0, a fresh start."""
    params = AlphaBetaParams(growing_memory_start=False, max_coast_s=0.5)
    s = np.zeros(STATE_SIZE)
    z0, v_true = np.array([1.0, -0.5, 0.45]), np.array([0.3, 0.2, 0.0])
    for k in range(200):  # converge on a constant-velocity target
        s = estimator_update(s, z0 + v_true * k * T, True, params)
    p0, v0 = s[0:3].copy(), s[3:6].copy()
    np.testing.assert_allclose(v0, v_true, atol=1e-9)
    frames = round(params.max_coast_s / T)  # 15 frames at 30 Hz
    for k in range(1, frames + 1):
        s = estimator_update(s, [np.nan] * 3, False, params)
        np.testing.assert_allclose(s[0:3], p0 + k * T * v0, rtol=1e-12)
        np.testing.assert_array_equal(s[3:6], v0)
    # One more frame: the coast is longer than max_coast_s, the track is dropped.
    s = estimator_update(s, [np.nan] * 3, False, params)
    est = AlphaBetaEstimator(params)
    ctx = est.CreateDefaultContext()
    ctx.SetDiscreteState(s)
    assert np.all(np.isnan(est.GetOutputPort("p_W_hat").Eval(ctx)))
    np.testing.assert_array_equal(est.GetOutputPort("v_W_hat").Eval(ctx), np.zeros(3))
    assert est.GetOutputPort("coasting").Eval(ctx)[0] == 1.0
    for _ in range(10):  # stays dropped, no drift
        s = estimator_update(s, [np.nan] * 3, False, params)
    np.testing.assert_array_equal(s[3:6], np.zeros(3))
    # A valid measurement starts a new track: p̂ = z, v̂ = 0.
    z1 = np.array([3.0, 1.0, 0.45])
    s = estimator_update(s, z1, True, params)
    np.testing.assert_array_equal(s[0:3], z1)
    np.testing.assert_array_equal(s[3:6], np.zeros(3))
    # A coast shorter than max_coast_s keeps the track (no restart on re-acquisition).
    s2 = estimator_update(s, z1 + 0.01, True, params)
    for _ in range(frames):
        s2 = estimator_update(s2, [np.nan] * 3, False, params)
    p_pred = s2[0:3] + T * s2[3:6]
    z2 = z1 + 0.05
    s2 = estimator_update(s2, z2, True, params)
    np.testing.assert_allclose(s2[0:3], p_pred + params.alpha * (z2 - p_pred), rtol=1e-12)


class _MovingTarget(LeafSystem):
    """Still camera X_WC and the markers of a target moving with V_TARGET."""

    def __init__(self):
        super().__init__()
        self.DeclareAbstractOutputPort(
            "X_WC", lambda: AbstractValue.Make(RigidTransform()), lambda c, o: o.set_value(X_WC)
        )
        self.DeclareVectorOutputPort("p_WM", 6, lambda c, o: o.SetFromVector(self.p_WM(c)))

    @staticmethod
    def markers(t: float) -> np.ndarray:
        base = np.array([1.3, 0.0, 0.0]) + V_TARGET * t
        return np.concatenate([base + (0.5 + DH) * UP, base + 0.5 * UP])

    def p_WM(self, context) -> np.ndarray:
        return self.markers(context.get_time())


@pytest.mark.parametrize("offset_s, frames_behind", [(0.001, 0), (0.0, 1)])
def test_offset_places_the_estimator_after_the_camera(offset_s, frames_behind):
    builder = DiagramBuilder()
    scene = builder.AddSystem(_MovingTarget())
    camera = builder.AddSystem(GeometricCamera(CameraParams(noise_std_px=0.0)))
    recon = builder.AddSystem(TargetReconstructor(ReconstructionParams(DH), focal_px=F))
    est = builder.AddSystem(AlphaBetaEstimator(AlphaBetaParams(offset_s=offset_s)))
    builder.Connect(scene.GetOutputPort("X_WC"), camera.GetInputPort("X_WC"))
    builder.Connect(scene.GetOutputPort("p_WM"), camera.GetInputPort("p_WM"))
    builder.Connect(scene.GetOutputPort("X_WC"), recon.GetInputPort("X_WC"))
    builder.Connect(camera.GetOutputPort("features_px"), recon.GetInputPort("features_px"))
    builder.Connect(camera.GetOutputPort("valid"), recon.GetInputPort("valid"))
    builder.Connect(recon.GetOutputPort("target_p_W"), est.GetInputPort("p_W_measured"))
    builder.Connect(recon.GetOutputPort("valid"), est.GetInputPort("valid"))
    diagram = builder.Build()
    simulator = Simulator(diagram)
    ctx = est.GetMyContextFromRoot(simulator.get_context())
    for k in range(5, 40):
        simulator.AdvanceTo(k * T + 0.5 * T)
        frame = k - frames_behind
        expected = _MovingTarget.markers(frame * T).reshape(2, 3).mean(axis=0)
        np.testing.assert_allclose(est.GetOutputPort("p_W_hat").Eval(ctx), expected, atol=1e-9)
        np.testing.assert_allclose(est.GetOutputPort("v_W_hat").Eval(ctx), V_TARGET, atol=1e-8)
        assert est.GetOutputPort("coasting").Eval(ctx)[0] == 0.0


@pytest.mark.parametrize(
    "kwargs, field",
    [
        ({"alpha": 0.0}, "estimator.alpha"),
        ({"alpha": 1.2}, "estimator.alpha"),
        ({"beta": 0.0}, "estimator.beta"),
        ({"alpha": 1.0, "beta": 2.0}, "estimator.beta"),
        ({"rate_hz": 0.0}, "estimator.rate_hz"),
        ({"offset_s": -0.001}, "estimator.offset_s"),
        ({"offset_s": 0.04}, "estimator.offset_s"),
        ({"max_coast_s": 0.0}, "estimator.max_coast_s"),
    ],
)
def test_bad_params_name_the_field(kwargs, field):
    with pytest.raises(ValueError, match=field):
        AlphaBetaParams(**kwargs)


def test_params_load_from_yaml():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(
        schema=AlphaBetaParams, data="{alpha: 0.3, beta: 0.05, growing_memory_start: false}"
    )
    assert (params.alpha, params.beta, params.growing_memory_start) == (0.3, 0.05, False)
