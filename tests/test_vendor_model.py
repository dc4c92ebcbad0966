"""A robot from a vendor's published description, unedited (docs/robots.md#bring-your-own-robot).

``tests/data/tiny_robot.yaml`` describes ``tests/data/tiny_vendor/``: a ROS package whose
URDF names its meshes by its own ``package://`` URLs and relative paths, has an STL
collision mesh, a visual mesh that is not shipped, a continuous wheel to lock, a
prismatic lift, a continuous pan, no ``<transmission>`` and no camera frame. The
shipped ``stretch_se3`` is the published one (its files' hashes are checked here).
"""

import hashlib
import shutil
from pathlib import Path

import numpy as np
import pytest
from pydrake.common.eigen_geometry import AngleAxis
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, MultibodyPlant
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.experiments.cli import main
from mmvs_drake.robot import check, model_file
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.kinematics import RobotKinematics, look_direction
from mmvs_drake.robot.limits import arm_payload_capacity_kg, robot_limits
from mmvs_drake.robot.models import (
    add_mobile_manipulator,
    add_obstacle,
    arm_actuators,
    filter_self_collisions,
    self_contacts,
)
from mmvs_drake.robot.package import MODELS_DIR
from mmvs_drake.robot.plant_params import pi_servo_gains
from mmvs_drake.robot.range_sensor import RangeSensor, RangeSensorParams

DATA = Path(__file__).parent / "data"
TINY = str(DATA / "tiny_robot.yaml")
URDF = DATA / "tiny_vendor" / "tiny_description" / "urdf" / "tiny.urdf"


@pytest.fixture(scope="module")
def tiny():
    return load_robot(TINY)


def _plant(robot):
    plant = MultibodyPlant(0.0)
    instance = add_mobile_manipulator(plant, robot)
    plant.Finalize()
    return plant, instance


def test_the_vendors_meshes_resolve_convert_and_stay_unedited(tmp_path, monkeypatch):
    """package:// and relative URLs become file:// URLs; the STL becomes a cached OBJ outside
    the package; the missing visual is dropped; the vendor's file is byte-identical."""
    monkeypatch.setenv("MMVS_CACHE_DIR", str(tmp_path / "cache"))
    before = URDF.read_bytes()
    packages = model_file.model_package_map(URDF)
    assert "tiny_description" in packages.GetPackageNames()
    prepared = model_file.prepare_urdf(URDF, packages)
    assert URDF.read_bytes() == before
    sources = {source.name for source, _ in prepared.converted}
    assert sources == {"cube.stl"} and len(prepared.converted) == 2  # both STL collisions
    for _, obj in prepared.converted:
        assert obj.suffix == ".obj" and obj.is_relative_to(tmp_path / "cache")
        assert f'filename="{obj.as_uri()}"' in prepared.text
    assert prepared.dropped == ["base.dae (not shipped)"]
    assert "package://" not in prepared.text and "../meshes" not in prepared.text
    assert prepared.effort_limits == {"lift_joint": 80.0, "pan_joint": 5.0, "tilt_joint": 5.0}
    assert prepared.joint_types["pan_joint"] == "continuous"
    # The OBJ is the STL's cube, scaled as the URDF says by Drake's parser.
    vertices = [line.split()[1:] for line in obj.read_text().splitlines() if line.startswith("v ")]
    assert np.allclose(np.abs(np.array(vertices, dtype=float)), 0.5)


def test_an_unknown_package_names_itself_and_ros_package_path_resolves_it(tmp_path, monkeypatch):
    vendor = tmp_path / "ws" / "other_description"
    shutil.copytree(DATA / "tiny_vendor" / "tiny_description", tmp_path / "tiny_description")
    model = tmp_path / "tiny_description" / "urdf" / "tiny.urdf"
    model.write_text(
        model.read_text().replace(
            "package://tiny_description/meshes/cube.stl", "package://other_description/cube.stl"
        )
    )
    monkeypatch.delenv("ROS_PACKAGE_PATH", raising=False)
    with pytest.raises(ValueError, match=r"unknown package 'other_description'.*ROS_PACKAGE_PATH"):
        model_file.prepare_urdf(model, model_file.model_package_map(model))
    vendor.mkdir(parents=True)
    (vendor / "package.xml").write_text(
        (DATA / "tiny_vendor" / "tiny_description" / "package.xml")
        .read_text()
        .replace("tiny_description", "other_description")
    )
    shutil.copy(DATA / "tiny_vendor" / "tiny_description" / "meshes" / "cube.stl", vendor)
    monkeypatch.setenv("ROS_PACKAGE_PATH", str(tmp_path / "ws"))
    monkeypatch.setenv("MMVS_CACHE_DIR", str(tmp_path / "cache"))
    prepared = model_file.prepare_urdf(model, model_file.model_package_map(model))
    assert (vendor / "cube.stl") in {source for source, _ in prepared.converted}


