"""Target motion: paths, speed ramp, velocities against finite differences."""

import numpy as np
import pytest

from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.scenarios.target_motion import (
    TargetMotion,
    TargetParams,
    Waypoint,
    marker_positions,
    max_acceleration_mps2,
    target_state,
)


@pytest.mark.parametrize("path,turn", [("line", 0.0), ("arc", 0.2), ("arc", -0.3), ("static", 0)])
def test_velocity_is_the_derivative_of_the_pose(path, turn):
    params = TargetParams(
        initial_pose=[1.0, -0.5, 0.3],
        path=path,
        speed_mps=0.2,
        turn_rate_radps=turn,
        start_time_s=1.0,
        accel_mps2=0.1,
    )
    h = 1e-6
    for t in (0.5, 1.5, 2.9, 3.1, 10.0):
        _, vel = target_state(t, params)
        plus, _ = target_state(t + h, params)
        minus, _ = target_state(t - h, params)
        np.testing.assert_allclose((plus - minus) / (2 * h), vel, atol=1e-7)


def test_speed_profile_ramps_then_cruises():
    params = TargetParams(initial_pose=[0, 0, 0], speed_mps=0.2, accel_mps2=0.1, start_time_s=2)
    assert np.linalg.norm(target_state(1.9, params)[1]) == 0.0
    assert np.linalg.norm(target_state(3.0, params)[1][:2]) == pytest.approx(0.1)
    assert np.linalg.norm(target_state(10.0, params)[1][:2]) == pytest.approx(0.2)
    # Distance after 10 s: the ramp (2 s, 0.2 m) plus 6 s at 0.2 m/s.
    assert target_state(10.0, params)[0][0] == pytest.approx(0.2 + 1.2)


def test_arc_has_constant_curvature():
    params = TargetParams(initial_pose=[0, 0, 0], path="arc", speed_mps=0.2, turn_rate_radps=0.1)
    radius = 0.2 / 0.1
    for t in (5.0, 20.0, 40.0):
        pose, _ = target_state(t, params)
        # Circle of radius 2 m centred at (0, 2).
        assert np.hypot(pose[0], pose[1] - radius) == pytest.approx(radius, rel=1e-12)


def test_arc_with_a_turn_angle_is_a_corner():
    params = TargetParams(
        initial_pose=[0, 0, 0],
        path="arc",
        speed_mps=0.2,
        turn_rate_radps=0.1,
        accel_mps2=10.0,
        turn_angle_rad=np.pi / 2,
    )
    radius = 2.0
    t_turn = (np.pi / 2) * radius / 0.2  # arc length of a quarter circle at 0.2 m/s
    pose, vel = target_state(t_turn + 10.0, params)
    # After the quarter circle ending at (2, 2) it drives straight along +y for 10 s.
    np.testing.assert_allclose(pose, [radius, radius + 2.0, np.pi / 2], atol=2e-3)
    np.testing.assert_allclose(vel, [0.0, 0.2, 0.0], atol=1e-12)
    h = 1e-6
    for t in (t_turn - 1.0, t_turn + 1.0):
        plus, _ = target_state(t + h, params)
        minus, _ = target_state(t - h, params)
        np.testing.assert_allclose((plus - minus) / (2 * h), target_state(t, params)[1], atol=1e-7)


def test_system_outputs_match_functions():
    params = TargetParams(initial_pose=[2.0, 1.0, 0.5], mast_height_m=0.4, speed_mps=0.1)
    system = TargetMotion(params)
    context = system.CreateDefaultContext()
    context.SetTime(7.0)
    pose, vel = target_state(7.0, params)
    np.testing.assert_allclose(
        system.GetOutputPort("target_positions").Eval(context), [*pose, 0.4]
    )
    p_WM = system.GetOutputPort("p_WM").Eval(context).reshape(2, 3)
    np.testing.assert_allclose(p_WM, marker_positions(pose, 0.4))
    np.testing.assert_allclose(p_WM[0] - p_WM[1], [0, 0, MARKER_SEPARATION_M])
    np.testing.assert_allclose(system.GetOutputPort("v_W").Eval(context), [vel[0], vel[1], 0])


@pytest.mark.parametrize(
    "kwargs,field",
    [
        ({"path": "zigzag"}, "target.path"),
        ({"speed_mps": -0.1}, "target.speed_mps"),
        ({"initial_pose": [0, 0]}, "target.initial_pose"),
        ({"mast_height_m": 0.0}, "target.mast_height_m"),
        ({"turn_angle_rad": -1.0}, "target.turn_angle_rad"),
    ],
)
def test_bad_target_parameters_are_named(kwargs, field):
    with pytest.raises(ValueError, match=field):
        TargetParams(**kwargs)


