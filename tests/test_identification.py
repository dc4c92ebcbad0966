"""Identification of χ (mmvs_drake.robot.identification): filter, excitation, least squares.

The reduced plant (``ReducedRobot``, whose platform obeys the Martins model
exactly) with a known χ is the ground truth of the estimator; the committed
``models/mobile_manipulator_chi.yaml`` is checked against a fresh multibody run.
"""

from __future__ import annotations

import numpy as np
import pytest
import yaml
from paper_robot import PIONEER, multibody_params, reduced_params

from mmvs_drake.robot.identification import (
    METHOD,
    Excitation,
    ExcitationData,
    ExcitationParams,
    chi_identified_path,
    excitation_signal,
    fit_percent,
    identify_chi,
    regressor_from_signals,
    run_excitation,
    simulate_martins,
    state_variable_filter,
    validate_fit,
)
from mmvs_drake.robot.martins import martins_regressor
from mmvs_drake.robot.plant_params import ReducedPlantParams, default_plant_config, load_chi_file

#: A heavier-than-published platform whose six parameters all matter: the
#: published sets have |θ3|, |θ5| < 0.1 (down to 5e-4), too small to test a
#: per-parameter relative error on. Here θ3 ω² reaches 0.18 m/s and θ5 u ω
#: 0.19 rad/s at the excitation's peaks, 35 % and 12 % of the peak
#: references, so a 2 % (10 %) error on each θ is a meaningful requirement.
CHI_TEST = np.array([0.6, 0.4, -0.08, 1.0, 0.25, 1.05])

NOISE_STD = (0.005, 0.01)  # m/s, rad/s
DURATION_S = 60.0

#: Fit (%) that the committed χ must reach on a fresh 20 s multibody run (seed 3).
#: Measured 94.8 % (u) and 93.4 % (ω) on it; the thresholds leave a margin
#: for harmless retuning of the multibody plant but fail if χ no longer
#: describes it (the published default χ scores 40 % / 76 % on the same run).
MIN_FIT_U_PERCENT = 90.0
MIN_FIT_W_PERCENT = 87.0


@pytest.fixture(scope="module")
def reduced_run() -> ExcitationData:
    plant = reduced_params(chi=list(CHI_TEST))
    return run_excitation(PIONEER, plant, DURATION_S, seed=1, noise_std=NOISE_STD)


# --- excitation -------------------------------------------------------------------------------


@pytest.mark.parametrize("seed", [0, 1, 7])
def test_excitation_respects_limits_starts_at_rest_and_holds_the_arm(seed):
    params = ExcitationParams()
    t = np.arange(0.0, 2.0 / params.base_frequency_hz, 1e-3)
    v_ref = excitation_signal(t, seed, params, robot=PIONEER)
    assert v_ref.shape == (t.size, 5)
    assert np.max(np.abs(v_ref[:, 0])) <= params.u_amplitude_m_s
    assert np.max(np.abs(v_ref[:, 1])) <= params.w_amplitude_rad_s
    # The scaling reaches (within the 1 % margin and the grid) the amplitudes.
    assert np.max(np.abs(v_ref[:, 0])) > 0.97 * params.u_amplitude_m_s
    assert np.max(np.abs(v_ref[:, 1])) > 0.97 * params.w_amplitude_rad_s
    np.testing.assert_array_equal(v_ref[:, 2:], 0.0)
    np.testing.assert_allclose(v_ref[0], 0.0, atol=1e-15)
    np.testing.assert_allclose(
        excitation_signal(0.5, seed, params, robot=PIONEER), v_ref[500], atol=1e-15
    )


def test_excitation_has_its_sines_on_disjoint_harmonics():
    """One period's FFT has exactly num_sines lines per channel, at different frequencies."""
    params = ExcitationParams(ramp_s=0.0)
    period = 1.0 / params.base_frequency_hz
    n = 4000
    t = np.arange(n) * period / n
    v_ref = Excitation(seed=3, params=params, robot=PIONEER)(t)
    lines = []
    for channel in (0, 1):
        spectrum = np.abs(np.fft.rfft(v_ref[:, channel])) / n
        present = np.flatnonzero(spectrum > 1e-6 * spectrum.max())
        assert present.size == params.num_sines
        expected = np.round(
            Excitation(3, params, robot=PIONEER).frequencies_hz[channel] / params.base_frequency_hz
        )
        np.testing.assert_array_equal(present, expected)
        lines.append(set(present))
    assert not lines[0] & lines[1]
    different = Excitation(seed=4, params=params, robot=PIONEER)(t)
    assert np.max(np.abs(different - v_ref)) > 0.1