def test_a_locked_joint_is_a_weld_at_its_value(tiny):
    plant, instance = _plant(tiny)
    assert plant.num_positions() == tiny.num_q  # the wheel no longer moves
    assert plant.GetJointByName("wheel_joint", instance).type_name() == "weld"
    context = plant.CreateDefaultContext()
    base = plant.GetBodyByName("base", instance).body_frame()
    wheel = plant.GetBodyByName("wheel", instance).body_frame()
    X_BW = wheel.CalcPose(context, base)
    expected = RigidTransform(AngleAxis(0.3, [0.0, 1.0, 0.0]), [0.0, 0.2, 0.05])
    assert X_BW.IsNearlyEqualTo(expected, 1e-12)


def test_the_camera_mount_adds_the_camera_frame(tiny):
    kinematics = RobotKinematics(tiny)
    X_WC = kinematics.X_WC(tiny.home_q())
    # tilt at (0.2, 0, 0.3 + 0.2 + 0.05); C 0.05 m ahead of it, looking along +x of W.
    np.testing.assert_allclose(X_WC.translation(), [0.25, 0.0, 0.55], atol=1e-12)
    np.testing.assert_allclose(X_WC.rotation().col(2), [1.0, 0.0, 0.0], atol=1e-12)
    np.testing.assert_allclose(X_WC.rotation().col(0), [0.0, -1.0, 0.0], atol=1e-12)  # right
    assert look_direction(X_WC.rotation().matrix()) == pytest.approx((0.0, 0.0), abs=1e-12)


def test_actuators_are_made_from_the_effort_limits_and_named_after_their_joints(tiny):
    plant, instance = _plant(tiny)
    actuators = arm_actuators(plant, instance, tiny)
    assert [a.name() for a in actuators] == list(tiny.arm_joints)
    assert [a.effort_limit() for a in actuators] == [80.0, 5.0, 5.0]


def test_prismatic_and_continuous_joints_have_their_units(tiny):
    limits = robot_limits(tiny)
    assert limits.joint_types == ("prismatic", "revolute", "revolute")
    assert limits.joint_position_units == ("m", "rad", "rad")
    assert limits.joint_effort_units == ("N", "N·m", "N·m")
    assert limits.joint_lower_rad[1] == -np.inf and limits.joint_upper_rad[1] == np.inf
    np.testing.assert_array_equal(limits.joint_upper_rad[[0, 2]], [0.5, 1.0])


def test_the_payload_capacity_of_a_lift_is_its_force_less_the_arm(tiny):
    """The lift carries the arm (2 + 0.5 + 0.3 kg) and the payload at every pose: capacity
    = (80 N / 2 − 2.8 kg · g) / g; the pan and tilt carry less (their levers)."""
    capacity, joint = arm_payload_capacity_kg(tiny)
    g = 9.81
    assert joint == "lift_joint"
    assert capacity == pytest.approx((80.0 / 2 - 2.8 * g) / g, rel=1e-9)


def test_a_joint_without_effort_is_refused_in_its_units(tmp_path):
    shutil.copytree(DATA / "tiny_vendor", tmp_path / "tiny_vendor")
    model = tmp_path / "tiny_vendor" / "tiny_description" / "urdf" / "tiny.urdf"
    model.write_text(model.read_text().replace('effort="80" ', ""))
    text = Path(TINY).read_text().replace("name: tiny_robot", "name: tiny_no_effort")
    (tmp_path / "tiny_no_effort.yaml").write_text(text)
    robot = load_robot(str(tmp_path / "tiny_no_effort.yaml"))
    with pytest.raises(ValueError, match=r"'lift_joint' has no actuator.*in N\)"):
        robot_limits(robot)


def test_the_robots_own_links_never_collide_by_default(tiny):
    """At a pose where the tilt link's box is inside the base's hull, Drake's own filter
    (adjacent bodies) leaves base–tilt in contact; the robot's plant filters all pairs."""
    q = tiny.home_q()
    q[3] = -0.25  # the lift below its limit: tilt at z = 0.1 m, inside the base (0–0.2 m)
    assert any(pair.startswith("base–tilt") for pair in self_contacts(tiny, q))
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.001)
    instance = add_mobile_manipulator(plant, tiny)
    plant.Finalize()
    filter_self_collisions(plant, scene_graph, instance, tiny)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant.SetPositions(plant.GetMyMutableContextFromRoot(context), q)
    query = scene_graph.get_query_output_port().Eval(scene_graph.GetMyContextFromRoot(context))
    assert query.ComputePointPairPenetration() == []


