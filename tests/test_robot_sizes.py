"""The plants are sized by the robot's description: a 2-joint arm and an omnidirectional base.

Two test-only descriptions in ``tests/data/``: ``pioneer_arm2`` (the paper's robot with
theta3 fixed: n = 2) and ``pioneer_omni`` (the paper's robot's model driven as an
omnidirectional base), loaded from their files (``load_robot(path)``). pioneer_arm2's
model is written into a temporary copy of the models folder, which
``package.MODELS_DIR`` points at.
"""

from __future__ import annotations

import shutil
from pathlib import Path

import numpy as np
import pytest
from oracles.drive import drive_step
from oracles.reduced_plant import ReducedRobot
from paper_robot import PIONEER, adaptive_params, kinematic_params, reduced_params
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput

from mmvs_drake.robot import package
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.identification import ExcitationParams, identify, run_excitation
from mmvs_drake.robot.multibody_plant import DriveLaw, add_multibody_robot
from mmvs_drake.robot.plants import RobotConfig, make_robot_diagram, robot_plant_params
from mmvs_drake.robot.reduced_plant import SymbolicReducedRobot
from mmvs_drake.scenarios.scenario import load_scenario

DATA = Path(__file__).resolve().parent / "data"
ARM2 = "pioneer_arm2"
OMNI = "pioneer_omni"


@pytest.fixture(scope="module", autouse=True)
def test_robots(tmp_path_factory):
    """A copy of the models folder with pioneer_arm2.sdf (theta3 fixed) as MODELS_DIR,
    where the test robots' models and χ file are found; the robots are loaded from their
    files, then by name."""
    folder = tmp_path_factory.mktemp("models")
    for name in ("package.xml", "mobile_manipulator.sdf", "mobile_manipulator_chi.yaml"):
        shutil.copy(package.MODELS_DIR / name, folder / name)
    sdf = (package.MODELS_DIR / "mobile_manipulator.sdf").read_text(encoding="utf-8")
    fixed = sdf.replace(
        '<joint name="theta3" type="revolute">', '<joint name="theta3" type="fixed">'
    )
    assert fixed != sdf
    (folder / "pioneer_arm2.sdf").write_text(fixed, encoding="utf-8")
    patch = pytest.MonkeyPatch()
    patch.setattr(package, "MODELS_DIR", folder)
    for name in (ARM2, OMNI):
        assert load_robot(str(DATA / f"{name}.yaml")).name == name
    yield folder
    patch.undo()


@pytest.fixture
def arm2_models():
    return load_robot(ARM2)


@pytest.mark.parametrize("name", [ARM2, OMNI])
def test_the_test_robots_scenario_layers_fit_them(name):
    """Each test robot's ``scenario`` layer gives the controller's robot-sized gains, of
    its sizes, and its reduced plant's χ lies in the compensator's box."""
    robot = load_robot(name)
    assert load_scenario([], robot=name).robot_model() is robot
    kinematic = kinematic_params(robot)
    kinematic.validate("kinematic", robot)
    assert len(kinematic.theta_d) == robot.num_arm_joints
    adaptive = adaptive_params(robot)
    adaptive.validate("adaptive", robot)  # chi_hat0 = the reference χ, inside the box
    assert len(adaptive.K_v) == robot.num_platform_v
    np.testing.assert_array_equal(adaptive.chi_hat0, robot.reference_chi())


@pytest.mark.parametrize("plant", ["multibody", "reduced"])
def test_a_two_joint_robot_has_plants_of_its_sizes(arm2_models, plant):
    robot = arm2_models
    assert (robot.num_q, robot.num_v) == (5, 4)
    diagram, ports = make_robot_diagram(robot, robot_plant_params(robot, plant))
    assert ports.robot is robot
    assert ports.v_ref.size() == 4 and ports.q.size() == 5 and ports.v.size() == 4
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    ports.set_initial_state(context, robot.home_q(), np.zeros(4))
    ports.v_ref.FixValue(context, [0.2, 0.0, 0.3, 0.0])
    simulator.AdvanceTo(1.0)
    v = ports.v.Eval(context)
    # Both servos settle within 1 s (the designs' 0.7 s and 0.1 s): u and θ̇1 follow.
    np.testing.assert_allclose(v[[0, 2]], [0.2, 0.3], rtol=0.03)
    assert ports.q.Eval(context)[3] == pytest.approx(0.3 * 1.0, abs=0.05)
    with pytest.raises(ValueError, match="set_state q must have 5 entries|q0 must have 5"):
        ports.set_initial_state(context, np.zeros(6), np.zeros(4))


