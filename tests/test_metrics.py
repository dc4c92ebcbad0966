"""Metrics of a run against closed forms on synthetic signals."""

import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.experiments.metrics import (
    centred_moving_mean,
    chatter,
    chi_hat_relative_change,
    compute_metrics,
    final_max_abs_feature_error,
    footprint_clearance,
    moving_mean_samples,
    rate_at_limit_fraction,
    rms_velocity_tracking_error,
)
from mmvs_drake.robot.limits import robot_limits


def test_footprint_clearance_closed_form():
    a, b = PIONEER.description.footprint_half_extents_m
    q = np.zeros((4, 6))
    q[1, 2] = np.pi / 2  # rotated: the long side now faces +y
    q[2, :2] = [1.0, 1.0]
    centers = [(1.0, 0.0), (0.0, 1.0), (1.0 + a + 0.3, 1.0 + b + 0.4), (0.1, 0.0)]
    expected = [1.0 - a - 0.2, 1.0 - a - 0.2, 0.5 - 0.2, None]
    for k in range(3):
        got = footprint_clearance(q[k : k + 1], centers[k], 0.2, PIONEER)[0]
        assert got == pytest.approx(expected[k], abs=1e-12)
    # A centre inside the footprint is a collision (negative clearance).
    assert footprint_clearance(q[3:4], centers[3], 0.2, PIONEER)[0] < -0.2


def _features(xi: np.ndarray) -> np.ndarray:
    """[u1, v1, u2, v2] of ξ = [u1, v1, v2] (u2 = u1: a vertical mast)."""
    return np.column_stack([xi[:, 0], xi[:, 1], xi[:, 0], xi[:, 2]])


def _signals(n=301, T=30.0):
    t = np.linspace(0, T, n)
    xi_d = np.array([0.0, -60.0, 65.0])
    err = np.outer(np.exp(-0.2 * t), [100.0, -20.0, 5.0])
    chi = np.outer(1 + np.exp(-t), np.ones(6))
    v_c = np.zeros((n, 5))
    v = np.zeros((n, 5))
    v_c[:, 0] = 0.3
    v[:, 0] = 0.3 - 0.01
    v_c[:, 1] = 0.1
    v[:, 1] = 0.1 + 0.02
    return {
        "t": t,
        "xi_d": xi_d,
        "features": _features(xi_d[None, :] - err),
        "xi_valid": np.ones(n),
        "v_c": v_c,
        "v": v,
        "v_ref": v_c * 1.1,
        "chi_hat": chi,
        "obstacle_clearance": np.linspace(2.0, 0.5, n),
        "target_v": np.zeros((n, 3)),
        "target_v_hat": np.full((n, 3), 0.01),
        "arm_manipulability": np.full(n, 0.01),
    }


def test_metrics_match_their_definitions():
    s = _signals()
    t = s["t"]
    # max over the last 2 s of max_i |ξ̃_i| is the first feature at t = 28 s.
    assert final_max_abs_feature_error(s) == (pytest.approx(100 * np.exp(-0.2 * 28.0)), 21, 21)
    platform, per_channel = rms_velocity_tracking_error(s)
    assert platform == pytest.approx(np.hypot(0.01, 0.02))
    np.testing.assert_allclose(per_channel[:2], [0.01, 0.02])
    k = np.searchsorted(t, 25.0)
    expected_change = np.linalg.norm(s["chi_hat"][-1] - s["chi_hat"][k]) / np.linalg.norm(
        s["chi_hat"][-1]
    )
    assert chi_hat_relative_change(s) == pytest.approx(expected_change)
    m = compute_metrics(s, PIONEER)
    assert m["min_obstacle_clearance_m"] == pytest.approx(0.5)
    np.testing.assert_allclose(m["max_abs_v_ref"], [0.33, 0.11, 0, 0, 0])
    assert m["within_velocity_limits"] is True
    assert m["rms_target_velocity_error_mps"] == pytest.approx(np.sqrt(2) * 0.01)


def test_the_final_error_is_over_the_seen_samples_of_its_window():
    """Unseen samples in the last 2 s are left out and counted; NaN only if none was seen."""
    s = _signals()
    s["features"][-3:] = np.nan  # the last three of the 21 samples at t >= 28 s
    value, seen, samples = final_max_abs_feature_error(s)
    assert (value, seen, samples) == (pytest.approx(100 * np.exp(-0.2 * 28.0)), 18, 21)
    s["features"][-21] = np.nan  # t = 28 s unseen too: the max is at t = 28.1 s
    assert final_max_abs_feature_error(s)[0] == pytest.approx(100 * np.exp(-0.2 * 28.1))
    s["features"][-21:] = np.nan
    value, seen, samples = final_max_abs_feature_error(s)
    assert np.isnan(value) and (seen, samples) == (0, 21)


def test_the_true_error_is_reported_beside_the_measured_one():
    """features_true (noise-free) gives the true_… metrics; the measured ones keep the
    camera's noise; without features_true the true metrics are None."""
    s = _signals()
    assert compute_metrics(s, PIONEER)["true_final_max_abs_feature_error_px"] is None
    s["features_true"] = s["features"].copy()
    rng = np.random.default_rng(0)
    s["features"] = s["features"] + rng.normal(0.0, 2.0, s["features"].shape)
    m = compute_metrics(s, PIONEER)
    assert m["true_final_max_abs_feature_error_px"] == pytest.approx(100 * np.exp(-0.2 * 28.0))
    assert m["true_rms_feature_error_px"] < m["rms_feature_error_px"]
    err = s["xi_d"][None, :] - s["features_true"][:, [0, 1, 3]]
    assert m["true_rms_feature_error_px"] == pytest.approx(np.sqrt(np.mean(err**2)))


