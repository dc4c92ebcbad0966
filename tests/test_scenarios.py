"""Scenarios: loading, overrides, errors that name the key, the solved target placement."""

import re

import numpy as np
import pytest

from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.scenarios.placement import features_of_target
from mmvs_drake.scenarios.scenario import (
    available_scenarios,
    load_scenario,
    reference_chi,
    resolve_scenario,
    scenario_yaml,
)

PAPER = {
    "experiment1": {"xi0": [-162, -70, 68], "xi_d": [0, -60, 65]},
    "experiment2": {"xi0": [156, 22, 134], "xi_d": [0, -50, 50]},
}


def test_the_experiments_ship():
    assert {"experiment1", "experiment2"} <= set(available_scenarios())


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_experiments_hold_the_papers_values(name):
    # The robot-sized published values (D, L_D, H) are the paper's robot's
    # (models/robots/pioneer_cyton.yaml), filled in when the scenario is resolved.
    s = resolve_scenario(load_scenario(name))
    np.testing.assert_array_equal(s.xi0_px, PAPER[name]["xi0"])
    np.testing.assert_array_equal(s.kinematic.xi_d, PAPER[name]["xi_d"])
    np.testing.assert_allclose(s.kinematic.K, [0.12] * 3)
    np.testing.assert_allclose(s.kinematic.L_K, [0.15] * 3)
    np.testing.assert_allclose(s.kinematic.D, [0.14, 0.2, 0.02, 0.02, 0.02])
    np.testing.assert_allclose(s.kinematic.L_D, [0.7, 1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(s.adaptive.H, [33.4, 16.7])
    assert s.adaptive.adaptation == "platform"
    assert s.initial_chi_error == pytest.approx(0.25)
    # θd is our arm's maximizer of the manipulability (the paper's is for the Cyton).
    np.testing.assert_allclose(
        s.kinematic.theta_d, RobotKinematics().optimal_arm_angles(), atol=1e-3
    )
    if name == "experiment1":
        np.testing.assert_allclose(s.q0, [0, 0, 0, -0.18, 0, 0])
        assert not s.kinematic.use_obstacle_avoidance and not s.obstacle_scene.enabled
    else:
        assert s.kinematic.use_obstacle_avoidance and s.kinematic.use_manipulability
        assert s.obstacle_scene.enabled


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_target_placement_reproduces_the_papers_initial_features(name):
    s = load_scenario(name)
    kin = RobotKinematics()
    r = resolve_scenario(s, kinematics=kin)
    xi = features_of_target(
        kin, np.array(r.q0), np.array(r.target.initial_pose[:2]), r.target.mast_height_m, 550.0
    )
    np.testing.assert_allclose(xi, s.xi0_px, atol=1.0)
    # The markers clear the target's deck (0.237 m) and the mast stays within its joint range.
    assert 0.3 < r.target.mast_height_m < 1.5


def test_initial_parameter_error_is_25_percent_of_the_reference():
    s = resolve_scenario(load_scenario("experiment1"))
    np.testing.assert_allclose(s.adaptive.chi_hat0, 1.25 * reference_chi(s), rtol=1e-12)


def test_set_overrides_a_field_by_its_dotted_path():
    s = load_scenario("experiment2", ["kinematic.use_obstacle_avoidance=false", "seed=5"])
    assert s.kinematic.use_obstacle_avoidance is False
    assert s.seed == 5
    s = load_scenario("experiment1", ["target.speed_mps=0.2", "robot.plant=reduced"])
    assert s.target.speed_mps == pytest.approx(0.2)
    assert s.robot.plant == "reduced"


def test_unknown_key_is_named():
    with pytest.raises(ValueError, match="no_such_gain"):
        load_scenario("experiment1", ["kinematic.no_such_gain=1.0"])


@pytest.mark.parametrize(
    "override,field",
    [
        ("kinematic.K=[0.1, -0.1, 0.1]", "kinematic.K"),
        ("kinematic.W=[1, 1, 1]", "kinematic.W"),
        ("adaptive.H=[0, 1]", "adaptive.H"),
        ("robot.plant=hovercraft", "robot.plant"),
        ("camera.config.focal=!FocalLength {x: 550, y: 500}", "camera.config.focal"),
        ("camera.config.fps=0", "camera.config.fps"),
        ("camera.config.center_x=319.5", "camera.config.center_x"),
        ("camera.config.output_delay=0.01", "camera.config.output_delay"),
        ("camera.latency_frames=-1", "camera.latency_frames"),
        ("reconstruction.marker_separation_m=0", "marker_separation_m"),
        ("kinematic.rate_hz=10", "kinematic.rate_hz cannot be set"),
        ("kinematic.offset_s=0.02", "kinematic.offset_s cannot be set"),
        ("kinematic.focal_px=500", "kinematic.focal_px cannot be set"),
        ("camera.config.fps=100", "must hold more than 6 plant steps"),
        ("camera_type=stereo", "camera_type"),
        ("duration_s=0", "duration_s"),
        ("robot.multibody.servo.kp_u=-1", "kp_u"),
    ],
)
def test_bad_values_are_named(override, field):
    with pytest.raises(ValueError, match=field):
        load_scenario("experiment1", [override])


def test_unknown_scenario_and_missing_file_are_named(tmp_path):
    with pytest.raises(FileNotFoundError, match="no_such_experiment"):
        load_scenario("no_such_experiment")
    with pytest.raises(FileNotFoundError, match="missing.yaml"):
        load_scenario(str(tmp_path / "missing.yaml"))


def test_scenario_from_a_user_file(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("name: mine\nduration_s: 3.0\ntarget:\n  speed_mps: 0.05\n")
    s = load_scenario(str(path))
    assert s.name == "mine" and s.duration_s == 3.0 and s.target.speed_mps == 0.05


def test_impossible_initial_features_are_reported():
    # Marker 1 is above marker 2 on the mast, so it cannot appear below it (v1 > v2).
    with pytest.raises(ValueError, match="xi0_px"):
        resolve_scenario(load_scenario("experiment1", ["xi0_px=[0, 50, -50]"]))


def test_an_override_error_names_the_override_not_the_file():
    with pytest.raises(ValueError) as err:
        load_scenario("experiment2", ["kinematic.K=[0.1, -0.1, 0.1]"])
    message = str(err.value)
    assert message.startswith("--set kinematic.K=[0.1, -0.1, 0.1]: kinematic.K")
    assert "experiment2.yaml" not in message


def test_layers_change_only_what_they_name(tmp_path):
    base = load_scenario("experiment2")
    layered = load_scenario("experiment2", ["camera.config.fps=50", "robot.plant=reduced"])
    assert layered.camera.config.fps == 50.0 and layered.robot.plant == "reduced"
    # Everything else of the nested configs is the file's (and the code defaults').
    assert layered.camera.config.width == base.camera.config.width
    assert len(layered.camera.config.renderer_class.lights) == 2
    assert layered.robot.multibody.plant_config.time_step == 0.002
    # A second file is a layer too.
    extra = tmp_path / "faster.yaml"
    extra.write_text("target:\n  speed_mps: 0.3\n")
    s = load_scenario(["experiment2", str(extra)])
    assert s.target.speed_mps == 0.3 and s.target.path == base.target.path


def test_derived_values_come_from_the_loop_timing():
    s = resolve_scenario(load_scenario("experiment2", ["camera.config.fps=50"]))
    assert s.kinematic.rate_hz == s.estimator.rate_hz == s.avoidance.rate_hz == 50.0
    # Stages of 2 ms after each capture (LoopTiming): estimator, avoidance, controller.
    assert s.estimator.offset_s == pytest.approx(0.002)
    assert s.avoidance.offset_s == pytest.approx(0.006)
    assert s.kinematic.offset_s == pytest.approx(0.008)
    assert s.adaptive.offset_s == pytest.approx(0.0)  # 10 ms mod the 10 ms period
    assert s.kinematic.focal_px == s.camera.config.focal_x() == 550.0


def test_a_resolved_scenario_dumps_to_yaml_that_loads_back(tmp_path):
    from mmvs_drake.scenarios.scenario import scenario_yaml

    s = load_scenario("experiment1", ["camera.config.fps=50"])
    path = tmp_path / "again.yaml"
    path.write_text(scenario_yaml(s))
    again = load_scenario(str(path))
    assert scenario_yaml(again) == scenario_yaml(s)


# --- bad input: one line that names the file or --set, the field and the value ------------------


@pytest.mark.parametrize(
    "override,message",
    [
        ("camera.config.fps=fast", "camera.config.fps: expected a float, got 'fast'"),
        ("duration_s=abc", "duration_s: expected a float, got 'abc'"),
        ("seed=1.5", "seed: expected an integer, got 1.5"),
        ("q0=abc", "q0: expected a list of floats, got 'abc'"),
        ("q0=[0, 0, 0, 0, x, 0]", "q0[4]: expected a float, got 'x'"),
        ("kinematic.use_manipulability=maybe", "expected true or false, got 'maybe'"),
        ("initial_chi_error=x", "initial_chi_error: expected a float or null, got 'x'"),
        ("name=3", "name: expected a string, got 3"),
        ("camera=3", "camera: expected a mapping of CameraSetup fields, got 3"),
        ("camera.config.focal=!FocalLength {x: a}", "camera.config.focal.x: expected a float"),
        ("camera.config.focal=!Focal {x: 1}", "unknown type tag !Focal; expected one of"),
        ("kinematic.k=1", "kinematic.k: unknown field (did you mean kinematic.K?)"),
        ("q0=[1, 2", "the value is not valid YAML at column 6: expected ',' or ']'"),
    ],
)
def test_a_wrong_value_names_its_field_and_value(override, message):
    with pytest.raises(ValueError) as err:
        load_scenario("experiment1", [override])
    text = str(err.value)
    assert text.startswith(f"--set {override}: ") and message in text
    assert "\n" not in text


def test_a_yaml_syntax_error_names_file_line_and_column(tmp_path):
    path = tmp_path / "broken.yaml"
    path.write_text("name: broken\nkinematic:\n  K: [0.1, 0.1\n  L_K: [1, 1, 1]\n")
    with pytest.raises(ValueError) as err:
        load_scenario(str(path))
    # PyYAML reports the flow sequence's problem where it found it: line 4, column 6.
    assert str(err.value) == (f"{path}:4:6: YAML syntax error: expected ',' or ']', but got ':'")


@pytest.mark.parametrize("text", ["", "# only a comment\n"])
def test_an_empty_scenario_file_is_an_error(tmp_path, text):
    path = tmp_path / "empty.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=rf"^{re.escape(str(path))}: the scenario is empty"):
        load_scenario(str(path))


def test_values_print_as_plain_numbers():
    with pytest.raises(ValueError) as err:
        load_scenario("experiment1", ["kinematic.K=[0.1, -0.1, 0.1]"])
    assert str(err.value).endswith("got [0.1, -0.1, 0.1]")
    assert "np.float64" not in str(err.value)


def test_an_unknown_field_lists_the_known_ones_of_its_owner(tmp_path):
    path = tmp_path / "typo.yaml"
    path.write_text("target:\n  speed: 0.3\n")
    with pytest.raises(ValueError) as err:
        load_scenario(str(path))
    text = str(err.value)
    assert text.startswith(f"{path}: target.speed: unknown field (did you mean target.")
    assert "the fields of target are initial_pose, mast_height_m, path, speed_mps" in text


def test_initial_view_problems_name_the_markers_out_of_view():
    from mmvs_drake.scenarios.scenario import initial_view_problems

    kin = RobotKinematics()
    assert initial_view_problems(resolve_scenario(load_scenario("experiment1"), kin), kin) == []
    # ξ(0) with u1 = 400 px: the placement puts both markers at u ≈ 400 px, beyond 640/2.
    s = resolve_scenario(load_scenario("experiment1", ["xi0_px=[400, -70, 68]"]), kin)
    problems = initial_view_problems(s, kin)
    assert [p.split(" of ")[0] for p in problems] == ["marker 1", "marker 2"]
    assert re.search(
        r"not in view at t = 0 \(at u = (399|400|401) px, v = -(69|70|71) px", problems[0]
    )
    assert problems[0].endswith("the image spans ±320 × ±240 px)")
    # Behind the camera: the target 1 m behind the robot.
    s = resolve_scenario(
        load_scenario("experiment1", ["xi0_px=[]", "target.initial_pose=[-1, 0, 0]"]), kin
    )
    problems = initial_view_problems(s, kin)
    assert len(problems) == 2 and "it is behind the camera, at depth -" in problems[0]


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_the_schema_walk_accepts_what_drake_loads(name):
    from mmvs_drake.scenarios.scenario import Scenario, scenario_path, scenario_yaml
    from mmvs_drake.yaml_check import parse_layer, schema_problem

    assert schema_problem(Scenario, parse_layer(scenario_path(name).read_text())) is None
    # Also a dump of every field that differs from the defaults (Drake's tags included).
    dumped = scenario_yaml(load_scenario(name, ["camera.config.focal=!FovDegrees {x: 60}"]))
    assert "!FovDegrees" in dumped
    assert schema_problem(Scenario, parse_layer(dumped)) is None


def test_another_robot_replaces_only_the_robot_sized_values():
    """--robot keeps every value of the file that is not robot-sized (e.g. the plant's
    step), drops the robot-sized ones for another robot, and changes nothing for the
    file's own robot; an indexed override starts from the robot's own list."""
    plain = load_scenario("experiment2")
    own = load_scenario("experiment2", robot="pioneer_cyton")
    assert scenario_yaml(own) == scenario_yaml(plain)
    other = load_scenario("experiment2", robot="husky_ur5e")
    assert other.robot.multibody.plant_config.time_step == 0.002
    assert other.camera.config.fps == plain.camera.config.fps
    assert other.kinematic.xi_d == plain.kinematic.xi_d and other.q0 == []
    assert other.kinematic.theta_d == [] and other.robot.name == "husky_ur5e"
    indexed = load_scenario("experiment2", ["q0[2]=0.1"], robot="husky_ur5e")
    home = load_robot("husky_ur5e").home_q()
    np.testing.assert_allclose(indexed.q0, [*home[:2], 0.1, *home[3:]])
    # --set robot.name=X is --robot X.
    assert scenario_yaml(load_scenario("experiment2", ["robot.name=husky_ur5e"])) == (
        scenario_yaml(other)
    )