def test_the_two_joint_drive_block_is_its_numpy_law(arm2_models):
    """The C++ servo law of a 2-joint robot agrees with the numpy oracle at random states."""
    robot = arm2_models
    builder = DiagramBuilder()
    params = robot_plant_params(robot, "multibody")
    mb = add_multibody_robot(builder, builder.AddSystem(SceneGraph()), params, robot)
    assert mb.params.servo.kp_joints == [1.77, 1.93]  # the description's
    law = DriveLaw(
        params.servo,
        params.tires,
        params.time_step_s,
        None,
        params.joint_stop_gains(),
        robot=robot,
    )
    drive, servos = mb.drive, mb.drive.GetSubsystemByName("servos")
    context = drive.CreateDefaultContext()
    rng = np.random.default_rng(11)
    stalled_seen = 0
    for _ in range(100):
        x = np.concatenate([rng.normal(size=2), [rng.uniform(-4, 4)], rng.uniform(-2.7, 2.7, 2)])
        x = np.concatenate([x, rng.normal(size=5)])
        v_ref, z = rng.normal(size=4), rng.normal(size=4) * 0.2
        timers = rng.uniform(0.0, 1.0, size=2)
        drive.GetInputPort("v_ref").FixValue(context, v_ref)
        drive.GetInputPort("robot_state").FixValue(context, x)
        servos.GetMyMutableContextFromRoot(context).SetDiscreteState(np.concatenate([z, timers]))
        force, z_next, effort, stalled = drive_step(law, v_ref, x, z)
        np.testing.assert_allclose(
            drive.GetOutputPort("generalized_force").Eval(context), force, rtol=1e-12, atol=1e-9
        )
        np.testing.assert_allclose(drive.GetOutputPort("servo_effort").Eval(context), effort)
        next_state = servos.EvalUniquePeriodicDiscreteUpdate(
            servos.GetMyContextFromRoot(context)
        ).value()
        np.testing.assert_allclose(next_state[:4], z_next, rtol=1e-12, atol=1e-15)
        np.testing.assert_allclose(next_state[4:], np.where(stalled, timers + law.dt, 0.0))
        stalled_seen += int(np.sum(stalled))
    assert stalled_seen > 3


def test_parameters_of_the_wrong_size_for_the_robot_are_refused(arm2_models):
    robot = arm2_models
    multibody = robot_plant_params(robot, "multibody")
    multibody.servo.kp_joints = [1.0, 1.0, 1.0]  # 3 gains for 2 joints
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_joints must have 2"):
        RobotConfig(ARM2, multibody).validate(robot)
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_joints must have 2"):
        load_scenario([], ["robot.plant.servo.kp_joints=[1.0, 1.0, 1.0]"], robot=ARM2)
    reduced = robot_plant_params(robot, "reduced")
    reduced.joint_time_constants_s = [0.1] * 3
    with pytest.raises(ValueError, match=r"robot\.plant\.joint_time_constants_s must have 2"):
        RobotConfig(ARM2, reduced).validate(robot)
    with pytest.raises(ValueError, match=r"robot\.plant\.joint_time_constants_s must have 2"):
        load_scenario(
            [],
            ["robot.plant=reduced", "robot.plant.joint_time_constants_s=[0.1, 0.1, 0.1]"],
            robot=ARM2,
        )


def test_reduced_plants_of_a_two_joint_robot(arm2_models):
    for robot_class in (ReducedRobot, SymbolicReducedRobot):
        plant = robot_class(robot_plant_params(arm2_models, "reduced"), arm2_models)
        assert plant.GetInputPort("v_ref").size() == 4
        assert plant.GetOutputPort("state").size() == 9
        np.testing.assert_array_equal(plant.joint_time_constants_s, [0.05, 0.05])


# ---------------------------------------------------------------------------------------
# Omnidirectional platform
# ---------------------------------------------------------------------------------------


def _omni_step(channel: int, step: float, duration_s: float = 1.5):
    robot = load_robot(OMNI)
    builder = DiagramBuilder()
    params = robot_plant_params(robot, "multibody")
    mb = add_multibody_robot(builder, builder.AddSystem(SceneGraph()), params, robot)
    builder.ExportInput(mb.drive.GetInputPort("v_ref"), "v_ref")
    log_v = LogVectorOutput(mb.drive.GetOutputPort("v"), builder, 1e-3)
    log_q = LogVectorOutput(mb.drive.GetOutputPort("q"), builder, 1e-3)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    mb.set_state(context, np.array([0.0, 0.0, 0.4, 0.0, 0.6155, -1.2310]), np.zeros(6))
    v_ref = np.zeros(6)
    v_ref[channel] = step
    diagram.GetInputPort("v_ref").FixValue(context, v_ref)
    simulator.AdvanceTo(duration_s)
    log = log_v.FindLog(context)
    return log.sample_times(), log.data().T, log_q.FindLog(context).data().T


