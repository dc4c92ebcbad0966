"""Experiments I and II end to end: the paper's bounds on the whole diagram of Fig. 3.

Default multibody plant, geometric camera with its default noise, α-β
estimates (no ground truth in the loop); then the same bounds with the
reduced plant and with the rendered camera, the obstacle-avoidance ablation,
and the benefit of adaptive compensation on a faster target.
"""

import functools

import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.experiments.compare import compare_controllers
from mmvs_drake.experiments.run import RunSpec, run_scenario
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario

VELOCITY_LIMITS = robot_limits(PIONEER).velocity

FINAL_ERROR_BOUND_PX = {"experiment1": 5.0, "experiment2": 4.0}


@functools.cache
def _run(name: str, *overrides: str):
    return run_scenario(load_scenario(name, list(overrides)), None, figures=False, replay=False)


def _check_paper_bounds(name: str, result) -> None:
    m, s = result.metrics, result.signals
    assert m["final_max_abs_feature_error_px"] < FINAL_ERROR_BOUND_PX[name], m
    # Every command within the robot's limits, v_c and v_ref alike.
    assert np.all(np.max(np.abs(s["v_ref"]), axis=0) <= VELOCITY_LIMITS), m["max_abs_v_ref"]
    assert np.all(np.max(np.abs(s["v_c"]), axis=0) <= VELOCITY_LIMITS), m["max_abs_v_c"]
    # The markers stay in view (the controller never had to stop).
    assert np.mean(s["xi_valid"][s["t"] > 0.05]) == 1.0
    # The feature error does decrease: the first second's error is far larger.
    first = np.nanmax(np.abs(s["xi_d"] - s["xi"])[(s["t"] > 0.05) & (s["t"] < 1.0)])
    # The metrics' error on the camera's features is the error of the features it used.
    np.testing.assert_array_equal(s["features"][:, [0, 1, 3]], s["xi"])
    assert first > 5 * m["final_max_abs_feature_error_px"]
    if name == "experiment2":
        assert m["min_obstacle_clearance_m"] > 0.1, m["min_obstacle_clearance_m"]
        assert m["chi_hat_rel_change_last5s"] < 0.01, m["chi_hat_rel_change_last5s"]


@pytest.mark.slow
@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
@pytest.mark.parametrize("plant", ["multibody", "reduced"])
def test_paper_bounds_hold(name, plant):
    result = _run(name, f"robot.plant={plant}")
    _check_paper_bounds(name, result)
    m = result.metrics
    # Smooth commands at the default 0.5 px (docs/paper.md#noise-tradeoff): v_ref[u]
    # chatters by less than 5 mm/s about its 1 s mean, its rate never at its limit.
    assert m["chatter_v_ref"][0] <= 0.005, m["chatter_v_ref"]
    assert m["v_ref_rate_at_limit_fraction"][0] <= 0.01, m["v_ref_rate_at_limit_fraction"]
    if (name, plant) == ("experiment2", "multibody"):
        # The true error no worse than the paper's loop's 1.83 px by more than 0.3 px.
        assert m["true_final_max_abs_feature_error_px"] <= 1.83 + 0.3, m


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.parametrize(
    "noise_px, bound_px, chatter_v_ref, chatter_v",
    [(2.0, 2.5, 0.02, 0.01), (5.0, 4.0, 0.05, 0.02)],
)
def test_experiment2_stays_accurate_and_smooth_under_camera_noise(
    noise_px, bound_px, chatter_v_ref, chatter_v
):
    """Experiment II, multibody, 60 s, at 2 and 5 px of noise (issues 20 and 25): the true
    final error within 2.5 and 4 px (the paper's loop: 3.46, 11.0 px), v_ref[u] and the
    measured u smooth, v_ref's rate off its limit, χ̂ off the edges of its box."""
    m = _run("experiment2", f"camera.noise_std_px={noise_px}").metrics
    assert m["true_final_max_abs_feature_error_px"] <= bound_px, m
    assert m["chatter_v_ref"][0] <= chatter_v_ref, m["chatter_v_ref"]
    assert m["chatter_v"][0] <= chatter_v, m["chatter_v"]
    assert m["v_ref_rate_at_limit_fraction"][0] <= 0.01, m["v_ref_rate_at_limit_fraction"]
    s = load_scenario("experiment2").controller.config.adaptive
    chi = np.asarray(m["chi_hat_final"])
    width = np.asarray(s.chi_max) - np.asarray(s.chi_min)
    assert np.all(chi > np.asarray(s.chi_min) + 0.01 * width), chi
    assert np.all(chi < np.asarray(s.chi_max) - 0.01 * width), chi