def _square_with_stop_reversal_and_jump() -> TargetParams:
    """From (1, 2) heading +y (ψ0 = π/2) at t0 = 1 s: 0.6 m ahead at 0.3 m/s (2 s), a 1.5 s
    stop, back 0.3 m at 0.1 m/s (3 s: a reversal), a jump 1 m to the left, then 0.5 m
    ahead at 0.25 m/s (2 s). Waypoints are in the initial frame (x ahead, y left)."""
    return TargetParams(
        initial_pose=[1.0, 2.0, np.pi / 2],
        path="waypoints",
        start_time_s=1.0,
        waypoints=[
            Waypoint(x=0.6, y=0.0, speed_mps=0.3, wait_s=1.5),
            Waypoint(x=0.3, y=0.0, speed_mps=0.1),
            Waypoint(x=0.3, y=1.0, jump=True),
            Waypoint(x=0.8, y=1.0, speed_mps=0.25),
        ],
    )


@pytest.mark.parametrize(
    ("t", "xy", "velocity", "psi"),
    [
        (0.5, (1.0, 2.0), (0.0, 0.0), np.pi / 2),  # before the start
        (2.0, (1.0, 2.3), (0.0, 0.3), np.pi / 2),  # 1 s at 0.3 m/s along +y of W
        (3.5, (1.0, 2.6), (0.0, 0.0), np.pi / 2),  # at the first point, stopped
        (5.5, (1.0, 2.5), (0.0, -0.1), -np.pi / 2),  # reversing: 1 s at 0.1 m/s
        (7.6, (0.0, 2.325), (0.0, 0.25), np.pi / 2),  # jumped at 7.5 s, then 0.1 s on
        (8.5, (0.0, 2.55), (0.0, 0.25), np.pi / 2),
        (20.0, (0.0, 2.8), (0.0, 0.0), np.pi / 2),  # after the last point: stays
    ],
)
def test_waypoint_path_positions_and_speeds(t, xy, velocity, psi):
    pose, vel = target_state(t, _square_with_stop_reversal_and_jump())
    np.testing.assert_allclose(pose[:2], xy, atol=1e-12)
    np.testing.assert_allclose(vel[:2], velocity, atol=1e-12)
    assert vel[2] == 0.0
    assert np.cos(pose[2] - psi) == pytest.approx(1.0, abs=1e-12)


def test_waypoint_velocity_is_the_derivative_of_the_pose_between_events():
    params = _square_with_stop_reversal_and_jump()
    h = 1e-6
    for t in (1.7, 3.4, 4.9, 6.0, 8.0, 12.0):
        _, vel = target_state(t, params)
        plus, _ = target_state(t + h, params)
        minus, _ = target_state(t - h, params)
        np.testing.assert_allclose((plus[:2] - minus[:2]) / (2 * h), vel[:2], atol=1e-7)


def test_waypoints_load_from_an_override_and_are_validated_by_name():
    from mmvs_drake.scenarios.scenario import load_scenario

    s = load_scenario(
        "experiment2",
        [
            "target.path=waypoints",
            "target.waypoints=[{x: 1.0, y: 0.5, wait_s: 2.0}, {x: 0, y: 0, jump: true}]",
        ],
    )
    assert s.target.waypoints == [
        Waypoint(x=1.0, y=0.5, speed_mps=0.15, wait_s=2.0),
        Waypoint(x=0.0, y=0.0, jump=True),
    ]
    with pytest.raises(ValueError, match=r"target.waypoints\[0\].speed_mps"):
        TargetParams(path="waypoints", waypoints=[Waypoint(speed_mps=0.0)])
    with pytest.raises(ValueError, match=r"target.waypoints\[1\].wait_s"):
        TargetParams(waypoints=[Waypoint(), Waypoint(wait_s=-1.0)])


def test_the_models_largest_acceleration_is_the_ramps_or_the_arcs():
    """max |a| over a path, by finite differences of its velocity, against
    max_acceleration_mps2: the ramp's 0.1 m/s² on a line, with the centripetal v ω at the
    ramp's end on an arc."""
    for params, expected in [
        (TargetParams(path="line", speed_mps=0.3, accel_mps2=0.1, start_time_s=1.0), 0.1),
        (
            TargetParams(path="arc", speed_mps=0.15, turn_rate_radps=0.03, accel_mps2=0.1),
            np.hypot(0.1, 0.0045),
        ),
        (
            TargetParams(path="arc", speed_mps=0.8, turn_rate_radps=0.5, accel_mps2=0.1),
            np.hypot(0.1, 0.4),
        ),
    ]:
        t = np.arange(0.0, 20.0, 1e-3)
        v = np.array([target_state(tk, params)[1][:2] for tk in t])
        accel = np.linalg.norm(np.diff(v, axis=0), axis=1) / 1e-3
        assert max_acceleration_mps2(params) == pytest.approx(expected)
        assert np.max(accel) == pytest.approx(expected, rel=1e-2)
