"""Tests of the robot's limits in both plants: efforts, torque–speed envelopes,
joint position limits, payload rating and the overload monitor."""

from __future__ import annotations

import math
import warnings

import numpy as np
import pytest
from oracles.drive import overload_timers_step, stalled_joints
from oracles.reduced_plant import bounded_derivatives, bounded_references
from paper_robot import PIONEER, multibody_params
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput
from scipy.optimize import brentq

from mmvs_drake.experiments.metrics import compute_metrics
from mmvs_drake.robot.limits import (
    arm_payload_capacity_kg,
    check_payload,
    joint_rate_clamp,
    robot_limits,
    static_joint_torques_Nm,
)
from mmvs_drake.robot.martins import CHI_P3DX_WITHOUT_LASER
from mmvs_drake.robot.models import add_floor, add_mobile_manipulator
from mmvs_drake.robot.multibody_plant import (
    add_multibody_robot,
    effort_envelope,
)
from mmvs_drake.robot.plant_params import (
    MultibodyRobotParams,
    ReducedPlantParams,
    default_plant_config,
)
from mmvs_drake.robot.plants import make_robot_diagram, robot_plant_params
from mmvs_drake.robot.reduced_plant import SymbolicReducedRobot

LIMITS = robot_limits(PIONEER)
ROBOT_JOINTS = PIONEER.arm_joints
#: The paper's robot's multibody plant at 1 ms steps (``default_plant_config``; the
#: robot's own step is 2 ms), the step the figures below were measured at.
ONE_MS = multibody_params(plant_config=default_plant_config())
#: A reduced plant with the published Pioneer χ (θ4 < 1) and τ = 0.1 s joint servos.
PUBLISHED = ReducedPlantParams(chi=list(CHI_P3DX_WITHOUT_LASER), joint_time_constants_s=[0.1] * 3)
G = 9.81
#: The arm near its manipulability optimum.
Q0 = np.array([0.0, 0.0, 0.0, 0.0, 0.6155, -1.2310])


# ----------------------------------------------------------------------------------
# The limits, given once
# ----------------------------------------------------------------------------------


def test_limits_are_the_description_and_the_sdf():
    np.testing.assert_array_equal(LIMITS.velocity, [0.7, 2.44, 1.0, 1.0, 1.0])
    np.testing.assert_array_equal(LIMITS.joint_effort_Nm, [6.0, 6.0, 3.0])
    np.testing.assert_array_equal(LIMITS.effort, [60.0, 15.0, 6.0, 6.0, 3.0])
    np.testing.assert_allclose(LIMITS.no_load_speed, 1.05 * LIMITS.velocity, rtol=1e-15)
    assert LIMITS.payload_rating_kg == {"camera_link": 0.5, "platform": 12.0}
    # The metrics' velocity limits are these: v_ref at the limits is within, 1e-6 above not.
    n = 3
    signals = {
        "t": np.arange(n, dtype=float),
        "xi_d": np.zeros(3),
        "features": np.zeros((n, 4)),
        "xi_valid": np.ones(n),
        "obstacle_clearance": np.ones(n),
        "v": np.zeros((n, 5)),
        "v_ref": np.tile(LIMITS.velocity, (n, 1)),
    }
    assert compute_metrics(signals, PIONEER)["within_velocity_limits"] is True
    for k in range(5):
        above = dict(signals, v_ref=signals["v_ref"].copy())
        above["v_ref"][1, k] = -(LIMITS.velocity[k] + 1e-6)
        assert compute_metrics(above, PIONEER)["within_velocity_limits"] is False
    with pytest.raises(ValueError):
        LIMITS.velocity[0] = 1.0  # read-only


