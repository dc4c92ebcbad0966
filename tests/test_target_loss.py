"""Target loss on the whole loop: the search re-acquires a target that left the view, or stops.

Experiment II (reduced plant, geometric camera) with a target faster than the
robot (1.2 m/s against the platform's 0.7 m/s) on a tight arc: a full circle
of radius 1.2 m (1 rad/s), or a quarter turn to the right (−1 rad/s). With the
fixed α-β gains (0.2653, 0.0408) both leave the image. (With the gains derived for
this target's 3.2 m/s² of manoeuvre, docs/paper.md#alpha-beta-noise, the estimate
follows it closely enough that the circle never leaves the image:
:func:`test_the_derived_gains_keep_the_circling_target_in_view`.) The kinematic
controller then searches with the virtual features of the α-β estimator's
prediction (``kinematic_controller.py``) for
``controller.kinematic.search_time_s`` and stops after it. The loggers are the
controller's own outputs (``searching``, ``stopped``, ``v_c``, ``xi_px``) and the
station's ``valid``, once per camera frame.
"""

import functools

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from mmvs_drake.experiments.diagram import add_controller
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.station import make_station

LIMITS = robot_limits(PIONEER).velocity
FAST_ARC = (
    "robot.plant=reduced",
    "target.path=arc",
    "target.speed_mps=1.2",
    "target.accel_mps2=3.0",
    "controller.noise_design.estimator_gains=fixed",
)
#: A full circle to the left, then straight on: lost near the end of the circle.
CIRCLE = (*FAST_ARC, "target.turn_rate_radps=1.0", "target.turn_angle_rad=6.28")
#: A quarter turn to the right: lost, and it outruns the robot.
QUARTER_RIGHT = (*FAST_ARC, "target.turn_rate_radps=-1.0", "target.turn_angle_rad=1.57")
CONTROLLER_LOGS = ("v_c", "xi_px", "searching", "stopped")


@functools.cache
def _run(duration_s: float, *overrides: str) -> dict[str, np.ndarray]:
    """Signals of Experiment II with ``overrides``, sampled once per frame."""
    scenario = load_scenario("experiment2", list(overrides))
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    s = station.scenario
    controller = add_controller(builder, station, s)
    period = station.timing.frame_period_s
    logs = {
        n: LogVectorOutput(controller.GetOutputPort(n), builder, period) for n in CONTROLLER_LOGS
    }
    logs["valid"] = LogVectorOutput(station.GetOutputPort("valid"), builder, period)
    simulator = Simulator(builder.Build())
    ApplySimulatorConfig(s.simulator_config, simulator)
    context = simulator.get_mutable_context()
    station.set_initial_state(context)
    simulator.Initialize()
    simulator.AdvanceTo(duration_s)
    out = {name: log.FindLog(context).data().T for name, log in logs.items()}
    out["t"] = logs["v_c"].FindLog(context).sample_times()
    out["valid"] = np.all(out["valid"] > 0.5, axis=1)
    out["error_px"] = np.max(np.abs(out["xi_px"] - np.asarray(s.xi_d_px)), axis=1)
    out["search_time_s"] = s.controller.config.kinematic.search_time_s
    return out


def _losses(signals) -> tuple[np.ndarray, np.ndarray]:
    """Times the features became invalid and valid again, after the first frame."""
    t, valid = signals["t"], signals["valid"]
    change = np.flatnonzero(np.diff(valid.astype(int))) + 1
    change = change[t[change] > 0.1]
    return t[change[~valid[change]]], t[change[valid[change]]]


def _assert_within_limits(signals) -> None:
    assert np.all(np.abs(signals["v_c"]) <= LIMITS * (1 + 1e-9)), np.max(
        np.abs(signals["v_c"]), axis=0
    )


@pytest.mark.slow
def test_a_target_that_left_the_view_is_searched_for_and_reacquired():
    s = _run(16.0, *CIRCLE)
    lost, found = _losses(s)
    assert len(lost) == 1 and len(found) == 1, (lost, found)
    t_lost, t_found = lost[0], found[0]
    # Measured: lost at 7.92 s, back in view at 8.48 s (0.56 s of search).
    assert 5.0 < t_lost < t_found <= t_lost + 2.0
    t = s["t"]
    searching = (t >= t_lost) & (t < t_found)
    np.testing.assert_array_equal(s["searching"][searching, 0], 1.0)
    np.testing.assert_array_equal(s["stopped"][t > 0.1, 0], 0.0)  # never stopped
    assert np.linalg.norm(s["v_c"][searching], axis=1).min() > 0.1  # it moves to search
    _assert_within_limits(s)
    # Tracked again: valid to the end, the error comes down from its value at re-acquisition
    # (302 px) to ≈ 84 px, the lag behind a target faster than the robot.
    assert np.all(s["valid"][t >= t_found])
    at_found = s["error_px"][np.searchsorted(t, t_found)]
    assert np.max(s["error_px"][t > t[-1] - 1.0]) < 0.5 * at_found
    assert np.all(s["searching"][t >= t_found, 0] == 0.0)


@pytest.mark.slow
def test_without_the_search_the_same_target_is_lost_for_good():
    s = _run(16.0, *CIRCLE, "controller.kinematic.search_time_s=0.0")
    lost, found = _losses(s)
    assert len(lost) == 1 and len(found) == 0, (lost, found)
    t = s["t"]
    np.testing.assert_array_equal(s["v_c"][t > lost[0]], 0.0)
    np.testing.assert_array_equal(s["stopped"][t > lost[0], 0], 1.0)
    np.testing.assert_array_equal(s["searching"][:, 0], 0.0)


@pytest.mark.slow
def test_the_search_times_out_and_the_robot_stops():
    s = _run(10.0, *QUARTER_RIGHT)
    lost, found = _losses(s)
    assert len(lost) == 1 and len(found) == 0, (lost, found)
    t, t_lost, search_s = s["t"], lost[0], s["search_time_s"]
    # Measured: lost at 4.76 s; searching 75 frames (to 7.72 s), stopped from 7.76 s.
    searching = (t >= t_lost) & (t < t_lost + search_s - 1e-6)
    after = t >= t_lost + search_s - 1e-6
    assert searching.sum() > 0 and after.sum() > 0
    np.testing.assert_array_equal(s["searching"][searching, 0], 1.0)
    np.testing.assert_array_equal(s["stopped"][searching, 0], 0.0)
    np.testing.assert_array_equal(s["v_c"][after], 0.0)
    np.testing.assert_array_equal(s["stopped"][after, 0], 1.0)
    np.testing.assert_array_equal(s["searching"][after, 0], 0.0)
    _assert_within_limits(s)


@pytest.mark.slow
def test_the_derived_gains_keep_the_circling_target_in_view():
    """The circle of the search tests with the derived α-β gains (α = 0.42, β = 0.11 for
    σ_w = 1.08 m/s² at 0.5 px, against the fixed 0.2653, 0.0408): never lost."""
    derived = tuple(o for o in CIRCLE if not o.startswith("controller.noise_design"))
    s = _run(16.0, *derived)
    lost, found = _losses(s)
    assert len(lost) == 0 and len(found) == 0, (lost, found)
    assert np.all(s["valid"][s["t"] > 0.1])
