"""Tests of the reduced (velocity-input) robot plant, mmvs_drake.robot.reduced_plant."""

from __future__ import annotations

import numpy as np
import pytest
from oracles.reduced_plant import ReducedRobot, reduced_plant_derivatives
from paper_robot import PIONEER, reduced_params
from pydrake.common.yaml import yaml_load_typed
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.martins import CHI_P3DX_WITH_LASER, CHI_P3DX_WITHOUT_LASER
from mmvs_drake.robot.plant_params import ReducedPlantParams, load_chi_file
from mmvs_drake.robot.reduced_plant import (
    SymbolicReducedRobot,
)

#: The package's reduced model (evaluated in C++) and its numpy oracle.
ROBOT_CLASSES = [ReducedRobot, SymbolicReducedRobot]


def _expected_xdot(chi, tau, x, v_ref):
    """The model written out term by term (independent of martins_accel)."""
    t1, t2, t3, t4, t5, t6 = chi
    _, _, psi, _, _, _, u, w, d1, d2, d3 = x
    return np.array(
        [
            u * np.cos(psi),
            u * np.sin(psi),
            w,
            d1,
            d2,
            d3,
            t3 / t1 * w * w - t4 / t1 * u + v_ref[0] / t1,
            -t5 / t2 * u * w - t6 / t2 * w + v_ref[1] / t2,
            (v_ref[2] - d1) / tau[0],
            (v_ref[3] - d2) / tau[1],
            (v_ref[4] - d3) / tau[2],
        ]
    )


@pytest.mark.parametrize("robot_class", ROBOT_CLASSES)
@pytest.mark.parametrize("chi", [CHI_P3DX_WITH_LASER, CHI_P3DX_WITHOUT_LASER, None])
def test_derivatives_match_martins_and_servo_equations(chi, robot_class):
    rng = np.random.default_rng(20240611)
    if chi is None:  # a random valid χ
        chi = np.concatenate([rng.uniform(0.1, 2.0, 2), rng.uniform(-0.5, 1.5, 4)])
    tau = np.array([0.05, 0.1, 0.3])
    robot = robot_class(
        ReducedPlantParams(chi=list(chi), joint_time_constants_s=list(tau)), PIONEER
    )
    context = robot.CreateDefaultContext()
    # Inside the robot's limits, where they do not act (tests/test_limits.py tests them):
    # joints farther than |θ̇_ref|/k = 0.4 rad from their limits, speeds below the limits.
    lim = robot_limits(PIONEER)
    for _ in range(20):
        theta = rng.uniform(lim.joint_lower_rad + 0.45, lim.joint_upper_rad - 0.45)
        x = np.concatenate(
            [
                rng.uniform(-3, 3, 2),
                rng.uniform(-np.pi, np.pi, 1),
                theta,
                rng.uniform(-1.0, 1.0, 5) * lim.velocity,
            ]
        )
        v_ref = rng.uniform(-1.0, 1.0, 5) * lim.velocity
        context.SetContinuousState(x)
        robot.get_input_port().FixValue(context, v_ref)
        xdot = robot.EvalTimeDerivatives(context).CopyToVector()
        np.testing.assert_allclose(
            xdot, _expected_xdot(chi, tau, x, v_ref), rtol=1e-12, atol=1e-15
        )


@pytest.mark.parametrize("robot_class", ROBOT_CLASSES)
def test_ports_state_and_no_direct_feedthrough(robot_class):
    robot = robot_class(reduced_params(), PIONEER)
    assert robot.GetInputPort("v_ref").size() == 5
    assert robot.GetOutputPort("q").size() == 6
    assert robot.GetOutputPort("v").size() == 5
    assert robot.GetOutputPort("state").size() == 11
    assert robot.GetOutputPort("overloaded").size() == 1
    assert not robot.HasAnyDirectFeedthrough()
    context = robot.CreateDefaultContext()
    q = np.array([1.0, -2.0, 0.3, 0.1, 0.6, -1.2])
    v = np.array([0.2, -0.1, 0.05, 0.0, -0.3])
    robot.set_state(context, q, v)
    # Outputs need no input: the port is left unconnected on purpose.
    np.testing.assert_array_equal(robot.GetOutputPort("q").Eval(context), q)
    np.testing.assert_array_equal(robot.GetOutputPort("v").Eval(context), v)
    np.testing.assert_array_equal(
        robot.GetOutputPort("state").Eval(context), np.concatenate([q, v])
    )