def test_the_multibody_robot_has_one_actuator_per_joint_with_the_sdf_effort():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = add_multibody_robot(builder, scene_graph, ONE_MS, PIONEER)
    plant = robot.plant
    actuators = [plant.get_joint_actuator(i) for i in plant.GetJointActuatorIndices()]
    assert sorted(a.joint().name() for a in actuators) == sorted(ROBOT_JOINTS)
    for actuator in actuators:
        k = ROBOT_JOINTS.index(actuator.joint().name())
        assert actuator.effort_limit() == LIMITS.joint_effort_Nm[k]
        assert actuator.default_rotor_inertia() == pytest.approx(3.5e-3)


# ----------------------------------------------------------------------------------
# Torque–speed envelope
# ----------------------------------------------------------------------------------


def test_effort_envelope_is_the_linear_dc_motor_law_with_a_current_limit():
    stall, no_load = LIMITS.effort, LIMITS.no_load_speed
    for fraction, up, lo in [
        (0.0, 1.0, -1.0),
        (0.5, 0.5, -1.0),
        (1.0, 0.0, -1.0),
        (1.5, -0.5, -1.0),
        (3.0, -1.0, -1.0),
        (-0.25, 1.0, -0.75),
        (-1.0, 1.0, 0.0),
    ]:
        lower, upper = effort_envelope(fraction * no_load, stall, no_load)
        np.testing.assert_allclose(upper, up * stall, rtol=1e-12, atol=1e-12)
        np.testing.assert_allclose(lower, lo * stall, rtol=1e-12, atol=1e-12)


def _multibody_run(v_ref, duration_s, q0=Q0, add_scene=add_floor, payload_kg=0.0, log=None):
    """Run the multibody robot at a constant v_ref; (t, q, v, overloaded) logged at 1 ms."""
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = add_multibody_robot(builder, scene_graph, ONE_MS, PIONEER, add_scene)
    builder.ExportInput(robot.drive.GetInputPort("v_ref"), "v_ref")
    logs = [
        LogVectorOutput(robot.drive.GetOutputPort(name), builder, 1e-3)
        for name in ("q", "v", "overloaded")
    ]
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    if payload_kg:
        camera = robot.plant.GetBodyByName("camera_link", robot.instance)
        plant_context = robot.plant.GetMyMutableContextFromRoot(context)
        camera.SetMass(plant_context, camera.default_mass() + payload_kg)
    robot.set_state(context, q0, np.zeros(5))
    diagram.GetInputPort("v_ref").FixValue(context, np.asarray(v_ref, dtype=float))
    simulator.AdvanceTo(duration_s)
    data = [log_.FindLog(context).data().T for log_ in logs]
    return (logs[0].FindLog(context).sample_times(), *data)


def _envelope_steady_speed(channel: int) -> float:
    """Closed form: the envelope's effort balances the channel's resistance."""
    tires = PIONEER.description.plants.multibody.tires  # the robot's
    stall, no_load = LIMITS.effort[channel], LIMITS.no_load_speed[channel]
    if channel == 0:  # rolling resistance
        b, f_c, eps = tires.rolling_viscous_u, tires.rolling_coulomb_u_N, tires.coulomb_speed_u
    elif channel == 1:  # skid-steer scrub
        b, f_c, eps = tires.scrub_viscous_w, tires.scrub_coulomb_w_Nm, tires.coulomb_speed_w
    else:  # the yaw joint: its SDF damping only
        b, f_c, eps = 0.01, 0.0, 1.0
    return brentq(
        lambda s: stall * (1 - s / no_load) - (b * s + f_c * math.tanh(s / eps)), 0.1, no_load
    )


@pytest.mark.parametrize(
    ("channel", "expected"), [(0, 0.6935), (1, 2.2031), (2, 6.0 / (6.0 / 1.05 + 0.01))]
)
def test_a_reference_far_above_the_limit_gives_the_envelope_steady_speed_multibody(
    channel, expected
):
    # 50× the limit on one channel (u, ω, or θ̇1: no gravity on the yaw joint) for 1.5 s.
    v_ref = np.zeros(5)
    v_ref[channel] = 50.0 * LIMITS.velocity[channel]
    _, _, v, _ = _multibody_run(v_ref, 1.5)
    assert np.all(np.abs(v) <= 1.05 * LIMITS.velocity + 1e-9)
    steady = _envelope_steady_speed(channel)
    assert steady == pytest.approx(expected, abs=1e-4)
    assert v[-1, channel] == pytest.approx(steady, rel=1e-3)