def test_commands_beyond_the_limits_are_flagged():
    s = _signals()
    s["v_ref"][10, 1] = 2.5  # |ω| > 2.4 rad/s
    assert compute_metrics(s, PIONEER)["within_velocity_limits"] is False


def test_a_controller_without_the_papers_signals_gets_the_metrics_of_the_truth():
    """Without v_c, χ̂, the target's estimate and the manipulability, their metrics are None
    and the others are as with them."""
    s = _signals()
    full = compute_metrics(s, PIONEER)
    for name in ("v_c", "chi_hat", "target_v_hat", "arm_manipulability"):
        del s[name]
    bare = compute_metrics(s, PIONEER)
    for key in ("max_abs_v_c", "chi_hat_final", "rms_velocity_tracking_error",
                "rms_target_velocity_error_mps", "final_arm_manipulability",
                "chatter_v_c"):  # fmt: skip
        assert bare[key] is None and full[key] is not None, key
    for key in ("final_max_abs_feature_error_px", "min_obstacle_clearance_m", "max_abs_v_ref"):
        assert bare[key] == full[key], key


def test_chatter_of_a_sinusoid_about_a_ramp_is_its_rms():
    """A sinusoid of amplitude A at 5 Hz (5 periods in the 25 samples of the 1 s window at
    25 Hz) about a ramp: its centred mean is the ramp exactly, its chatter A/√2 (to 1e-3: the
    measured 29.5 s are not a whole number of periods); a ramp alone has none. At 1.3 Hz the
    moving mean of N = 25 samples keeps the sinusoid times H = sin(π f N T)/(N sin(π f T)),
    so the chatter is |1 − H| A/√2."""
    t = np.arange(0, 60.0, 0.04)
    A = 0.03
    ramp = 0.1 + 0.004 * t
    x = np.column_stack([ramp + A * np.sin(2 * np.pi * 5.0 * t), ramp, ramp + A * np.sin(
        2 * np.pi * 1.3 * t)])  # fmt: skip
    assert moving_mean_samples(0.04) == 25 and moving_mean_samples(1 / 30) == 31
    np.testing.assert_allclose(centred_moving_mean(x[:, 1], 25)[12:-12], ramp[12:-12], atol=1e-12)
    got = chatter(t, x)
    assert got[0] == pytest.approx(A / np.sqrt(2), rel=1e-3)
    assert got[1] == pytest.approx(0.0, abs=1e-12)
    H = np.sin(np.pi * 1.3 * 25 * 0.04) / (25 * np.sin(np.pi * 1.3 * 0.04))
    assert got[2] == pytest.approx(abs(1 - H) * A / np.sqrt(2), rel=2e-3)


def test_chatter_is_over_t_from_30_s_or_the_second_half():
    """Chatter only in t < 30 s does not count in a 60 s run; a 20 s run is measured over its
    last 10 s; the edges, where the window does not fit, and NaN samples are left out."""
    t = np.arange(0, 60.0, 0.04)
    x = np.where(t < 29.0, np.sin(2 * np.pi * 5.0 * t), 0.0)
    assert chatter(t, x)[0] == pytest.approx(0.0, abs=1e-12)
    short = t < 20.0
    y = np.where(t[short] >= 10.0, 0.02 * np.sin(2 * np.pi * 5.0 * t[short]), 5.0)
    # Samples from 9.52 s on see the step at 10 s in their window: those up to 10.48 s
    # carry the step's part; from 10.5 s on the chatter is the sinusoid's.
    assert chatter(t[short][:-1], y[:-1])[0] > 0.02 / np.sqrt(2)
    late = np.where(t[short] >= 9.0, 0.02 * np.sin(2 * np.pi * 5.0 * t[short]), 5.0)
    assert chatter(t[short], late)[0] == pytest.approx(0.02 / np.sqrt(2), rel=2e-3)
    x[-200] = np.nan
    assert np.isfinite(chatter(t, x)[0])


def test_the_rate_at_the_limit_is_the_fraction_of_intervals_at_it():
    """A ramp at the limit for 1 s of a 10 s signal (within the 5 % tolerance), and one at
    90 % of it, which is not at the limit."""
    t = np.arange(0, 10.0 + 1e-9, 0.04)
    a = 5.0
    x = np.zeros((t.size, 2))
    x[:, 0] = a * np.clip(t - 2.0, 0.0, 1.0)
    x[:, 1] = 0.9 * a * np.clip(t - 2.0, 0.0, 1.0)
    got = rate_at_limit_fraction(t, x, [a, a])
    np.testing.assert_allclose(got, [25 / 250, 0.0])


def test_every_run_reports_chatter_per_channel():
    """compute_metrics: chatter of v_c, v_ref and v per channel, and the fraction of the run
    at the acceleration limit, of the signals given."""
    s = _signals(n=601, T=60.0)
    rng = np.random.default_rng(3)
    s["v_ref"] = s["v_ref"] + 0.01 * np.sin(2 * np.pi * 5.0 * s["t"])[:, None]
    s["v"] = s["v"] + rng.normal(0.0, 0.002, s["v"].shape)
    m = compute_metrics(s, PIONEER)
    t = s["t"]
    np.testing.assert_allclose(m["chatter_v_ref"], chatter(t, s["v_ref"]), rtol=1e-12)
    np.testing.assert_allclose(m["chatter_v"], chatter(t, s["v"]), rtol=1e-12)
    np.testing.assert_allclose(m["chatter_v_c"], np.zeros(5), atol=1e-12)
    assert m["chatter_v"][0] == pytest.approx(0.002, rel=0.2)  # white noise: about its std
    limits = robot_limits(PIONEER).acceleration
    np.testing.assert_allclose(
        m["v_ref_rate_at_limit_fraction"], rate_at_limit_fraction(t, s["v_ref"], limits)
    )