def _constant_input_diagram(params: ReducedPlantParams, v_ref, robot_class=SymbolicReducedRobot):
    builder = DiagramBuilder()
    robot = builder.AddSystem(robot_class(params, PIONEER))
    source = builder.AddSystem(ConstantVectorSource(np.asarray(v_ref, dtype=float)))
    builder.Connect(source.get_output_port(), robot.GetInputPort("v_ref"))
    return builder.Build(), robot


def test_joint_first_order_step_response():
    tau = np.array([0.05, 0.1, 0.2])
    step = np.array([0.4, -0.3, 0.8])
    diagram, robot = _constant_input_diagram(
        reduced_params(joint_time_constants_s=list(tau)), [0.0, 0.0, *step]
    )
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    robot.set_state(simulator.get_mutable_context(), np.zeros(6), np.zeros(5))
    robot_context = robot.GetMyContextFromRoot(simulator.get_context())
    for t in (0.02, 0.1, 0.25, 0.6):
        simulator.AdvanceTo(t)
        q = robot.GetOutputPort("q").Eval(robot_context)
        v = robot.GetOutputPort("v").Eval(robot_context)
        decay = np.exp(-t / tau)
        np.testing.assert_allclose(v[2:], step * (1 - decay), rtol=1e-7)
        np.testing.assert_allclose(q[3:], step * (t - tau * (1 - decay)), rtol=1e-7)
        # At rest with zero platform reference, the platform stays put.
        np.testing.assert_allclose(q[:3], 0.0, atol=1e-14)
    # The time constant itself: after t = τ_i the joint rate reached 1 − e⁻¹ of the step.
    for i, tau_i in enumerate(tau):
        diagram_i, robot_i = _constant_input_diagram(
            reduced_params(joint_time_constants_s=list(tau)), [0.0, 0.0, *step]
        )
        sim_i = Simulator(diagram_i)
        sim_i.get_mutable_integrator().set_target_accuracy(1e-10)
        sim_i.AdvanceTo(tau_i)
        v_i = robot_i.GetOutputPort("v").Eval(robot_i.GetMyContextFromRoot(sim_i.get_context()))
        assert v_i[2 + i] / step[i] == pytest.approx(1 - np.exp(-1.0), rel=1e-7)


def test_platform_steady_circle_matches_unicycle():
    """At the Martins steady state for (u, ω) the platform drives a circle of radius u/ω."""
    chi = CHI_P3DX_WITHOUT_LASER
    _, _, t3, t4, t5, t6 = chi
    u, w = 0.4, 0.5
    v_ref = [t4 * u - t3 * w * w, t5 * u * w + t6 * w, 0.0, 0.0, 0.0]
    diagram, robot = _constant_input_diagram(reduced_params(chi=list(chi)), v_ref)
    simulator = Simulator(diagram)
    simulator.get_mutable_integrator().set_target_accuracy(1e-10)
    psi0 = 0.3
    robot.set_state(simulator.get_mutable_context(), [1.0, 2.0, psi0, 0, 0, 0], [u, w, 0, 0, 0])
    t = 7.0
    simulator.AdvanceTo(t)
    q = robot.GetOutputPort("q").Eval(robot.GetMyContextFromRoot(simulator.get_context()))
    r = u / w
    expected = [
        1.0 + r * (np.sin(psi0 + w * t) - np.sin(psi0)),
        2.0 - r * (np.cos(psi0 + w * t) - np.cos(psi0)),
        psi0 + w * t,
    ]
    np.testing.assert_allclose(q[:3], expected, rtol=1e-7, atol=1e-8)


@pytest.mark.parametrize("robot_class", ROBOT_CLASSES)
def test_set_state_from_root_context_and_sizes(robot_class):
    diagram, robot = _constant_input_diagram(reduced_params(), np.zeros(5), robot_class)
    root = diagram.CreateDefaultContext()
    robot.set_state(root, np.arange(6.0), np.arange(5.0))
    np.testing.assert_array_equal(
        robot.GetOutputPort("state").Eval(robot.GetMyContextFromRoot(root)),
        np.concatenate([np.arange(6.0), np.arange(5.0)]),
    )
    with pytest.raises(ValueError, match="set_state q must have 6 entries"):
        robot.set_state(root, np.zeros(5), np.zeros(5))
    with pytest.raises(ValueError, match="set_state v must have 5 entries"):
        robot.set_state(root, np.zeros(6), np.zeros(6))