def test_a_reference_far_above_the_limits_saturates_at_the_no_load_speed_reduced():
    robot = SymbolicReducedRobot(PUBLISHED, PIONEER)
    context = robot.CreateDefaultContext()
    robot.set_state(context, np.array([0, 0, 0, -2.5, -1.4, -2.1]), np.zeros(5))
    robot.get_input_port().FixValue(context, np.array([50.0, 0.0, 50.0, 50.0, 50.0]))
    simulator = Simulator(robot, context)
    simulator.AdvanceTo(2.5)
    v = context.get_continuous_state_vector().CopyToVector()[6:]
    # u at the state bound (the Martins steady speed u_nl/θ4 is above it: θ4 < 1);
    # the joints (τθ̈ + θ̇ = θ̇_ref, θ̇_ref ≤ θ̇_nl) at θ̇_nl(1 − e^{−t/τ}).
    chi = robot.chi
    assert chi[3] < 1.0
    # (the integrator's last step into the bound may overshoot it by its error tolerance)
    assert v[0] == pytest.approx(LIMITS.no_load_speed[0], rel=1e-4)
    np.testing.assert_allclose(v[2:], LIMITS.no_load_speed[2:] * (1 - np.exp(-25.0)), rtol=1e-4)
    # ω alone: the Martins steady state with u_ref = 0, ω_ref = −ω_nl (inside the bounds):
    # θ4 u = θ3 ω², (θ6 + θ5 u) ω = ω_ref.
    robot.set_state(context, np.zeros(6), np.zeros(5))
    robot.get_input_port().FixValue(context, np.array([0.0, -50.0, 0.0, 0.0, 0.0]))
    simulator.get_mutable_context().SetTime(0.0)
    simulator.Initialize()
    simulator.AdvanceTo(8.0)
    v = context.get_continuous_state_vector().CopyToVector()[6:]

    def residual(w):
        return (chi[5] + chi[4] * chi[2] * w * w / chi[3]) * w + LIMITS.no_load_speed[1]

    w_ss = brentq(residual, -LIMITS.no_load_speed[1], 0.0)
    assert abs(w_ss) < LIMITS.no_load_speed[1]
    assert v[1] == pytest.approx(w_ss, rel=1e-4)
    assert v[0] == pytest.approx(chi[2] * w_ss**2 / chi[3], rel=1e-3)


def test_reduced_bounds_are_the_closed_forms():
    x = np.zeros(11)
    x[3:6] = [LIMITS.joint_upper_rad[0], 0.0, LIMITS.joint_lower_rad[2] + 0.1]
    r = bounded_references(x, np.array([9.0, -9.0, 1.0, 0.5, -1.0]), LIMITS, 2.5)
    np.testing.assert_allclose(r, [0.735, -2.562, 0.0, 0.5, -0.25], rtol=1e-12)
    x[6:] = [0.735, -3.0, 0.2, 0.2, -0.2]
    xdot = np.array([0, 0, 0, 1.0, 0.2, -0.2, 1.0, -1.0, 1.0, 1.0, 1.0])
    out = bounded_derivatives(x, xdot, LIMITS)
    # θ1 at its upper limit moving up: stopped; u at the bound growing: held;
    # ω beyond its bound growing in magnitude: held; inside: unchanged.
    np.testing.assert_array_equal(out, [0, 0, 0, 0.0, 0.2, -0.2, 0.0, 0.0, 1.0, 1.0, 1.0])


# ----------------------------------------------------------------------------------
# Joint position limits
# ----------------------------------------------------------------------------------


