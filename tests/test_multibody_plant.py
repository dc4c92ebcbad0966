"""Tests of the multibody robot: servo and tire laws, step responses, slip, gravity, outputs."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from oracles.drive import (
    anti_windup_step,
    drive_generalized_force,
    drive_step,
    joint_stop_torques,
    lateral_velocity,
    pi_efforts,
    resistance_efforts,
    stalled_joints,
)
from paper_robot import PIONEER, multibody_params
from pydrake.common.yaml import yaml_load_typed
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlantConfig
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.robot.description import unicycle_velocity
from mmvs_drake.robot.limits import joint_rate_clamp, robot_limits
from mmvs_drake.robot.models import add_floor
from mmvs_drake.robot.multibody_plant import (
    DriveLaw,
    add_multibody_robot,
    effort_envelope,
    lateral_velocities,
)
from mmvs_drake.robot.plant_params import (
    MultibodyRobotParams,
    ServoParams,
    TireParams,
    default_plant_config,
)
from mmvs_drake.robot.plants import RobotConfig
from mmvs_drake.scenarios.scenario import load_scenario

#: The arm near its manipulability optimum, where the servo gains were designed.
Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.6155, -1.2310])

LIMITS = robot_limits(PIONEER)
ROBOT = PIONEER
#: The robot's servos and tires, every value its description's.
SERVO = ROBOT.description.plants.multibody.servo
TIRES = ROBOT.description.plants.multibody.tires
#: The robot's multibody plant at 1 ms steps (``default_plant_config``; the robot's own
#: step is 2 ms), the step the figures below were measured at.
ONE_MS = multibody_params(plant_config=default_plant_config())


def nonholonomic_map(q):
    """N(q) of the differential robot: ``v_plant = N(q) v``."""
    return ROBOT.platform_map(q)


# ----------------------------------------------------------------------------------
# Functional core
# ----------------------------------------------------------------------------------


def test_unicycle_velocity_and_lateral_velocity_rotate_the_world_velocity_into_P():
    rng = np.random.default_rng(1)
    for _ in range(20):
        psi = rng.uniform(-4, 4)
        u, v_lat, w = rng.normal(size=3)
        theta_dot = rng.normal(size=3)
        q = np.array([rng.normal(), rng.normal(), psi, 0.1, 0.2, 0.3])
        # World velocity of P's origin for forward speed u and side slip v_lat.
        xy_dot = u * np.array([np.cos(psi), np.sin(psi)]) + v_lat * np.array(
            [-np.sin(psi), np.cos(psi)]
        )
        v_plant = np.concatenate([xy_dot, [w], theta_dot])
        np.testing.assert_allclose(
            unicycle_velocity(q, v_plant), np.concatenate([[u, w], theta_dot]), atol=1e-12
        )
        assert lateral_velocity(q, v_plant) == pytest.approx(v_lat, abs=1e-12)
        np.testing.assert_allclose(lateral_velocities(q[None], v_plant[None]), [v_lat], atol=1e-12)


def test_generalized_force_delivers_the_power_of_the_efforts_in_P():
    """F·v_plant = F_u·u + F_lat·v_lat + τ_z·ω + Σ τ_i θ̇_i (the map is the transpose of N)."""
    rng = np.random.default_rng(2)
    tires = TIRES
    for _ in range(20):
        q = np.concatenate([rng.normal(size=2), [rng.uniform(-4, 4)], rng.normal(size=3)])
        v_plant = rng.normal(size=6) * 0.3
        effort = rng.normal(size=5)
        force = drive_generalized_force(q, v_plant, effort, tires)
        u = unicycle_velocity(q, v_plant)[0]
        v_lat = lateral_velocity(q, v_plant)
        f_res, t_res = resistance_efforts(u, v_plant[2], tires)
        power = (
            (effort[0] + f_res) * u
            + (-tires.c_lat * v_lat) * v_lat
            + (effort[1] + t_res) * v_plant[2]
            + effort[2:] @ v_plant[3:]
        )
        assert force @ v_plant == pytest.approx(power, rel=1e-12, abs=1e-12)
        # Without side slip the force seen through N(q) is the efforts in P.
        v_no_slip = nonholonomic_map(q) @ unicycle_velocity(q, v_plant)
        force = drive_generalized_force(q, v_no_slip, effort, tires)
        f_res, t_res = resistance_efforts(u, v_plant[2], tires)
        np.testing.assert_allclose(
            nonholonomic_map(q).T @ force,
            [effort[0] + f_res, effort[1] + t_res, *effort[2:]],
            atol=1e-12,
        )


def test_resistance_is_viscous_plus_smoothed_coulomb():
    tires = TIRES
    f, t = resistance_efforts(0.5, -1.0, tires)
    assert f == pytest.approx(-(2.0 * 0.5 + 2.0 * math.tanh(0.5 / 0.01)), rel=1e-12)
    assert t == pytest.approx(-(0.5 * -1.0 + 1.0 * math.tanh(-1.0 / 0.02)), rel=1e-12)
    assert resistance_efforts(0.0, 0.0, tires) == (0.0, 0.0)


def test_anti_windup_freezes_only_channels_saturated_in_the_direction_of_the_error():
    z = np.array([0.1, 0.2, 0.3, 0.4, 0.5])
    error = np.array([1.0, -1.0, 1.0, -1.0, 1.0])
    limits = np.ones(5)
    raw = np.array([2.0, -2.0, -2.0, 2.0, 0.5])  # out, out, out (error pulls in), in, inside
    z_next = anti_windup_step(z, error, raw, limits, 0.01)
    np.testing.assert_allclose(z_next, [0.1, 0.2, 0.31, 0.39, 0.51])


def test_drive_law_equals_the_reference_functions():
    rng = np.random.default_rng(3)
    servo, tires = SERVO, TIRES
    dt = 1e-3
    law = DriveLaw(servo, tires, dt, joint_stop=(4000.0, 2.0), robot=ROBOT)
    n_saturated = n_clamped = n_stalled = n_stopped = 0
    for _ in range(200):
        x, v_ref, z = _random_drive_point(rng)
        force, z_next, law_effort, stalled = drive_step(law, v_ref, x, z)
        v = unicycle_velocity(x[:6], x[6:])
        r = v_ref.copy()
        r[2:] = joint_rate_clamp(
            x[3:6],
            v_ref[2:],
            LIMITS.joint_lower_rad,
            LIMITS.joint_upper_rad,
            servo.joint_limit_gain,
        )
        n_clamped += int(np.sum(r != v_ref))
        lower, upper = effort_envelope(v, LIMITS.effort, LIMITS.no_load_speed)
        effort, raw = pi_efforts(
            r, v, z, servo.kp(), servo.ki(), servo.setpoint_weight, upper, lower
        )
        n_saturated += int(np.sum((raw > upper) | (raw < lower)))
        np.testing.assert_allclose(law_effort, effort, rtol=1e-12, atol=1e-12)
        expected_force = drive_generalized_force(x[:6], x[6:], effort, tires)
        stops = joint_stop_torques(
            x[3:6], x[9:12], LIMITS.joint_lower_rad, LIMITS.joint_upper_rad, 4000.0, 2.0
        )
        n_stopped += int(np.sum(stops != 0))
        expected_force[3:] += stops
        np.testing.assert_allclose(force, expected_force, rtol=1e-12, atol=1e-9)
        np.testing.assert_allclose(
            z_next, anti_windup_step(z, r - v, raw, upper, dt, lower), rtol=1e-12, atol=1e-15
        )
        expected = stalled_joints(effort[2:], raw[2:], v[2:], LIMITS.no_load_speed[2:])
        np.testing.assert_array_equal(stalled, expected)
        n_stalled += int(np.sum(expected))
    assert min(n_clamped, n_stalled, n_stopped) > 5 and n_saturated > 20  # every branch


def _random_drive_point(rng) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """A robot state (12), references (5) and integrators (5) that reach every branch."""
    x = np.concatenate(
        [rng.normal(size=2), [rng.uniform(-4, 4)], rng.normal(size=3), rng.normal(size=6)]
    )
    x[3:6] = rng.uniform(-2.7, 2.7, size=3)  # some past their position limits
    return x, rng.normal(size=5), rng.normal(size=5) * 0.2


def test_the_drive_block_evaluates_the_drive_law_in_cpp():
    """The drive's SymbolicVectorSystems agree with the numpy oracle everywhere."""
    params = ONE_MS
    builder = DiagramBuilder()
    robot = add_multibody_robot(builder, builder.AddSystem(SceneGraph()), params, ROBOT)
    drive = robot.drive
    law = DriveLaw(
        params.servo,
        params.tires,
        params.time_step_s,
        None,
        params.joint_stop_gains(),
        robot=ROBOT,
    )
    servos = drive.GetSubsystemByName("servos")
    context = drive.CreateDefaultContext()
    rng = np.random.default_rng(5)
    hold = params.servo.overload_hold_s
    n_stalled = n_overloaded = 0
    for _ in range(200):
        x, v_ref, z = _random_drive_point(rng)
        timers = rng.uniform(0.0, 2.0 * hold, size=3)
        drive.GetInputPort("v_ref").FixValue(context, v_ref)
        drive.GetInputPort("robot_state").FixValue(context, x)
        servo_context = servos.GetMyMutableContextFromRoot(context)
        servo_context.SetDiscreteState(np.concatenate([z, timers]))
        force, z_next, effort, stalled = drive_step(law, v_ref, x, z)
        np.testing.assert_allclose(
            drive.GetOutputPort("generalized_force").Eval(context), force, rtol=1e-12, atol=1e-9
        )
        np.testing.assert_allclose(
            drive.GetOutputPort("servo_effort").Eval(context), effort, rtol=1e-12, atol=1e-12
        )
        np.testing.assert_allclose(drive.GetOutputPort("q").Eval(context), x[:6])
        np.testing.assert_allclose(
            drive.GetOutputPort("v").Eval(context), unicycle_velocity(x[:6], x[6:]), rtol=1e-14
        )
        over = float(np.max(timers) > hold)
        assert drive.GetOutputPort("overloaded").Eval(context)[0] == over
        next_state = servos.EvalUniquePeriodicDiscreteUpdate(servo_context).value()
        np.testing.assert_allclose(next_state[:5], z_next, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(next_state[5:], np.where(stalled, timers + law.dt, 0.0))
        n_stalled += int(np.sum(stalled))
        n_overloaded += int(over)
    assert n_stalled > 5 and 20 < n_overloaded < 180


def test_pi_with_setpoint_weight():
    kp, ki, lim = np.full(5, 2.0), np.full(5, 10.0), np.full(5, 3.0)
    v_ref, v, z = np.full(5, 1.0), np.full(5, 0.25), np.full(5, 0.1)
    effort, raw = pi_efforts(v_ref, v, z, kp, ki, 0.5, lim)
    np.testing.assert_allclose(raw, 2.0 * (0.5 - 0.25) + 10.0 * 0.1)
    effort, raw = pi_efforts(10 * v_ref, v, z, kp, ki, 0.5, lim)
    np.testing.assert_allclose(effort, 3.0)


# ----------------------------------------------------------------------------------
# Parameters
# ----------------------------------------------------------------------------------


def test_non_positive_servo_gain_is_refused_naming_the_gain():
    with pytest.raises(ValueError, match=r"servo\.kp_platform must be positive definite"):
        ServoParams(kp_platform=[-1.0, 10.0])
    with pytest.raises(ValueError, match=r"servo\.kp_joints"):
        ServoParams(kp_joints=[1.0, 0.0, 1.0])
    params = MultibodyRobotParams()
    params.servo.kp_platform = [155.0, 0.0]  # as yaml_load_typed would set it, later
    with pytest.raises(ValueError, match=r"multibody\.servo\.kp_platform must be positive"):
        params.validate()
    # Sized by the robot: 2 platform channels, 3 joints for the paper's robot.
    sizes = (ROBOT.num_platform_v, ROBOT.num_arm_joints)
    short = multibody_params(servo=dataclasses.replace(SERVO, kp_joints=[1.0, 1.0]))
    with pytest.raises(ValueError, match=r"multibody\.servo\.kp_joints must have 3 entries"):
        short.validate("multibody", *sizes)
    with pytest.raises(ValueError, match=r"multibody\.servo\.kp_joints must have 3 entries"):
        short.require_complete("multibody", *sizes)
    long = multibody_params(joint_reflected_inertia_kgm2=[1e-3] * 4)
    with pytest.raises(ValueError, match=r"joint_reflected_inertia_kgm2 must have 3 entries"):
        long.validate("multibody", *sizes)
    with pytest.raises(ValueError, match=r"multibody\.plant_config\.time_step must be > 0"):
        MultibodyRobotParams(plant_config=MultibodyPlantConfig(time_step=0.0))
    with pytest.raises(ValueError, match=r"tires\.c_lat must be >= 0"):
        TireParams(c_lat=-5.0)
    with pytest.raises(ValueError, match=r"servo\.setpoint_weight must be <= 1"):
        ServoParams(setpoint_weight=1.5)
    with pytest.raises(
        ValueError, match=r"plant_config\.discrete_contact_approximation must be one of"
    ):
        MultibodyRobotParams(
            plant_config=MultibodyPlantConfig(discrete_contact_approximation="euler")
        )


def test_a_differential_platform_without_lateral_tire_force_is_refused():
    tires = dataclasses.replace(TIRES, c_lat=0.0)
    params = multibody_params(tires=tires)
    with pytest.raises(ValueError, match=r"robot\.plant\.tires\.c_lat must be > 0"):
        RobotConfig(ROBOT.name, params).validate(ROBOT)


def test_lateral_stiffness_too_high_for_the_step_is_refused():
    # c·h/m ≈ 3.8 at 1 ms
    params = dataclasses.replace(ONE_MS, tires=dataclasses.replace(TIRES, c_lat=5e4))
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(ValueError, match=r"multibody\.tires\.c_lat .* too stiff"):
        add_multibody_robot(builder, scene_graph, params, ROBOT)


def test_explicit_loops_are_well_inside_their_stability_limit_in_every_posture():
    """Servo and tire forces are explicit in the step: ρ(h M⁻¹ K) must stay < 1 (limit 2)."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = add_multibody_robot(builder, scene_graph, ONE_MS, ROBOT)
    params = robot.params
    plant = robot.plant
    context = plant.CreateDefaultContext()
    servo, tires, h = params.servo, params.tires, params.time_step_s
    lower = np.array([-2.6, -1.5, -2.2])
    upper = np.array([2.6, 1.8, 2.2])
    rng = np.random.default_rng(4)
    worst = 0.0
    for _ in range(300):
        q = np.concatenate([[0.0, 0.0, rng.uniform(-np.pi, np.pi)], rng.uniform(lower, upper)])
        plant.SetPositions(context, q)
        c, s = np.cos(q[2]), np.sin(q[2])
        R = np.array([[c, -s], [s, c]])
        K = np.zeros((6, 6))  # −∂(generalized force)/∂v_plant, Coulomb at its steepest
        k_u = (
            servo.kp_platform[0]
            + tires.rolling_viscous_u
            + tires.rolling_coulomb_u_N / tires.coulomb_speed_u
        )
        K[:2, :2] = R @ np.diag([k_u, tires.c_lat]) @ R.T
        K[2, 2] = (
            servo.kp_platform[1]
            + tires.scrub_viscous_w
            + tires.scrub_coulomb_w_Nm / tires.coulomb_speed_w
        )
        K[3:, 3:] = np.diag(servo.kp_joints)
        M = plant.CalcMassMatrix(context)
        worst = max(worst, float(np.max(np.abs(np.linalg.eigvals(h * np.linalg.solve(M, K))))))
    assert worst < 0.6


# ----------------------------------------------------------------------------------
# Simulations
# ----------------------------------------------------------------------------------


def _simulate(v_ref_source, duration_s, params=None, q0=Q0, add_scene=add_floor, preload=True):
    """Run the multibody robot; returns (t, x (N×12), v (N×5), effort (N×5), robot, context)."""
    params = params if params is not None else ONE_MS
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = add_multibody_robot(builder, scene_graph, params, ROBOT, add_scene)
    if isinstance(v_ref_source, PiecewisePolynomial):
        source = builder.AddSystem(TrajectorySource(v_ref_source))
        builder.Connect(source.get_output_port(), robot.drive.GetInputPort("v_ref"))
    else:
        builder.ExportInput(robot.drive.GetInputPort("v_ref"), "v_ref")
    period = params.time_step_s
    log_x = LogVectorOutput(robot.plant.get_state_output_port(robot.instance), builder, period)
    log_v = LogVectorOutput(robot.drive.GetOutputPort("v"), builder, period)
    log_e = LogVectorOutput(robot.drive.GetOutputPort("servo_effort"), builder, period)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    robot.set_state(context, q0, np.zeros(5), preload_servos=preload)
    if not isinstance(v_ref_source, PiecewisePolynomial):
        diagram.GetInputPort("v_ref").FixValue(context, np.asarray(v_ref_source, dtype=float))
    simulator.AdvanceTo(duration_s)
    t = log_x.FindLog(context).sample_times()
    return (
        t,
        log_x.FindLog(context).data().T,
        log_v.FindLog(context).data().T,
        log_e.FindLog(context).data().T,
        robot,
        context,
    )


def _step_metrics(t, y, target, band):
    """(overshoot as a fraction of the step, settling time into ±band·|target|)."""
    e = (y - target) / target
    overshoot = max(0.0, float(np.max(e)))
    outside = np.nonzero(np.abs(e) > band)[0]
    settling = float(t[outside[-1] + 1]) if outside.size else 0.0
    return overshoot, settling


# channel, step, band, max overshoot, max settling time (s), min settling time (s)
STEP_SPECS = [
    (0, 0.3, 0.02, 0.02, 1.0, 0.4),  # u: Pioneer-like, ≈ 0.7 s
    (0, -0.5, 0.02, 0.02, 1.0, 0.4),
    (1, 0.5, 0.02, 0.02, 0.7, 0.2),  # ω: ≈ 0.5 s
    (1, -1.0, 0.02, 0.02, 0.7, 0.2),
    (2, 0.5, 0.03, 0.03, 0.2, 0.03),  # joints: ≈ 0.1 s (3 %: gravity lag, see ServoParams)
    (3, 0.3, 0.03, 0.03, 0.2, 0.03),
    (3, -0.3, 0.03, 0.03, 0.2, 0.03),
    (4, 0.3, 0.03, 0.03, 0.2, 0.03),
    (4, -0.3, 0.03, 0.03, 0.2, 0.03),
]


@pytest.mark.parametrize(("channel", "step", "band", "max_over", "max_ts", "min_ts"), STEP_SPECS)
def test_servo_step_response(channel, step, band, max_over, max_ts, min_ts):
    v_ref = np.zeros(5)
    v_ref[channel] = step
    t, _, v, _, _, _ = _simulate(v_ref, 1.0)
    overshoot, settling = _step_metrics(t, v[:, channel], step, band)
    assert overshoot < max_over
    assert min_ts < settling < max_ts
    assert v[-1, channel] == pytest.approx(step, rel=band)


@pytest.mark.parametrize(("channel", "step", "a"), [(0, 0.4, 6.0), (1, 0.8, 10.0), (2, 0.5, 40.0)])
def test_linear_servo_loop_follows_the_designed_first_order_response(channel, step, a):
    """Without Coulomb friction (and no gravity change on θ1) v(t) = r (1 − e^{−a t})."""
    # The rest the robot's.
    tires = dataclasses.replace(TIRES, rolling_coulomb_u_N=0.0, scrub_coulomb_w_Nm=0.0)
    v_ref = np.zeros(5)
    v_ref[channel] = step
    t, _, v, _, _, _ = _simulate(v_ref, 1.0, dataclasses.replace(ONE_MS, tires=tires))
    expected = step * (1.0 - np.exp(-a * t))
    assert np.max(np.abs(v[:, channel] - expected)) < 0.03 * step


def test_anti_windup_keeps_a_saturated_reference_from_winding_up():
    # 2 s of a reference far beyond the limit (the envelope saturates the effort),
    # then 0.3 m/s: without anti-windup the integrator would hold u up for seconds.
    profile = PiecewisePolynomial.ZeroOrderHold([0.0, 2.0, 4.0], np.array([[50.0, 0.3, 0.3]]))
    five = PiecewisePolynomial.ZeroOrderHold(
        [0.0, 2.0, 4.0], np.vstack([profile.vector_values([0.0, 2.0, 4.0]), np.zeros((4, 3))])
    )
    t, _, v, effort, _, _ = _simulate(five, 4.0)
    _, upper = effort_envelope(v[:, 0], LIMITS.effort[0], LIMITS.no_load_speed[0])
    saturated = np.abs(effort[:, 0] - upper) < 1e-9
    assert np.sum(saturated[t < 2.0]) * 1e-3 > 1.5
    after = t >= 2.0
    # The integrator was frozen near 0 (not wound up to ≈ 2 s × 50 m/s): u comes down
    # at once and settles within 2 % in about a second (it undershoots while the
    # integrator builds up the 0.055 m that holds 0.3 m/s against the resistance).
    assert not np.any(saturated[(t > 2.05) & (t < 2.5)] & (effort[(t > 2.05) & (t < 2.5), 0] > 0))
    _, settling = _step_metrics(t[after] - 2.0, v[after, 0], 0.3, 0.02)
    assert settling < 1.5, settling


def test_lateral_slip_stays_below_1_percent_of_u_plus_1_mm_s_in_a_drive_with_turns():
    # 30 Hz steps of v_ref, like a controller's, through accelerations, turns both ways,
    # a turn on the spot and arm motion.
    times = np.arange(0.0, 8.0, 1.0 / 30.0)
    u = np.interp(times, [0, 0.5, 1.5, 4.0, 5.0, 6.5, 7.0, 8.0], [0, 0, 0.5, 0.5, 0.3, 0.3, 0, 0])
    w = np.interp(
        times, [0, 2.0, 2.3, 3.5, 3.8, 5.5, 5.8, 8.0], [0, 0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0]
    )
    arm = 0.3 * np.sin(np.outer([1.0, 1.3, 0.7], times))
    profile = PiecewisePolynomial.ZeroOrderHold(times, np.vstack([u, w, arm]))
    t, x, v, _, robot, _ = _simulate(profile, 8.0)
    slip = lateral_velocities(x[:, :6], x[:, 6:])
    assert np.max(np.abs(v[:, 0])) > 0.45 and np.max(np.abs(v[:, 1])) > 0.9
    bound = 0.01 * np.abs(v[:, 0]) + 1e-3
    assert np.all(np.abs(slip) < bound), f"worst slip/bound {np.max(np.abs(slip) / bound):.3f}"
    # In the steady left turn the slip is the closed form −m u ω / c_lat (outward).
    steady = (t > 3.0) & (t < 3.5)
    expected = -robot.drive.mass_kg * v[steady, 0] * v[steady, 1] / robot.params.tires.c_lat
    np.testing.assert_allclose(slip[steady], expected, rtol=0.02)


def test_arm_holds_against_gravity_from_zeroed_integrators():
    t, x, v, effort, robot, context = _simulate(np.zeros(5), 2.0, preload=False)
    theta = x[:, 3:6]
    sag = np.max(np.abs(theta - Q0[3:]), axis=0)
    assert 1e-3 < sag[1] < 0.05  # it does sag under gravity, then the integrators hold it
    late = t > 1.5
    assert np.max(np.abs(v[late, 2:])) < 1e-4
    assert np.max(np.ptp(theta[late], axis=0)) < 1e-4
    plant = robot.plant
    gravity = plant.CalcGravityGeneralizedForces(plant.GetMyContextFromRoot(context))
    np.testing.assert_allclose(effort[-1, 2:], -gravity[3:], rtol=1e-3, atol=1e-6)


def test_preloaded_servos_hold_the_arm_still_from_the_start():
    _, x, v, _, _, _ = _simulate(np.zeros(5), 1.0, preload=True)
    assert np.max(np.abs(x[:, 3:6] - Q0[3:])) < 1e-6
    assert np.max(np.abs(v)) < 1e-5


def test_outputs_are_odometry_and_the_unicycle_projection_of_the_plant_velocities():
    times = np.array([0.0, 0.5, 1.0, 1.5])
    values = np.array([[0.3, 0.4, 0.2, 0.0], [0.0, 0.8, -0.5, 0.3], *([[0.1, -0.1, 0.2, 0]] * 3)])
    profile = PiecewisePolynomial.ZeroOrderHold(times, values)
    _, x, v, _, robot, context = _simulate(profile, 1.5, q0=np.array([1, 2, 0.7, 0, 0.6, -1.2]))
    projected = np.array([unicycle_velocity(xi[:6], xi[6:]) for xi in x])
    np.testing.assert_allclose(v, projected, atol=1e-12)
    # The same, evaluated at the end: q from the plant's positions; v = N(q)⁺ v_plant.
    plant_context = robot.plant.GetMyContextFromRoot(context)
    q = robot.plant.GetPositions(plant_context, robot.instance)
    v_plant = robot.plant.GetVelocities(plant_context, robot.instance)
    np.testing.assert_allclose(
        robot.drive.GetOutputPort("q").Eval(robot.drive.GetMyContextFromRoot(context)), q
    )
    v_out = robot.drive.GetOutputPort("v").Eval(robot.drive.GetMyContextFromRoot(context))
    np.testing.assert_allclose(v_out, np.linalg.pinv(nonholonomic_map(q)) @ v_plant, atol=1e-12)
    assert abs(v_out[0]) > 0.1  # the robot did move


def test_the_arm_feels_the_platform_accelerating():
    """A forward step of the platform swings the extended arm (one plant); the servos hold it."""
    t, _, v, _, _, _ = _simulate([0.5, 0, 0, 0, 0], 1.5)
    disturbance = np.max(np.abs(v[:, 3:5]), axis=0)
    assert np.all(disturbance > 5e-3)
    assert np.all(disturbance < 0.2)
    assert np.max(np.abs(v[t > 1.2, 2:])) < 2e-3


def test_non_finite_v_ref_is_refused():
    with pytest.raises(Exception, match="v_ref must be finite"):
        _simulate([np.nan, 0, 0, 0, 0], 0.01)


def test_params_load_from_yaml_and_are_validated_with_their_names(tmp_path):
    text = """
plant_config:
  time_step: 0.002
servo:
  kp_platform: [120.0, 10.7]
  kp_joints: [1.0, 1.5, 0.5]
tires:
  c_lat: 3000.0
"""
    params = yaml_load_typed(schema=MultibodyRobotParams, data=text)
    params.validate()
    assert params.time_step_s == 0.002
    assert params.servo.kp_platform == [120.0, 10.7] and params.servo.ki_platform == []
    assert params.servo.kp_joints == [1.0, 1.5, 0.5]
    assert params.tires.c_lat == 3000.0 and params.tires.rolling_viscous_u is None
    # What a scenario's robot.plant leaves out is the robot's (its plants.multibody).
    scenario = tmp_path / "plant.yaml"
    indented = "".join(f"    {line}\n" for line in text.strip("\n").splitlines())
    scenario.write_text(f"robot:\n  plant: !Multibody\n{indented}")
    resolved = load_scenario(str(scenario)).robot.plant
    own = ROBOT.description.plants.multibody
    assert isinstance(resolved, MultibodyRobotParams)
    assert resolved.time_step_s == 0.002
    assert resolved.servo.ki_platform == own.servo.ki_platform
    assert resolved.servo.kp_platform == [120.0, 10.7]
    assert resolved.tires.c_lat == 3000.0
    assert resolved.tires.rolling_viscous_u == own.tires.rolling_viscous_u
    assert resolved.joint_reflected_inertia_kgm2 == own.joint_reflected_inertia_kgm2
    bad = yaml_load_typed(schema=MultibodyRobotParams, data="servo:\n  ki_platform: [-2, 1]\n")
    with pytest.raises(ValueError, match=r"multibody\.servo\.ki_platform must have all"):
        bad.validate()