def test_the_range_sensor_reads_the_obstacle_and_never_the_robots_meshes(tiny):
    """The robot's hulls (converted meshes) are proximity geometry the laser must not query:
    the reading is the cylinder's closed form, 1.0 − 0.1 (laser) − 0.15 (radius)."""
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    add_mobile_manipulator(plant, tiny)
    add_obstacle(plant, (1.0, 0.0), 0.15, 0.5)
    plant.Finalize()
    sensor = builder.AddSystem(RangeSensor(RangeSensorParams(), tiny))
    builder.Connect(scene_graph.get_query_output_port(), sensor.GetInputPort("geometry_query"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    sensor_context = sensor.GetMyContextFromRoot(context)
    sensor.GetInputPort("q").FixValue(sensor_context, tiny.home_q())
    sensor_context.SetDiscreteState(sensor.EvalUniquePeriodicDiscreteUpdate(sensor_context))
    assert sensor.GetOutputPort("distance_m").Eval(sensor_context)[0] == pytest.approx(0.75)
    assert sensor.GetOutputPort("incidence_rad").Eval(sensor_context)[0] == pytest.approx(0.0)


@pytest.mark.parametrize("damping", [0.0, 0.5, 5.0, 500.0])
def test_the_servo_rule_never_gives_a_negative_gain(damping):
    """kp > 0 and a double pole at −max(a, b/m) for any damping (the issue's b = 5 with
    2am = 1.2 among them)."""
    m, a = 0.03, 20.0
    kp, ki, pole = pi_servo_gains(m, damping, a)
    assert kp > 0 and ki > 0 and pole == pytest.approx(max(a, damping / m))
    roots = np.roots([m, kp + damping, ki])
    np.testing.assert_allclose(roots, [-pole, -pole], rtol=1e-6)


def test_mmvs_check_passes_a_good_robot_and_names_the_field_of_a_bad_one(tmp_path, capsys):
    assert main(["check", "--robot", TINY, "--static"]) == 0
    out = capsys.readouterr().out
    assert out.rstrip().endswith("ready")
    assert "lift_joint prismatic [0, 0.5] m, 0.3 m/s, 80 N" in out
    assert "pan_joint revolute continuous" in out
    # A camera mounted looking at the floor.
    shutil.copytree(DATA / "tiny_vendor", tmp_path / "tiny_vendor")
    text = (
        Path(TINY)
        .read_text()
        .replace("name: tiny_robot", "name: tiny_floor")
        .replace("deg: [-90.0, 0.0, -90.0]", "deg: [180.0, 0.0, -90.0]")
    )
    (tmp_path / "tiny_floor.yaml").write_text(text)
    assert main(["check", "--robot", str(tmp_path / "tiny_floor.yaml"), "--static"]) == 1
    out = capsys.readouterr().out
    assert "✗ home_arm_angles: the camera" in out and "-90.0° above the horizontal" in out
    assert out.rstrip().endswith("not ready: 2 problem(s) to fix")


def test_mmvs_list_marks_a_robot_whose_check_failed(tmp_path, monkeypatch, tiny):
    monkeypatch.setenv("MMVS_CACHE_DIR", str(tmp_path))
    assert check.quick_problem(TINY) == ""
    report = check.CheckReport(robot=tiny.name)
    report.add("error", "plants.multibody", "3 s drive: lift_joint moved 0.0036 m of 0.036 m")
    check._store_verdict(tiny, report)
    assert (
        check.quick_problem(TINY)
        == "plants.multibody: 3 s drive: lift_joint moved 0.0036 m of 0.036 m"
    )


def test_the_stretch_files_are_the_vendors():
    """Every file of models/hello_robot_stretch_urdf/ but our README is listed with its
    upstream SHA-256 in the robot's description, and matches it."""
    robot = load_robot("stretch_se3")
    listed = robot.description.vendor_files_sha256
    root = MODELS_DIR / "hello_robot_stretch_urdf"
    shipped = {
        str(p.relative_to(MODELS_DIR))
        for p in root.rglob("*")
        if p.is_file() and p.name != "README.md" and "__pycache__" not in p.parts
    }
    assert shipped == set(listed)
    for relative, digest in listed.items():
        assert hashlib.sha256((MODELS_DIR / relative).read_bytes()).hexdigest() == digest
    assert robot_limits(robot).joint_types == ("prismatic", "prismatic", "revolute", "revolute")