@pytest.mark.slow
@pytest.mark.render
@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_rendered_images_drive_the_loop_as_the_geometric_camera_does(name):
    """The first 8 s with rendered images: the loop converges as with the geometric camera."""
    rendered = _run(name, "camera.model=rendered", "duration_s=8")
    geometric = _run(name, "duration_s=8")
    r, g = rendered.signals, geometric.signals
    assert np.mean(r["xi_valid"][r["t"] > 0.05]) == 1.0
    error_r = np.abs(r["xi_d"] - r["xi"])
    error_g = np.abs(g["xi_d"] - g["xi"])
    late = r["t"] > 7.5
    # The same closed loop: the error trajectories stay within a few pixels of each other,
    assert np.nanmax(np.abs(error_r - error_g)[r["t"] > 0.05]) < 6.0
    # and the error falls as eq. (13) says: with K = 0.12 /s on ξ/f its time constant is
    # about 8 s (docs/paper.md#normalized-gains), so after 8 s it is well under half.
    first = np.nanmax(error_r[(r["t"] > 0.05) & (r["t"] < 1.0)])
    assert np.nanmax(error_r[late]) < 0.5 * first


@pytest.mark.slow
@pytest.mark.long
@pytest.mark.render
@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_paper_bounds_hold_with_rendered_images(name):
    result = _run(name, "camera.model=rendered")
    _check_paper_bounds(name, result)
    # The detector saw what the geometry says: compare with the geometric run's features.
    geometric = _run(name, "robot.plant=multibody")
    assert (
        abs(
            result.metrics["final_max_abs_feature_error_px"]
            - geometric.metrics["final_max_abs_feature_error_px"]
        )
        < 3.0
    )


@pytest.mark.slow
def test_experiment2_velocity_estimate_follows_the_target():
    s = _run("experiment2", "robot.plant=multibody").signals
    late = s["t"] > 5.0
    err = np.linalg.norm(s["target_v_hat"][late, :2] - s["target_v"][late, :2], axis=1)
    assert np.sqrt(np.mean(err**2)) < 0.03  # m/s, for a 0.15 m/s target seen through noise


@pytest.mark.long
def test_without_obstacle_avoidance_the_platform_hits_the_obstacle():
    """Without the paper's avoidance the platform drives into the obstacle, unless the
    station's safety filter is on beneath it (docs/paper.md#safety-filter)."""
    off = "controller.kinematic.use_obstacle_avoidance=false"
    result = _run("experiment2", off, "safety_filter.enabled=false")
    assert result.metrics["min_obstacle_clearance_m"] < 0.05
    filtered = _run("experiment2", off).metrics
    assert filtered["min_obstacle_clearance_m"] > 0.05 and filtered["safety_active_fraction"] > 0
    with_avoidance = _run("experiment2", "robot.plant=multibody")
    # The laser saw the obstacle, and avoidance happened in the middle of the run.
    s = with_avoidance.signals
    active = s["t"][np.abs(s["obstacle_v"][:, 1]) > 0.05]
    assert active.size and 5.0 < active[0] < 20.0 and active[-1] < 35.0


@pytest.mark.slow
def test_adaptive_compensation_beats_no_compensation_on_a_faster_target():
    spec = RunSpec("experiment2", ["target.speed_mps=0.3"])
    rows, table = compare_controllers(spec, None, choices=["paper+adaptive", "paper+none"])
    adaptive = rows["paper+adaptive"]["rms_velocity_tracking_error"]
    none = rows["paper+none"]["rms_velocity_tracking_error"]
    assert adaptive <= 0.7 * none, table
    assert "paper+adaptive" in table and "paper+none" in table