def test_symbolic_derivatives_equal_the_reference_also_at_the_limits():
    """The C++-evaluated dynamics equal the numpy reference's, with the bounds acting.

    States and references drawn inside and beyond the robot's limits (speeds up to
    3× the no-load speed, joints up to 0.3 rad past their position limits), so that
    the reference saturation, the joint-limit clamp and both "no further" rules act.
    """
    rng = np.random.default_rng(7)
    params = reduced_params(chi=list(CHI_P3DX_WITH_LASER), joint_limit_gain=3.0)
    reference, symbolic = ReducedRobot(params, PIONEER), SymbolicReducedRobot(params, PIONEER)
    c_ref, c_sym = reference.CreateDefaultContext(), symbolic.CreateDefaultContext()
    lim = robot_limits(PIONEER)
    bounded = 0
    for _ in range(400):
        theta = rng.uniform(lim.joint_lower_rad - 0.3, lim.joint_upper_rad + 0.3)
        at_limit = rng.random(3) < 0.2  # exactly at a limit, at times
        theta[at_limit] = lim.joint_upper_rad[at_limit]
        v = rng.uniform(-3.0, 3.0, 5) * lim.no_load_speed
        at_speed = rng.random(5) < 0.2  # exactly at the no-load speed, at times
        v[at_speed] = lim.no_load_speed[at_speed]
        x = np.concatenate([rng.uniform(-3, 3, 2), rng.uniform(-np.pi, np.pi, 1), theta, v])
        v_ref = rng.uniform(-3.0, 3.0, 5) * lim.no_load_speed
        for robot, context in ((reference, c_ref), (symbolic, c_sym)):
            context.SetContinuousState(x)
            robot.GetInputPort("v_ref").FixValue(context, v_ref)
        expected = reference.EvalTimeDerivatives(c_ref).CopyToVector()
        got = symbolic.EvalTimeDerivatives(c_sym).CopyToVector()
        np.testing.assert_allclose(got, expected, rtol=1e-13, atol=1e-13)
        unbounded = reduced_plant_derivatives(
            reference.chi, reference.joint_time_constants_s, x, v_ref
        )
        bounded += not np.allclose(expected, unbounded)
    assert bounded > 300  # the bounds acted in most draws


@pytest.mark.parametrize(
    "kwargs, match",
    [
        ({"joint_time_constants_s": [0.1, 0.0, 0.1]}, r"reduced\.joint_time_constants_s"),
        ({"joint_time_constants_s": [0.1, -0.2, 0.1]}, r"reduced\.joint_time_constants_s"),
        ({"joint_time_constants_s": [0.1, 0.1]}, r"joint_time_constants_s must have 3 entries"),
        ({"chi": [0.3, 0.3, 0.0, 1.0, 0.0]}, r"robot\.plant\.chi must have 6 entries"),
        ({"chi": [0.0, 0.3, 0.0, 1.0, 0.0, 1.0]}, r"robot\.plant\.chi: θ1 and θ2 must be > 0"),
        ({"chi": [0.3, 0.3, np.inf, 1.0, 0.0, 1.0]}, r"robot\.plant\.chi must be finite"),
    ],
)
def test_bad_params_name_the_field(kwargs, match):
    # The values checkable alone are refused by the parameters (``reduced.…``), the sizes
    # and χ by the plant, for its robot (``robot.plant.…``, a scenario's path).
    values = {"chi": list(CHI_P3DX_WITHOUT_LASER), "joint_time_constants_s": [0.05] * 3}
    with pytest.raises(ValueError, match=match):
        SymbolicReducedRobot(ReducedPlantParams(**{**values, **kwargs}), PIONEER)


def test_chi_file(tmp_path):
    good = tmp_path / "chi.yaml"
    chi = [0.61, 0.27, -0.01, 1.02, 0.03, 1.1]
    good.write_text(f"chi: {chi}\nsource: test run\nresidual_rms: 0.001\n", encoding="utf-8")
    params = ReducedPlantParams(chi=str(good))
    np.testing.assert_array_equal(params.chi_vector("reduced", "differential"), chi)
    # The file given replaces the robot's (its plants.reduced.chi).
    np.testing.assert_array_equal(
        SymbolicReducedRobot(reduced_params(chi=str(good)), PIONEER).chi, chi
    )
    np.testing.assert_array_equal(load_chi_file(good), chi)
    # χ is the values or a file: a list loads as the values.
    np.testing.assert_array_equal(ReducedPlantParams(chi=chi).chi_vector("r", "differential"), chi)

    missing = tmp_path / "nope.yaml"
    with pytest.raises(FileNotFoundError, match=r"reduced\.chi: .*nope\.yaml"):
        ReducedPlantParams(chi=str(missing))

    no_key = tmp_path / "no_key.yaml"
    no_key.write_text("theta: [1, 2]\n", encoding="utf-8")
    with pytest.raises(ValueError, match="must be a YAML mapping with a key 'chi'"):
        ReducedPlantParams(chi=str(no_key))

    bad_chi = tmp_path / "bad_chi.yaml"
    bad_chi.write_text("chi: [-0.5, 0.2, 0, 1, 0, 1]\n", encoding="utf-8")
    with pytest.raises(ValueError, match="θ1 and θ2 must be > 0"):
        ReducedPlantParams(chi=str(bad_chi))