def test_joint_rate_clamp_is_the_closed_form():
    lower, upper = np.array([-1.0, -1.0, -1.0]), np.array([1.0, 1.0, 1.0])
    theta = np.array([0.95, -0.98, 1.2])
    out = joint_rate_clamp(theta, np.array([1.0, -1.0, 0.5]), lower, upper, 10.0)
    np.testing.assert_allclose(out, [0.5, -0.2, -2.0], rtol=1e-12)  # past the limit: back
    np.testing.assert_allclose(
        joint_rate_clamp(np.zeros(3), np.array([0.3, -0.3, 1.0]), lower, upper, 10.0),
        [0.3, -0.3, 1.0],
    )


def test_constant_joint_rates_stop_at_the_position_limits_multibody():
    # θ1 up, θ2 up, θ3 down at the full rate, from 1.0 / 0.5 / 0.7 rad before the limits.
    q0 = np.array([0, 0, 0, 1.6, 1.3, -1.5])
    _, q, _, _ = _multibody_run([0, 0, 1.0, 1.0, -1.0], 3.0, q0=q0)
    theta = q[:, 3:]
    lower, upper = LIMITS.joint_lower_rad, LIMITS.joint_upper_rad
    assert np.all(theta <= upper + 1e-3) and np.all(theta >= lower - 1e-3)
    target = np.array([upper[0], upper[1], lower[2]])
    np.testing.assert_allclose(theta[-1], target, atol=0.01)


def test_constant_joint_rates_stop_at_the_position_limits_reduced():
    robot = SymbolicReducedRobot(PUBLISHED, PIONEER)
    context = robot.CreateDefaultContext()
    robot.set_state(context, np.array([0, 0, 0, 1.6, 1.3, -1.5]), np.zeros(5))
    robot.get_input_port().FixValue(context, np.array([0, 0, 1.0, 1.0, -1.0]))
    simulator = Simulator(robot, context)
    theta = []
    for k in range(1, 61):
        simulator.AdvanceTo(0.05 * k)
        theta.append(context.get_continuous_state_vector().CopyToVector()[3:6])
    theta = np.array(theta)
    lower, upper = LIMITS.joint_lower_rad, LIMITS.joint_upper_rad
    assert np.all(theta <= upper + 1e-9) and np.all(theta >= lower - 1e-9)
    np.testing.assert_allclose(theta[-1], [upper[0], upper[1], lower[2]], atol=0.01)


# ----------------------------------------------------------------------------------
# Payload and overload
# ----------------------------------------------------------------------------------


def test_static_torques_and_payload_capacity_are_the_hand_computed_ones():
    # Horizontal arm: θ2 carries link2 (0.25 kg at 0.10 m), link3 (0.20 kg at 0.29 m),
    # the camera link (0.05 kg at 0.38 m); θ3 link3 (0.09 m) and the camera (0.18 m).
    tau = static_joint_torques_Nm(np.zeros(3), PIONEER)
    tau2 = G * (0.25 * 0.10 + 0.20 * 0.29 + 0.05 * 0.38)
    tau3 = G * (0.20 * 0.09 + 0.05 * 0.18)
    np.testing.assert_allclose(tau, [0.0, tau2, tau3], atol=1e-9)
    per_kg = static_joint_torques_Nm(np.zeros(3), PIONEER, 1.0) - tau
    np.testing.assert_allclose(per_kg, [0.0, G * 0.38, G * 0.18], atol=1e-9)
    capacity, joint = arm_payload_capacity_kg(PIONEER, margin=2.0)
    assert joint == "theta2"
    assert capacity == pytest.approx((3.0 - tau2) / (G * 0.38), rel=1e-9)
    assert capacity == pytest.approx(0.536, abs=1e-3)
    assert LIMITS.payload_rating_kg["camera_link"] <= capacity


