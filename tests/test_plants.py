"""Tests of the robot-plant factory: same ports for both plants, state, geometry, bad input."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from paper_robot import PIONEER, reduced_params
from pydrake.geometry import SceneGraph
from pydrake.math import RigidTransform
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, PortDataType

from mmvs_drake.robot import package
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import add_floor, add_obstacle, add_target
from mmvs_drake.robot.plant_params import ServoParams
from mmvs_drake.robot.plants import (
    PLANT_NAMES,
    RobotConfig,
    RobotPorts,
    add_robot,
    make_robot_diagram,
    robot_plant_params,
)
from mmvs_drake.scenarios.scenario import load_scenario

REPO = Path(__file__).resolve().parents[1]
Q0 = np.array([0.4, -0.3, 0.5, 0.3, 0.6, -1.1])
V0 = np.array([0.2, 0.3, 0.1, -0.05, 0.08])


@pytest.fixture(scope="module")
def kinematics() -> RobotKinematics:
    return RobotKinematics(PIONEER)


def plant(name: str):
    """The paper's robot's own parameters of its plant ``name``."""
    return robot_plant_params(PIONEER, name)


def _camera_pose_from_scene_graph(diagram, ports: RobotPorts, context) -> RigidTransform:
    """X_WC from the SceneGraph's pose of camera_link and the camera frame's fixed offset."""
    query = diagram.GetOutputPort("query_object").Eval(context)
    plant = ports.plant
    body = plant.GetBodyByName("camera_link", ports.instance)
    X_WL = query.GetPoseInWorld(plant.GetBodyFrameIdOrThrow(body.index()))
    frame = ports.robot.description.camera_frame
    X_LC = plant.GetFrameByName(frame, ports.instance).GetFixedPoseInBodyFrame()
    return X_WL @ X_LC


def _port_signature(diagram):
    def describe(port):
        if port.get_data_type() == PortDataType.kVectorValued:
            return (port.get_name(), port.size())
        return (port.get_name(), "abstract")

    inputs = [describe(diagram.get_input_port(i)) for i in range(diagram.num_input_ports())]
    outputs = [describe(diagram.get_output_port(i)) for i in range(diagram.num_output_ports())]
    return inputs, outputs


def test_both_plants_have_the_same_ports_names_and_sizes():
    signatures = {}
    for name in PLANT_NAMES:
        diagram, ports = make_robot_diagram(PIONEER, plant(name), add_scene=add_floor)
        signatures[name] = _port_signature(diagram)
        assert ports.kind == name
        assert ports.v_ref.size() == 5 and ports.q.size() == 6 and ports.v.size() == 5
        context = diagram.CreateDefaultContext()
        assert isinstance(ports.X_WC.Eval(context), RigidTransform)
    assert signatures["multibody"] == signatures["reduced"]
    inputs, outputs = signatures["multibody"]
    assert inputs == [("v_ref", 5)]
    assert outputs[:3] == [("q", 6), ("v", 5), ("X_WC", "abstract")]


def test_add_robot_ports_are_the_same_in_a_users_builder():
    sizes = {}
    for name in PLANT_NAMES:
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        ports = add_robot(builder, scene_graph, PIONEER, plant(name))
        sizes[name] = (
            ports.v_ref.get_name(),
            ports.v_ref.size(),
            ports.q.get_name(),
            ports.q.size(),
            ports.v.get_name(),
            ports.v.size(),
            ports.X_WC.get_name(),
        )
        systems = builder.GetSystems()
        # "multibody": the plant is a system of the diagram; "reduced": it is kinematic only.
        assert (ports.plant in systems) == (name == "multibody")
    assert sizes["multibody"] == sizes["reduced"] == ("v_ref", 5, "q", 6, "v", 5, "X_WC")


def test_add_robot_uses_the_kinematics_it_is_given():
    kinematics = RobotKinematics(PIONEER)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    add_robot(builder, scene_graph, PIONEER, plant("reduced"), kinematics=kinematics)
    assert builder.GetSubsystemByName("robot_camera_pose")._kinematics is kinematics
    husky = load_robot("husky_ur5e")
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(ValueError, match="kinematics of the robot 'pioneer_cyton' given for"):
        add_robot(
            builder,
            scene_graph,
            husky,
            robot_plant_params(husky, "reduced"),
            kinematics=kinematics,
        )


@pytest.mark.parametrize("name", PLANT_NAMES)
def test_set_initial_state_sets_q_and_v(name, kinematics):
    diagram, ports = make_robot_diagram(PIONEER, plant(name))
    context = diagram.CreateDefaultContext()
    ports.set_initial_state(context, Q0, V0)
    np.testing.assert_allclose(ports.q.Eval(context), Q0, atol=1e-12)
    np.testing.assert_allclose(ports.v.Eval(context), V0, atol=1e-12)
    X_WC = ports.X_WC.Eval(context)
    np.testing.assert_allclose(X_WC.GetAsMatrix4(), kinematics.X_WC(Q0).GetAsMatrix4(), atol=1e-12)
    if name == "multibody":  # no side slip: the plant's velocities are N(q0) v0
        plant_context = ports.plant.GetMyContextFromRoot(context)
        v_plant = ports.plant.GetVelocities(plant_context, ports.instance)
        psi = Q0[2]
        np.testing.assert_allclose(v_plant[:2], V0[0] * np.array([np.cos(psi), np.sin(psi)]))


@pytest.mark.parametrize("name", PLANT_NAMES)
def test_geometry_poses_follow_q_and_the_camera_pose_matches_the_kinematics(name, kinematics):
    diagram, ports = make_robot_diagram(PIONEER, plant(name), add_scene=add_floor)
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    ports.set_initial_state(context, Q0, np.zeros(5))
    ports.v_ref.FixValue(context, V0)
    for t in (0.0, 0.4, 0.8):
        simulator.AdvanceTo(t)
        q = ports.q.Eval(context)
        expected = kinematics.X_WC(q).GetAsMatrix4()
        from_scene = _camera_pose_from_scene_graph(diagram, ports, context).GetAsMatrix4()
        np.testing.assert_allclose(from_scene, expected, atol=1e-9)
        np.testing.assert_allclose(ports.X_WC.Eval(context).GetAsMatrix4(), expected, atol=1e-12)
    assert np.linalg.norm(q[:2] - Q0[:2]) > 0.05  # the robot moved


def test_obstacles_collide_with_the_multibody_robot_only():
    """Driving into a wall-like post: the multibody platform stops at it, the reduced passes."""

    def scene(plant):
        add_floor(plant)
        add_obstacle(plant, (1.2, 0.0), 0.2, 0.35)

    front = 0.254  # half the chassis collision box's length
    reached = {}
    for name in PLANT_NAMES:
        diagram, ports = make_robot_diagram(PIONEER, plant(name), add_scene=scene)
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        ports.set_initial_state(context, np.array([0, 0, 0, 0, 0.6, -1.2]), np.zeros(5))
        ports.v_ref.FixValue(context, np.array([0.3, 0, 0, 0, 0]))
        simulator.AdvanceTo(5.0)
        reached[name] = ports.q.Eval(context)[0]
    assert reached["multibody"] + front < 1.0 + 0.01  # stopped at the post's face (x = 1.0)
    assert reached["multibody"] + front > 1.0 - 0.05
    assert reached["reduced"] > 1.2  # past the post's centre: no contact in the reduced model


def test_unknown_plant_name_is_refused_naming_the_field_and_the_choices(tmp_path):
    with pytest.raises(
        ValueError, match=r"robot\.plant must be one of \['multibody', 'reduced'\]"
    ):
        load_scenario([], ["robot.plant=bogus"])
    path = tmp_path / "wheeled.yaml"
    path.write_text("robot:\n  plant: wheeled\n")
    with pytest.raises(ValueError, match=r"wheeled\.yaml: robot\.plant .*got 'wheeled'"):
        load_scenario(str(path))
    path.write_text("robot:\n  plant: !Wheeled {}\n")
    with pytest.raises(ValueError, match=r"robot\.plant: unknown tag !Wheeled"):
        load_scenario(str(path))


def test_a_plant_given_by_name_to_add_robot_is_refused_naming_the_field():
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(ValueError, match=r"robot\.plant"):
        add_robot(builder, scene_graph, PIONEER, "wheeled")


def test_non_positive_servo_gain_in_the_config_is_refused_naming_the_gain():
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_platform must be pos"):
        load_scenario([], ["robot.plant.servo.kp_platform=[155, -1.0]"])
    with pytest.raises(ValueError, match=r"servo\.kp_platform must be positive definite"):
        ServoParams(kp_platform=[155.0, -1.0])
    # A gain list of the wrong size for the robot (2 platform channels) is refused.
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_platform must have 2"):
        load_scenario([], ["robot.plant.servo.kp_platform=[155, 10.7, 3.0]"])
    params = plant("multibody")
    params.servo.kp_platform = [155.0, 10.7, 3.0]
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_platform must have 2"):
        RobotConfig(PIONEER.name, params).validate(PIONEER)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(ValueError, match=r"robot\.plant\.servo\.kp_platform must have 2"):
        add_robot(builder, scene_graph, PIONEER, params)


def test_the_config_names_the_robot():
    assert RobotConfig().name == "pioneer_cyton"
    assert load_scenario([]).robot.name == "pioneer_cyton"
    assert load_scenario([]).robot_model() is load_robot("pioneer_cyton")
    with pytest.raises(FileNotFoundError, match=r"unknown robot 'no_such_robot'"):
        load_scenario([], robot="no_such_robot")


@pytest.mark.parametrize("name", PLANT_NAMES)
def test_missing_model_file_is_reported_by_name(name, monkeypatch, tmp_path):
    # The reduced plant's χ given inline: its χ file is in the (patched) models folder too.
    params = (
        plant(name)
        if name == "multibody"
        else reduced_params(chi=[float(x) for x in PIONEER.reference_chi()])
    )
    monkeypatch.setattr(package, "MODELS_DIR", tmp_path)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(FileNotFoundError, match=r"mobile_manipulator\.sdf"):
        add_robot(builder, scene_graph, PIONEER, params)


def test_models_dir_environment_variable_pointing_at_an_empty_dir(tmp_path):
    # The package, the robot descriptions and their χ files are there; the robot's model
    # is not.
    (tmp_path / "package.xml").write_text((package.MODELS_DIR / "package.xml").read_text())
    for path in package.MODELS_DIR.glob("*_chi.yaml"):
        (tmp_path / path.name).write_text(path.read_text())
    (tmp_path / "robots").mkdir()
    for path in (package.MODELS_DIR / "robots").glob("*.yaml"):
        (tmp_path / "robots" / path.name).write_text(path.read_text())
    code = (
        "from mmvs_drake.robot.description import load_robot\n"
        "from mmvs_drake.robot.plants import make_robot_diagram, robot_plant_params\n"
        "robot = load_robot('pioneer_cyton')\n"
        "make_robot_diagram(robot, robot_plant_params(robot, 'reduced'))\n"
    )
    env = dict(os.environ, MMVS_MODELS_DIR=str(tmp_path), PYTHONPATH=str(REPO))
    result = subprocess.run(
        [sys.executable, "-c", code], env=env, capture_output=True, text=True, timeout=120
    )
    assert result.returncode != 0
    assert "FileNotFoundError" in result.stderr
    assert str(tmp_path / "mobile_manipulator.sdf") in result.stderr


@pytest.mark.parametrize("name", PLANT_NAMES)
def test_scene_with_degrees_of_freedom_is_refused(name):
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    with pytest.raises(ValueError, match="add_scene must add only welded"):
        add_robot(builder, scene_graph, PIONEER, plant(name), add_scene=add_target)