@pytest.mark.parametrize(
    ("channel", "step", "max_settling_s"),
    [(0, 0.3, 1.0), (1, 0.3, 1.0), (1, -0.4, 1.0), (2, 0.5, 0.7)],  # designs: 0.7, 0.7, 0.5 s
)
def test_omnidirectional_platform_step_responses(channel, step, max_settling_s):
    t, v, q = _omni_step(channel, step)
    e = (v[:, channel] - step) / step
    assert np.max(e) < 0.02  # no overshoot beyond 2 %
    outside = np.nonzero(np.abs(e) > 0.02)[0]
    settling = t[outside[-1] + 1]
    assert 0.2 < settling < max_settling_s
    others = [i for i in range(3) if i != channel]
    assert np.max(np.abs(v[:, others])) < 0.02 * abs(step)  # the channels are decoupled
    if channel == 1:  # v_y moves P's origin along +y of P (ψ = 0.4)
        displacement = q[-1, :2] - q[0, :2]
        lateral = np.array([-np.sin(0.4), np.cos(0.4)])
        assert displacement @ lateral == pytest.approx(np.trapezoid(v[:, 1], t), rel=1e-3)
        assert abs(displacement @ [np.cos(0.4), np.sin(0.4)]) < 1e-3


def test_omnidirectional_robot_is_refused_by_identification():
    with pytest.raises(
        ValueError, match=r"mmvs identify: robot 'pioneer_omni' is omnidirectional"
    ):
        identify(robot=OMNI, duration_s=1.0, validation_duration_s=1.0)
    robot = load_robot(OMNI)
    _, ports = make_robot_diagram(robot, robot_plant_params(robot, "multibody"))
    assert ports.v_ref.size() == 6 and ports.v.size() == 6 and ports.q.size() == 6


def test_the_omnidirectional_reduced_plant_in_cpp_equals_the_numpy_reference():
    """Both reduced plants of an omnidirectional robot: its sizes, and the C++ derivatives
    equal to the numpy ones at random states (every clamp and the coupled M̄)."""
    robot = load_robot(OMNI)
    params = robot_plant_params(robot, "reduced")
    reference, symbolic = ReducedRobot(params, robot), SymbolicReducedRobot(params, robot)
    assert reference.GetInputPort("v_ref").size() == 6
    assert symbolic.GetOutputPort("state").size() == 12
    np.testing.assert_array_equal(reference.chi, robot.description.plants.reduced.chi)
    np.testing.assert_array_equal(reference.chi, robot.reference_chi())
    dynamics = symbolic.GetSubsystemByName("dynamics")
    rng = np.random.default_rng(4)
    for _ in range(50):
        x = np.concatenate([rng.uniform(-1, 1, 3), rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 6)])
        v_ref = rng.uniform(-1.2, 1.2, 6)
        expected = _reference_derivatives(reference, x, v_ref)
        context = dynamics.CreateDefaultContext()
        context.SetContinuousState(x)
        dynamics.get_input_port().FixValue(context, v_ref)
        got = dynamics.EvalTimeDerivatives(context).CopyToVector()
        np.testing.assert_allclose(got, expected, rtol=1e-12, atol=1e-12)


def _reference_derivatives(plant, x, v_ref):
    context = plant.CreateDefaultContext()
    context.SetContinuousState(x)
    plant.GetInputPort("v_ref").FixValue(context, v_ref)
    return plant.EvalTimeDerivatives(context).CopyToVector()


def test_the_omnidirectional_reduced_plant_moves_sideways_as_its_model():
    """A lateral step on the decoupled nominal model (χ4..8 = 0): v_y(t) = r (1 − e^{−t χ10/χ2})
    / χ10, and P's origin moves along +y of P."""
    chi = [0.2, 0.25, 0.1, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.1, 1.0]
    robot = load_robot(OMNI)
    plant = SymbolicReducedRobot(reduced_params(robot, chi=chi), robot)
    simulator = Simulator(plant)
    context = simulator.get_mutable_context()
    plant.set_state(context, [0.0, 0.0, 0.4, 0.0, 0.6155, -1.2310], np.zeros(6))
    r = 0.3
    plant.GetInputPort("v_ref").FixValue(context, [0.0, r, 0.0, 0.0, 0.0, 0.0])
    simulator.get_mutable_integrator().set_target_accuracy(1e-9)
    simulator.AdvanceTo(0.5)
    v = plant.GetOutputPort("v").Eval(context)
    expected = r / 1.1 * (1.0 - np.exp(-0.5 * 1.1 / 0.25))
    assert v[1] == pytest.approx(expected, rel=1e-6)
    assert abs(v[0]) < 1e-12 and abs(v[2]) < 1e-12
    q = plant.GetOutputPort("q").Eval(context)
    assert q[:2] @ [np.cos(0.4), np.sin(0.4)] == pytest.approx(0.0, abs=1e-12)
    assert q[:2] @ [-np.sin(0.4), np.cos(0.4)] > 0.0


def test_an_excitation_above_the_robots_limits_is_refused():
    with pytest.raises(ValueError, match=r"excitation\.u_amplitude_m_s = 0\.8 exceeds"):
        run_excitation(
            PIONEER,
            "reduced",
            1.0,
            seed=0,
            excitation_params=ExcitationParams(u_amplitude_m_s=0.8),
        )