def test_check_payload_refuses_a_mass_above_the_rating_naming_it():
    assert check_payload(0.5, "camera_link", PIONEER) == 0.5
    assert check_payload(12.0, "platform", PIONEER) == 12.0
    with pytest.raises(ValueError, match=r"5 kg on camera_link exceeds its rating of 0.5 kg"):
        check_payload(5.0, "camera_link", PIONEER)
    with pytest.raises(ValueError, match="platform"):
        check_payload(12.5, "platform", PIONEER)
    with pytest.raises(ValueError, match="must be one of"):
        check_payload(0.1, "link2", PIONEER)
    with pytest.raises(ValueError, match=">= 0"):
        check_payload(-1.0, "platform", PIONEER)


def test_stall_detection_and_timers():
    no_load = np.full(3, 1.05)
    effort = np.array([6.0, 5.0, 0.2])
    raw = np.array([9.0, 5.0, 1.0])  # saturated, inside, saturated
    rate = np.array([-0.3, 0.0, 1.04])  # back-driven, -, at full speed with its effort
    np.testing.assert_array_equal(stalled_joints(effort, raw, rate, no_load), [True, False, False])
    timers = overload_timers_step(np.array([0.2, 0.3, 0.0]), np.array([True, False, True]), 0.01)
    np.testing.assert_allclose(timers, [0.21, 0.0, 0.01])


def test_nominal_arm_is_not_overloaded():
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        _, q, _, overloaded = _multibody_run(np.zeros(5), 1.0)
    assert np.all(overloaded == 0.0)
    np.testing.assert_allclose(q[-1], Q0, atol=1e-6)


def test_five_kg_at_the_camera_link_overloads_the_arm_but_not_past_its_limits():
    check_payload(0.5, "camera_link", PIONEER)
    with pytest.raises(ValueError):
        check_payload(5.0, "camera_link", PIONEER)
    with pytest.warns(RuntimeWarning, match=r"theta2.*rating is 0.5 kg") as record:
        t, q, _, overloaded = _multibody_run(np.zeros(5), 3.0, payload_kg=5.0)
    assert sum("overloaded" in str(w.message) for w in record) == 1
    assert np.max(overloaded) == 1.0
    first = t[np.argmax(overloaded[:, 0] > 0)]
    assert 0.5 <= first < 1.5
    # The arm collapses onto θ2's end stop (measured 7.4 mrad past it at the impact,
    # 1 ms step; 15 mrad at the experiments' 2 ms) and is held there.
    theta = q[:, 3:]
    assert np.all(theta >= LIMITS.joint_lower_rad - 0.01)
    assert np.all(theta <= LIMITS.joint_upper_rad + 0.01)


def test_the_sdf_holds_efforts_drake_reads():
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant, PIONEER)
    plant.Finalize()
    efforts = [plant.GetJointActuatorByName(n, instance).effort_limit() for n in ROBOT_JOINTS]
    np.testing.assert_array_equal(efforts, LIMITS.joint_effort_Nm)


def test_end_stops_too_stiff_for_explicit_steps_are_refused_naming_the_fields():
    with pytest.raises(ValueError, match="multibody.joint_stop_stiffness_ratio"):
        MultibodyRobotParams(joint_stop_stiffness_ratio=3.0, joint_stop_damping_ratio=0.6)
    k, c = ONE_MS.joint_stop_gains()
    assert (k, c) == pytest.approx((2.0 * 3.5e-3 / 1e-6, 0.5 * 3.5e-3 / 1e-3))
    k, c = multibody_params().joint_stop_gains()  # the robot's own 2 ms step
    assert (k, c) == pytest.approx((2.0 * 3.5e-3 / 4e-6, 0.5 * 3.5e-3 / 2e-3))


@pytest.mark.parametrize("plant", ["multibody", "reduced"])
def test_both_plants_have_the_overloaded_port(plant):
    diagram, ports = make_robot_diagram(PIONEER, robot_plant_params(PIONEER, plant), add_floor)
    context = diagram.CreateDefaultContext()
    ports.set_initial_state(context, Q0, np.zeros(5))
    ports.v_ref.FixValue(context, np.zeros(5))
    assert ports.overloaded.size() == 1
    assert ports.overloaded.Eval(context)[0] == 0.0
