"""The experiments on the other robots, end to end (multibody plant, geometric camera):
Experiment II on husky_ur5e and Experiment I on the omnidirectional mecanum_cyton, with
the bounds of the issue (docs/robots.md) and the fault catalogue's pass rule."""

import functools

import numpy as np
import pytest

from mmvs_drake.experiments.faults import FaultCase, judge
from mmvs_drake.experiments.run import run_scenario
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario


@functools.cache
def _run(name: str, robot: str, *overrides: str):
    scenario = load_scenario(name, list(overrides), robot=robot)
    return scenario, run_scenario(scenario, None, figures=False, replay=False)


def _check(result, robot: str, bound_px: float) -> None:
    m, s = result.metrics, result.signals
    assert m["final_max_abs_feature_error_px"] < bound_px, m
    limits = robot_limits(load_robot(robot)).velocity
    assert s["v_ref"].shape[1] == limits.size == s["v_c"].shape[1]
    assert np.all(np.max(np.abs(s["v_ref"]), axis=0) <= limits + 1e-12), m["max_abs_v_ref"]
    assert np.all(np.max(np.abs(s["v_c"]), axis=0) <= limits + 1e-12), m["max_abs_v_c"]
    assert np.mean(s["xi_valid"][s["t"] > 0.05]) == 1.0  # never lost, never stopped
    first = np.nanmax(np.abs(s["xi_d"] - s["xi"])[(s["t"] > 0.05) & (s["t"] < 1.0)])
    assert first > 5 * m["final_max_abs_feature_error_px"]


@pytest.mark.long
def test_experiment2_on_husky_ur5e():
    """Final max |ξ̃| < 4 px, clearance > 0.1 m, within the robot's limits, and the fault
    catalogue's pass rule (finite, within the limits, clear, χ̂ in its box, not stopped,
    final error ≤ 4 px) on the paper's Experiment II."""
    _, result = _run("experiment2", "husky_ur5e")
    scenario = result.experiment.scenario  # the robot's layer: q0 at its home pose
    assert scenario.robot.name == "husky_ur5e" and len(scenario.q0) == 9
    _check(result, "husky_ur5e", 4.0)
    assert result.metrics["robot"] == "husky_ur5e"
    assert result.metrics["min_obstacle_clearance_m"] > 0.1
    verdict = judge(result.signals, scenario, FaultCase(name="nominal"), 4.0)
    assert verdict["passed"], verdict


@pytest.mark.slow
def test_experiment1_on_the_omnidirectional_robot():
    """< 5 px from the robot's own home pose (the scenario's q0 is the Cyton's on the
    Pioneer); the lateral channel is used and bounded."""
    scenario, result = _run("experiment1", "mecanum_cyton")
    assert scenario.robot.name == "mecanum_cyton"
    _check(result, "mecanum_cyton", 5.0)
    v_y = result.signals["v_c"][:, 1]
    assert 1e-3 < np.max(np.abs(v_y)) <= robot_limits(load_robot("mecanum_cyton")).velocity[1]
    chi = result.signals["chi_hat"]
    assert chi.shape[1] == 11 and np.all(np.isfinite(chi))


@pytest.mark.long
@pytest.mark.parametrize("plant", ["multibody", "reduced"])
def test_experiment2_on_the_stretch_from_its_vendors_urdf(plant):
    """stretch_se3 (docs/robots.md#stretch_se3): the true final error within the paper's
    4 px on both plants, clear of the obstacle, within its limits, χ̂ in its box."""
    scenario, result = _run("experiment2", "stretch_se3", f"robot.plant={plant}")
    m = result.metrics
    assert m["true_final_max_abs_feature_error_px"] < 4.0, m
    assert m["final_max_abs_feature_error_px"] < 4.0, m
    assert m["min_obstacle_clearance_m"] > 0.1
    limits = robot_limits(load_robot("stretch_se3")).velocity
    assert np.all(np.max(np.abs(result.signals["v_ref"]), axis=0) <= limits + 1e-12)
    adaptive = scenario.controller.config.adaptive
    chi = result.signals["chi_hat"][-1]
    assert np.all(chi >= np.array(adaptive.chi_min)) and np.all(chi <= np.array(adaptive.chi_max))