def test_chi_file_relative_to_the_current_directory(tmp_path, monkeypatch):
    chi = [0.61, 0.27, -0.01, 1.02, 0.03, 1.1]
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / "chi.yaml").write_text(f"chi: {chi}\n", encoding="utf-8")
    monkeypatch.chdir(tmp_path)
    np.testing.assert_array_equal(load_chi_file("sub/chi.yaml"), chi)
    monkeypatch.chdir(tmp_path / "sub")
    with pytest.raises(FileNotFoundError, match=r"robot\.plant\.chi: .*'sub/chi\.yaml'"):
        load_chi_file("sub/chi.yaml", name="robot.plant.chi")


def test_chi_file_as_a_package_url(tmp_path, monkeypatch):
    url = "package://mmvs_drake_models/mobile_manipulator_chi.yaml"
    monkeypatch.chdir(tmp_path)  # a URL does not depend on the current directory
    chi = load_chi_file(url)
    assert chi.shape == (6,) and chi[0] > 0 and chi[1] > 0
    np.testing.assert_array_equal(
        ReducedPlantParams(chi=url).chi_vector("reduced", "differential"), chi
    )
    with pytest.raises(FileNotFoundError, match=r"reduced\.chi: .*nope\.yaml"):
        ReducedPlantParams(chi="package://mmvs_drake_models/nope.yaml")
    with pytest.raises(ValueError, match=r"reduced\.chi: .*package://other/chi\.yaml"):
        ReducedPlantParams(chi="package://other/chi.yaml")


def test_params_load_from_yaml():
    text = "chi: [0.5, 0.25, -0.01, 0.95, 0.0, 1.05]\njoint_time_constants_s: [0.2, 0.1, 0.05]\n"
    params = yaml_load_typed(schema=ReducedPlantParams, data=text)
    params.validate()
    assert params.chi == [0.5, 0.25, -0.01, 0.95, 0.0, 1.05]
    assert params.joint_time_constants_s == [0.2, 0.1, 0.05]
    bad = yaml_load_typed(schema=ReducedPlantParams, data="joint_time_constants_s: [0.2, 0, 1]")
    with pytest.raises(ValueError, match=r"robot\.plant\.joint_time_constants_s"):
        bad.validate(prefix="robot.plant")


def test_the_robots_params_are_its_chi_and_time_constants():
    robot = PIONEER
    own = robot.description.plants.reduced
    for robot_class in ROBOT_CLASSES:
        plant = robot_class(reduced_params(), robot)
        np.testing.assert_array_equal(plant.chi, load_chi_file(own.chi))
        np.testing.assert_array_equal(plant.chi, robot.reference_chi())
        np.testing.assert_array_equal(plant.joint_time_constants_s, own.joint_time_constants_s)
        # Parameters are complete: none is filled in from the robot.
        with pytest.raises(ValueError, match=r"robot\.plant\.joint_time_constants_s must be"):
            robot_class(ReducedPlantParams(), robot)
        with pytest.raises(ValueError, match=r"robot\.plant\.chi must be given"):
            robot_class(ReducedPlantParams(joint_time_constants_s=[0.2] * 3), robot)
    # Given values win over the robot's.
    params = ReducedPlantParams(chi=list(CHI_P3DX_WITH_LASER), joint_time_constants_s=[0.2] * 3)
    np.testing.assert_array_equal(SymbolicReducedRobot(params, robot).chi, CHI_P3DX_WITH_LASER)
    np.testing.assert_array_equal(
        SymbolicReducedRobot(params, robot).joint_time_constants_s, [0.2] * 3
    )


# The plant's speed (simulated seconds per wall second) is timed, not asserted: `mmvs bench
# plants` prints it (mmvs_drake/benchmarks/plants.py), on a quiet machine.