def test_excitation_params_errors_name_the_field():
    with pytest.raises(ValueError, match="excitation.u_amplitude_m_s"):
        ExcitationParams(u_amplitude_m_s=-0.1)
    with pytest.raises(ValueError, match="excitation.num_sines"):
        ExcitationParams(num_sines=20)  # 40 sines need 40 harmonics up to 1.2 Hz, only 24


# --- filter and regressor ---------------------------------------------------------------------


def test_state_variable_filter_matches_its_frequency_response():
    """After the transient, F[sin] and s F[sin] are the closed-form sinusoids.

    The only error is that of the linear interpolation between samples,
    at most (ω₀ dt)²/8 of the amplitude.
    """
    lam, w0, dt = 10.0, 3.0, 0.01
    tol = (w0 * dt) ** 2 / 8
    t = np.arange(0.0, 10.0, dt)
    y_f, dy_f = state_variable_filter(np.sin(w0 * t), dt, lam)
    response = lam**2 / (1j * w0 + lam) ** 2
    late = t > 5.0
    expected = np.abs(response) * np.sin(w0 * t + np.angle(response))
    expected_dot = np.abs(response) * w0 * np.cos(w0 * t + np.angle(response))
    np.testing.assert_allclose(y_f[late], expected[late], atol=tol)
    np.testing.assert_allclose(dy_f[late], expected_dot[late], atol=w0 * tol)
    assert np.max(np.abs(y_f[late] - expected[late])) > 1e-3 * tol  # not trivially exact
    # The derivative output is the derivative of the filtered signal.
    central = (y_f[2:] - y_f[:-2]) / (2 * dt)
    np.testing.assert_allclose(dy_f[1:-1][late[1:-1]], central[late[1:-1]], atol=2e-3)


def test_regressor_from_signals_is_martins_regressor():
    rng = np.random.default_rng(5)
    a = rng.normal(size=(7, 2))
    v = rng.normal(size=(7, 2))
    phi = regressor_from_signals(a, v, v[:, 1] ** 2, v[:, 0] * v[:, 1])
    for k in range(7):
        np.testing.assert_array_equal(phi[k], martins_regressor(a[k], v[k]))


# --- identification on the reduced plant ------------------------------------------------------


def test_simulate_martins_reproduces_the_reduced_plant(reduced_run):
    """The scipy simulation of the model and Drake's ReducedRobot agree (true χ: fit ≈ 100 %)."""
    predicted = simulate_martins(CHI_TEST, reduced_run.t, lambda s: reduced_run.excitation(s)[:2])
    np.testing.assert_allclose(predicted, reduced_run.v[:, :2], atol=1e-6)


def test_noise_free_identification_recovers_chi_within_2_percent(reduced_run):
    d = reduced_run
    result = identify_chi(d.t, d.v_ref[:, :2], d.v[:, :2])
    relative = np.abs(result.chi - CHI_TEST) / np.abs(CHI_TEST)
    assert np.all(relative < 0.02), relative
    # Noise-free, the only error is the linear interpolation of the samples.
    assert np.all(relative < 1e-4), relative
    assert result.condition_number < 10.0
    assert np.all(result.residual_rms < 1e-5)
    assert result.num_samples == np.count_nonzero(d.t >= 1.0)


def test_noisy_identification_recovers_chi_within_10_percent(reduced_run):
    d = reduced_run
    assert np.std(d.v_p_measured - d.v[:, :2], axis=0) == pytest.approx(NOISE_STD, rel=0.05)
    result = identify_chi(d.t, d.v_ref[:, :2], d.v_p_measured)
    relative = np.abs(result.chi - CHI_TEST) / np.abs(CHI_TEST)
    assert np.all(relative < 0.10), relative
    # The reported standard errors account for the error actually made.
    assert np.all(np.abs(result.chi - CHI_TEST) < 4.0 * result.std_errors)


def test_standard_errors_match_the_spread_over_noise_realizations(reduced_run):
    """Newey–West standard errors vs the Monte Carlo spread over 30 noise seeds."""
    d = reduced_run
    rng = np.random.default_rng(11)
    estimates, std_errors = [], []
    for _ in range(30):
        noisy = d.v[:, :2] + rng.standard_normal((d.t.size, 2)) * NOISE_STD
        result = identify_chi(d.t, d.v_ref[:, :2], noisy)
        estimates.append(result.chi)
        std_errors.append(result.std_errors)
    spread = np.std(estimates, axis=0, ddof=1)
    ratio = np.mean(std_errors, axis=0) / spread
    assert np.all((ratio > 0.6) & (ratio < 1.8)), ratio
    # Noise in the regressors biases least squares towards zero (errors in
    # variables) by about var(filtered noise)/var(filtered signal), ~1e-3 here:
    # the mean is within its sampling error plus 0.5 % of χ.
    bias = np.mean(estimates, axis=0) - CHI_TEST
    assert np.all(np.abs(bias) < 3.0 * spread / np.sqrt(30) + 5e-3 * np.abs(CHI_TEST)), bias


def test_validate_fit_scores_the_true_and_a_wrong_chi(reduced_run):
    true_fit = validate_fit(CHI_TEST, reduced_run)
    # Only the measurement noise separates model and data: fit = 1 − σ/std(y).
    expected = 100 * (1 - np.array(NOISE_STD) / np.std(reduced_run.v[:, :2], axis=0))
    assert true_fit.fit_u_percent == pytest.approx(expected[0], abs=0.3)
    assert true_fit.fit_w_percent == pytest.approx(expected[1], abs=0.3)
    wrong = validate_fit(CHI_TEST * np.array([2.0, 2.0, 1.0, 1.3, 1.0, 1.3]), reduced_run)
    assert wrong.fit_u_percent < true_fit.fit_u_percent - 10
    assert wrong.fit_w_percent < true_fit.fit_w_percent - 10
    assert fit_percent([1.0, 2.0, 3.0], [1.0, 2.0, 3.0]) == 100.0
    assert fit_percent([1.0, 2.0, 3.0], [2.0, 2.0, 2.0]) == pytest.approx(0.0)


# --- the committed χ of the multibody robot ---------------------------------------------------


def test_committed_chi_loads_and_predicts_a_fresh_multibody_run():
    path = chi_identified_path(PIONEER)
    chi = load_chi_file(path)
    assert chi.shape == (6,)
    assert chi[0] > 0 and chi[1] > 0
    np.testing.assert_array_equal(chi, PIONEER.reference_chi())  # the robot's χ
    meta = yaml.safe_load(path.read_text(encoding="utf-8"))
    assert meta["method"] == METHOD
    assert meta["duration"] > 0 and isinstance(meta["seed"], int)
    assert meta["fit_u_percent"] > MIN_FIT_U_PERCENT
    assert meta["fit_w_percent"] > MIN_FIT_W_PERCENT
    assert isinstance(meta["date"], str)
    ReducedPlantParams(chi=str(path))  # the plant accepts the file

    # The multibody plant it was identified on (1 ms steps, default_plant_config).
    plant = multibody_params(plant_config=default_plant_config())
    validation = run_excitation(PIONEER, plant, 20.0, seed=3)
    metrics = validate_fit(chi, validation)
    assert metrics.fit_u_percent > MIN_FIT_U_PERCENT
    assert metrics.fit_w_percent > MIN_FIT_W_PERCENT


# --- bad input --------------------------------------------------------------------------------


def test_bad_input_raises_errors_naming_the_argument():
    t = np.arange(0.0, 20.0, 0.01)
    v_ref = excitation_signal(t, 0, robot=PIONEER)[:, :2]
    v = simulate_martins(CHI_TEST, t, lambda s: excitation_signal(s, 0, robot=PIONEER)[:2])
    with pytest.raises(ValueError, match="v_p must have one row per sample of t"):
        identify_chi(t, v_ref, v[:-1])
    with pytest.raises(ValueError, match="v_ref_p must have one row per sample of t"):
        identify_chi(t[:-1], v_ref, v[:-1])
    with pytest.raises(ValueError, match=r"v_p must have shape \(N, 2\)"):
        identify_chi(t, v_ref, v[:, 0])
    with pytest.raises(ValueError, match="t: too short"):
        identify_chi(t[:105], v_ref[:105], v[:105])
    with pytest.raises(ValueError, match="t must be strictly increasing"):
        identify_chi(t[::-1], v_ref, v)
    # A record without yaw motion cannot identify θ2, θ5, θ6 (nor θ3).
    no_turn = v.copy()
    no_turn[:, 1] = 0.0
    with pytest.raises(ValueError, match="rank-deficient"):
        identify_chi(t, v_ref * [1.0, 0.0], no_turn)
    with pytest.raises(ValueError, match="filter_bandwidth_rad_s"):
        identify_chi(t, v_ref, v, filter_bandwidth_rad_s=0.0)
    with pytest.raises(ValueError, match="noise_std"):
        run_excitation(PIONEER, "reduced", 1.0, seed=0, noise_std=(0.01, -1.0))


def test_an_unknown_plant_name_raises_an_error_naming_the_plant():
    with pytest.raises(ValueError, match="robot.plant"):
        run_excitation(PIONEER, "wheelbarrow", 1.0, seed=0)
