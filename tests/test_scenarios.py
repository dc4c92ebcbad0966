"""Scenarios: loading, overrides, errors that name the key, the solved target placement."""

import re

import numpy as np
import pytest
from pydrake.common.yaml import yaml_dump_typed

from mmvs_drake.control.visual_servo import PaperController
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.plant_params import MultibodyRobotParams, ReducedPlantParams
from mmvs_drake.scenarios.placement import features_of_target
from mmvs_drake.scenarios.scenario import (
    available_scenarios,
    load_scenario,
    place_target,
    reference_chi,
    scenario_yaml,
)
from mmvs_drake.scenarios.station import make_station
from mmvs_drake.vision.camera_config import RenderedCameraModel
from mmvs_drake.vision.estimator import FIXED_GAINS, derived_gains
from mmvs_drake.vision.reconstruction import target_point_noise_std_m

PIONEER = load_robot("pioneer_cyton")
KIN = RobotKinematics(PIONEER)


def block_params(scenario):
    """The paper's controller's block parameters of ``scenario`` as its station gives them."""
    station = make_station(scenario)
    return PaperController(scenario.controller.config, station.info).block_params()


PAPER = {
    "experiment1": {"xi0": [-162, -70, 68], "xi_d": [0, -60, 65]},
    "experiment2": {"xi0": [156, 22, 134], "xi_d": [0, -50, 50]},
}


def test_the_experiments_ship():
    assert {"experiment1", "experiment2"} <= set(available_scenarios())


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_experiments_hold_the_papers_values(name):
    # The robot-sized published values (D, L_D, H) are the paper's robot's, its layer
    # (models/robots/pioneer_cyton.yaml: scenario); the desired features are the task's.
    s = load_scenario(name)
    c = s.controller.config
    np.testing.assert_array_equal(s.xi0_px, PAPER[name]["xi0"])
    np.testing.assert_array_equal(s.xi_d_px, PAPER[name]["xi_d"])
    np.testing.assert_array_equal(block_params(s).kinematic.xi_d, PAPER[name]["xi_d"])
    np.testing.assert_allclose(c.kinematic.K, [0.12] * 3)
    np.testing.assert_allclose(c.kinematic.L_K, [0.15] * 3)
    np.testing.assert_allclose(c.kinematic.D, [0.14, 0.2, 0.02, 0.02, 0.02])
    np.testing.assert_allclose(c.kinematic.L_D, [0.7, 1, 0.1, 0.1, 0.1])
    np.testing.assert_allclose(c.adaptive.H, [33.4, 16.7])
    assert c.adaptive.adaptation == "platform"
    assert c.initial_chi_error == pytest.approx(0.25)
    # θd is our arm's maximizer of the manipulability (the paper's is for the Cyton).
    np.testing.assert_allclose(c.kinematic.theta_d, KIN.optimal_arm_angles(), atol=1e-3)
    if name == "experiment1":
        np.testing.assert_allclose(s.q0, [0, 0, 0, -0.18, 0, 0])
        assert not c.kinematic.use_obstacle_avoidance and not s.obstacle_scene.enabled
    else:
        assert c.kinematic.use_obstacle_avoidance and c.kinematic.use_manipulability
        assert s.obstacle_scene.enabled


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_target_placement_reproduces_the_papers_initial_features(name):
    s = load_scenario(name)
    kin = KIN
    r = place_target(s, kin)
    xi = features_of_target(
        kin, np.array(r.q0), np.array(r.target.initial_pose[:2]), r.target.mast_height_m, 550.0
    )
    np.testing.assert_allclose(xi, s.xi0_px, atol=1.0)
    # The markers clear the target's deck (0.237 m) and the mast stays within its joint range.
    assert 0.3 < r.target.mast_height_m < 1.5


def test_initial_parameter_error_is_25_percent_of_the_reference():
    s = load_scenario("experiment1")
    np.testing.assert_allclose(
        block_params(s).adaptive.chi_hat0, 1.25 * reference_chi(s), rtol=1e-12
    )
    # On the reduced plant the reference is its own χ.
    s = load_scenario(
        "experiment1", ["robot.plant=reduced", "robot.plant.chi=[0.3, 0.2, 0.0, 1.0, 0.0, 1.1]"]
    )
    np.testing.assert_allclose(reference_chi(s), [0.3, 0.2, 0.0, 1.0, 0.0, 1.1])
    np.testing.assert_allclose(
        block_params(s).adaptive.chi_hat0, 1.25 * reference_chi(s), rtol=1e-12
    )


def test_set_overrides_a_field_by_its_dotted_path():
    s = load_scenario(
        "experiment2", ["controller.kinematic.use_obstacle_avoidance=false", "seed=5"]
    )
    assert s.controller.config.kinematic.use_obstacle_avoidance is False
    assert s.seed == 5
    s = load_scenario("experiment1", ["target.speed_mps=0.2", "robot.plant=reduced"])
    assert s.target.speed_mps == pytest.approx(0.2)
    assert s.robot.plant_name == "reduced"


def test_unknown_key_is_named():
    with pytest.raises(ValueError, match="no_such_gain"):
        load_scenario("experiment1", ["controller.kinematic.no_such_gain=1.0"])


@pytest.mark.parametrize(
    "override,field",
    [
        ("controller.kinematic.K=[0.1, -0.1, 0.1]", "kinematic.K"),
        ("controller.kinematic.W=[1, 1, 1]", "kinematic.W"),
        ("controller.adaptive.H=[0, 1]", "adaptive.H"),
        ("robot.plant=hovercraft", "robot.plant"),
        ("robot.plant=!Hovercraft {}", "robot.plant: unknown tag !Hovercraft"),
        ("camera.config.focal=!FocalLength {x: 550, y: 500}", "camera.config.focal"),
        ("camera.config.fps=0", "camera.config.fps"),
        ("camera.config.center_x=319.5", "camera.config.center_x"),
        ("camera.config.output_delay=0.01", "camera.config.output_delay"),
        ("camera.latency_frames=-1", "camera.latency_frames"),
        ("controller.kinematic.rate_hz=10", "kinematic.rate_hz cannot be set"),
        ("controller.kinematic.offset_s=0.02", "kinematic.offset_s cannot be set"),
        ("controller.kinematic.focal_px=500", "kinematic.focal_px cannot be set"),
        ("controller.kinematic.xi_d=[0, 0, 0]", "kinematic.xi_d cannot be set: .* xi_d_px"),
        ("controller.kinematic.law=ibvs", "kinematic.law cannot be set"),
        ("controller.estimator.alpha=0.3", "estimator.alpha cannot be set: .*noise_std_px"),
        ("controller.adaptive.dead_zone_width=[0, 0]", "dead_zone_width cannot be set"),
        ("controller.noise_design.estimator_gains=paper", "noise_design.estimator_gains"),
        ("camera.config.fps=100", "must hold more than 6 plant steps"),
        ("camera.model=stereo", "camera.model"),
        ("duration_s=0", "duration_s"),
        ("robot.plant.servo.kp_u=-1", "kp_u"),
        ("robot.plant.servo.kp_platform=[1.0]", "servo.kp_platform must have 2 entries"),
        ("range_sensor.max_range_m=1.0", "d_o_m .*must be less than .*max_range_m"),
    ],
)
def test_bad_values_are_named(override, field):
    with pytest.raises(ValueError, match=field):
        block_params(load_scenario("experiment1", [override]))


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
        place_target(load_scenario("experiment1", ["xi0_px=[0, 50, -50]"]), KIN)


def test_an_override_error_names_the_override_not_the_file():
    with pytest.raises(ValueError) as err:
        load_scenario("experiment2", ["controller.kinematic.K=[0.1, -0.1, 0.1]"])
    message = str(err.value)
    assert message.startswith("--set controller.kinematic.K=[0.1, -0.1, 0.1]: ")
    assert "kinematic.K must be" in message
    assert "experiment2.yaml" not in message


def test_layers_change_only_what_they_name(tmp_path):
    base = load_scenario("experiment2")
    layered = load_scenario("experiment2", ["camera.config.fps=50", "robot.plant=reduced"])
    assert layered.camera.config.fps == 50.0 and layered.robot.plant_name == "reduced"
    # Everything else of the nested configs is the file's (and the code defaults').
    assert layered.camera.config.width == base.camera.config.width
    assert len(layered.camera.config.renderer_class.lights) == 2
    assert base.robot.plant.plant_config.time_step == 0.002  # the robot's multibody plant
    # A second file is a layer too.
    extra = tmp_path / "faster.yaml"
    extra.write_text("target:\n  speed_mps: 0.3\n")
    s = load_scenario(["experiment2", str(extra)])
    assert s.target.speed_mps == 0.3 and s.target.path == base.target.path


def test_derived_values_come_from_the_loop_timing():
    s = block_params(load_scenario("experiment2", ["camera.config.fps=50"]))
    assert s.kinematic.rate_hz == s.estimator.rate_hz == s.avoidance.rate_hz == 50.0
    # Stages of 2 ms after each capture (LoopTiming): estimator, avoidance, controller.
    assert s.estimator.offset_s == pytest.approx(0.002)
    assert s.avoidance.offset_s == pytest.approx(0.006)
    assert s.kinematic.offset_s == pytest.approx(0.008)
    assert s.adaptive.offset_s == pytest.approx(0.0)  # 10 ms mod the 10 ms period
    assert s.kinematic.focal_px == 550.0


def test_the_estimator_gains_and_the_dead_zone_come_from_the_noise():
    """α, β: Kalata's for the depth noise at ξd's depth (1.65 m in Experiment II) and the
    target's manoeuvre (its ramp's 0.1 m/s² with the corner's, σ_w a third of it); a dead zone per
    platform channel that grows with the noise; the fixed gains and no zone as ablations."""
    widths = []
    for noise in (0.5, 2.0):
        p = block_params(load_scenario("experiment2", [f"camera.noise_std_px={noise}"]))
        along = target_point_noise_std_m(1.65, noise, 550.0, 0.3)[0]
        gains = derived_gains(np.hypot(0.1, 0.15 * 0.03) / 3, along, 0.04)
        assert (p.estimator.alpha, p.estimator.beta) == pytest.approx(gains, rel=1e-12)
        widths.append(p.adaptive.dead_zone_width)
    assert len(widths[0]) == 2 and np.all(np.array(widths[1]) > np.array(widths[0]))
    ablated = block_params(
        load_scenario(
            "experiment2",
            [
                "controller.noise_design.estimator_gains=fixed",
                "controller.noise_design.dead_zone=false",
            ],
        )
    )
    assert (ablated.estimator.alpha, ablated.estimator.beta) == FIXED_GAINS
    assert ablated.adaptive.dead_zone_width == []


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
        ("controller.kinematic.use_manipulability=maybe", "expected true or false, got 'maybe'"),
        (
            "controller.initial_chi_error=x",
            "controller.initial_chi_error: expected a float or null, got 'x'",
        ),
        ("name=3", "name: expected a string, got 3"),
        ("camera=3", "camera: expected a mapping of CameraSetup fields, got 3"),
        ("camera.config.focal=!FocalLength {x: a}", "camera.config.focal.x: expected a float"),
        ("camera.config.focal=!Focal {x: 1}", "unknown type tag !Focal; expected one of"),
        (
            "controller.kinematic.k=1",
            "controller.kinematic.k: unknown field (did you mean controller.kinematic.K?)",
        ),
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
    path.write_text("name: broken\ncontroller:\n  K: [0.1, 0.1\n  L_K: [1, 1, 1]\n")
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
        load_scenario("experiment1", ["controller.kinematic.K=[0.1, -0.1, 0.1]"])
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
    from mmvs_drake.scenarios.view import initial_view_problems

    kin = KIN
    assert initial_view_problems(place_target(load_scenario("experiment1"), kin), kin) == []
    # ξ(0) with u1 = 400 px: the placement puts both markers at u ≈ 400 px, beyond 640/2.
    s = place_target(load_scenario("experiment1", ["xi0_px=[400, -70, 68]"]), kin)
    problems = initial_view_problems(s, kin)
    assert [p.split(" of ")[0] for p in problems] == ["marker 1", "marker 2"]
    assert re.search(
        r"not in view at t = 0 \(at u = (399|400|401) px, v = -(69|70|71) px", problems[0]
    )
    assert problems[0].endswith("the image spans ±320 × ±240 px)")
    # Behind the camera: the target 1 m behind the robot.
    s = place_target(
        load_scenario("experiment1", ["xi0_px=[]", "target.initial_pose=[-1, 0, 0]"]), kin
    )
    problems = initial_view_problems(s, kin)
    assert len(problems) == 2 and "it is behind the camera, at depth -" in problems[0]


@pytest.mark.parametrize("name", ["experiment1", "experiment2"])
def test_the_schema_walk_accepts_what_drake_loads(name):
    from mmvs_drake.control.visual_servo import VisualServoConfig
    from mmvs_drake.scenarios.scenario import Scenario, scenario_path, scenario_yaml
    from mmvs_drake.yaml_check import parse_layer, schema_problem

    def problem(text: str):
        data = parse_layer(text)
        controller = data.pop("controller", {})
        data.pop("base", None), data.pop("robots", None)
        return schema_problem(Scenario, data) or schema_problem(VisualServoConfig, controller)

    assert problem(scenario_path(name).read_text()) is None
    # Also a dump of every field that differs from the defaults (Drake's tags included).
    dumped = scenario_yaml(load_scenario(name, ["camera.config.focal=!FovDegrees {x: 60}"]))
    assert "!FovDegrees" in dumped and "controller: !paper" in dumped
    assert problem(dumped) is None


def test_another_robot_swaps_the_robots_layer_and_keeps_the_task():
    """--robot lays that robot's layer under the scenario: the task's values stay, the
    robot-sized ones (q0, the controller's gains and θd) are that robot's; a file naming the
    robot (robot.name) means the same; an indexed override starts from the robot's list."""
    plain = load_scenario("experiment2")
    own = load_scenario("experiment2", robot="pioneer_cyton")
    assert scenario_yaml(own) == scenario_yaml(plain)
    other = load_scenario("experiment2", robot="husky_ur5e")
    husky = load_robot("husky_ur5e")
    assert other.robot.plant.plant_config.time_step == 0.002
    assert other.camera.config.fps == plain.camera.config.fps
    assert other.xi_d_px == plain.xi_d_px and other.target == plain.target
    # robots.pioneer_cyton not applied; robots.husky_ur5e (paper_setup's start pose) is.
    start = load_scenario("paper_setup", robot="husky_ur5e").q0
    assert len(start) == husky.num_q and not np.allclose(start, husky.home_q())
    np.testing.assert_array_equal(other.q0, start)
    assert len(other.controller.config.kinematic.theta_d) == 6
    assert other.controller.config.adaptive.reference_filter_s == 0.05  # paper_setup's
    assert other.robot.name == "husky_ur5e"
    indexed = load_scenario("experiment2", ["q0[2]=0.1"], robot="husky_ur5e")
    np.testing.assert_allclose(indexed.q0, [*start[:2], 0.1, *start[3:]])
    # --set robot.name=X is --robot X, and so is a file that names the robot.
    assert scenario_yaml(load_scenario("experiment2", ["robot.name=husky_ur5e"])) == (
        scenario_yaml(other)
    )


def test_a_file_naming_its_robot_runs_as_with_robot(tmp_path):
    """A scenario file with ``robot.name`` gets that robot's layer, as ``--robot`` does
    (the issue of a file failing key by key on another robot's sizes)."""
    path = tmp_path / "husky.yaml"
    path.write_text("base: experiment2\nrobot:\n  name: husky_ur5e\n")
    named = load_scenario(str(path))
    assert scenario_yaml(named) == scenario_yaml(load_scenario("experiment2", robot="husky_ur5e"))
    # --robot wins over the file's robot.
    assert load_scenario(str(path), robot="mecanum_cyton").robot.name == "mecanum_cyton"


def test_a_user_file_names_its_base_and_changes_only_what_it_gives(tmp_path):
    path = tmp_path / "mine.yaml"
    path.write_text("base: experiment2\nduration_s: 5.0\ntarget:\n  speed_mps: 0.2\n")
    s, base = load_scenario(str(path)), load_scenario("experiment2")
    assert (s.duration_s, s.target.speed_mps) == (5.0, 0.2)
    assert s.obstacle_scene == base.obstacle_scene and s.seed == base.seed == 1
    assert s.q0 == base.q0 and s.xi0_px == base.xi0_px
    # A base by path, relative to the file; a circle of bases is refused.
    (tmp_path / "sub").mkdir()
    child = tmp_path / "sub" / "child.yaml"
    child.write_text("base: ../mine.yaml\nseed: 7\n")
    assert load_scenario(str(child)).duration_s == 5.0
    loop = tmp_path / "loop.yaml"
    loop.write_text("base: loop.yaml\n")
    with pytest.raises(ValueError, match=r"base: the scenario files name each other in a circle"):
        load_scenario(str(loop))
    missing = tmp_path / "orphan.yaml"
    missing.write_text("base: no_such_scenario\n")
    with pytest.raises(FileNotFoundError, match=r"orphan.yaml: base: unknown scenario"):
        load_scenario(str(missing))


def test_a_user_file_without_a_base_is_found_and_mmvs_run_warns_of_it(tmp_path, capsys):
    from mmvs_drake.experiments.cli import main
    from mmvs_drake.scenarios.scenario import unbased_file

    bare, top = tmp_path / "bare.yaml", tmp_path / "top.yaml"
    bare.write_text("duration_s: 0.05\n")
    top.write_text("base: bare.yaml\nseed: 3\n")
    based = tmp_path / "based.yaml"
    based.write_text("base: experiment2\nduration_s: 0.05\n")
    assert unbased_file([str(bare)]) == bare and unbased_file([str(top)]) == bare
    assert unbased_file([str(based)]) is None and unbased_file(["experiment2"]) is None
    assert unbased_file(["paper_setup", str(bare)]) is None  # laid over a shipped one
    argv = ["run", str(top), "--plant", "reduced", "--out", str(tmp_path / "out")]
    assert main(argv) == 0
    warnings = [ln for ln in capsys.readouterr().err.splitlines() if "names no base" in ln]
    assert warnings == [
        f"mmvs: warning: {bare} names no base: it is laid over the built-in defaults alone "
        "(no obstacle, seed 0); start it with `base: experiment2` (or another scenario of "
        "`mmvs list`) to change only what it gives"
    ]
    main(["run", str(based), "--plant", "reduced", "--out", str(tmp_path / "out2")])
    assert "names no base" not in capsys.readouterr().err


def test_a_robots_section_applies_only_on_its_robot(tmp_path):
    path = tmp_path / "per_robot.yaml"
    path.write_text(
        "base: experiment1\n"
        "robots:\n  husky_ur5e:\n    duration_s: 7.0\n"
        "  pioneer_cyton:\n    duration_s: 9.0\n"
    )
    assert load_scenario(str(path)).duration_s == 9.0
    assert load_scenario(str(path), robot="husky_ur5e").duration_s == 7.0
    assert load_scenario(str(path), robot="mecanum_cyton").duration_s == 50.0
    path.write_text("robots:\n  roomba:\n    duration_s: 7.0\n")
    with pytest.raises(ValueError, match=r"robots.roomba: unknown robot"):
        load_scenario(str(path))


def test_plant_and_camera_are_tagged_variants(tmp_path):
    """A tag (or the bare name) switches the variant, starting from the robot's parameters of
    that plant; a mapping without a tag changes the current variant."""
    s = load_scenario("experiment1", ["robot.plant=reduced"])
    assert isinstance(s.robot.plant, ReducedPlantParams)
    assert s.robot.plant == PIONEER.description.plants.reduced
    tagged = load_scenario("experiment1", ["robot.plant=!Reduced {joint_limit_gain: 3.0}"])
    assert tagged.robot.plant.joint_limit_gain == 3.0
    assert tagged.robot.plant.chi == PIONEER.description.plants.reduced.chi
    changed = load_scenario(
        "experiment1",
        ["robot.plant=reduced", "robot.plant.joint_time_constants_s=[0.1, 0.1, 0.1]"],
    )
    assert changed.robot.plant.joint_time_constants_s == [0.1] * 3
    back = load_scenario("experiment1", ["robot.plant=reduced", "robot.plant=multibody"])
    assert isinstance(back.robot.plant, MultibodyRobotParams)
    assert yaml_dump_typed(back.robot.plant) == yaml_dump_typed(
        PIONEER.description.plants.multibody
    )
    camera = load_scenario("experiment1", ["camera.model=rendered"])
    assert isinstance(camera.camera.model, RenderedCameraModel) and camera.camera.rendered
    occluding = load_scenario("experiment1", ["camera.model.occlusion=true"])
    assert occluding.camera.model.occlusion and occluding.camera_params.occlusion
    with pytest.raises(ValueError, match=r"camera.model.occlusion: unknown field"):
        load_scenario("experiment1", ["camera.model=rendered", "camera.model.occlusion=true"])
    path = tmp_path / "reduced.yaml"
    path.write_text("robot:\n  plant: !Reduced\n    joint_limit_gain: 4.0\n")
    assert load_scenario(str(path)).robot.plant.joint_limit_gain == 4.0


def test_the_reduced_plants_chi_is_its_values_or_a_file(tmp_path):
    path = tmp_path / "chi.yaml"
    path.write_text("chi: [0.3, 0.2, 0.0, 1.0, 0.0, 1.1]\nmethod: by hand\n")
    s = load_scenario("experiment1", ["robot.plant=reduced", f"robot.plant.chi={path}"])
    np.testing.assert_allclose(reference_chi(s), [0.3, 0.2, 0.0, 1.0, 0.0, 1.1])
    with pytest.raises(FileNotFoundError, match=r"robot.plant.chi: no such file"):
        load_scenario("experiment1", ["robot.plant=reduced", "robot.plant.chi=nope.yaml"])
    with pytest.raises(ValueError, match=r"robot.plant.chi must have 6 entries"):
        load_scenario("experiment1", ["robot.plant=reduced", "robot.plant.chi=[1, 2]"])


def test_controller_sections_belong_to_their_controller(tmp_path, monkeypatch):
    """The paper's settings of a file apply to its baselines (the same config), not to a
    controller of another config type, which starts from its own defaults."""
    ibvs = load_scenario("experiment2", controller="ibvs")
    assert ibvs.controller.config == load_scenario("experiment2").controller.config
    (tmp_path / "other_law.py").write_text(
        "from dataclasses import dataclass\n"
        "from mmvs_drake.control.interface import Controller\n"
        "@dataclass\nclass Config:\n    gain: float = 1.0\n"
        "class Other(Controller):\n    Config = Config\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    other = load_scenario("experiment2", ["controller.gain=2.0"], controller="other_law:Other")
    assert other.controller.config.gain == 2.0 and other.controller.name == "other_law:Other"
    with pytest.raises(ValueError, match=r"--set controller.kinematic.K=.*unknown field"):
        load_scenario(
            "experiment2", ["controller.kinematic.K=[1, 1, 1]"], controller="other_law:Other"
        )


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("camera.noise_std_px=1e6", r"camera.noise_std_px = 1e\+06 is beyond 240: noise larger"),
        ("xi_d_px=[0, -300, 65]", r"xi_d_px\[1\] = -300 is beyond 240"),
        ("camera.latency_frames=1600", r"camera.latency_frames = 1600 is 64 s at 25 fps"),
        ("range_sensor.range_noise_std_m=50", r"range_noise_std_m = 50 is beyond 8"),
        ("target.turn_rate_radps=300", r"turn_rate_radps = 300 is beyond 244: 100× the robot"),
        (
            "robot_faults.odometry.v_bias=[100, 0, 0, 0, 0]",
            r"v_bias\[0\] = 100 is beyond 70: 100× u",
        ),
        ("robot_faults.odometry.q_bias=[0, 0, 7, 0, 0, 0]", r"q_bias\[2\] = 7 is beyond 3.14"),
    ],
)
def test_values_beyond_their_physical_range_are_refused(override, message):
    """A value no experiment could want (docs/architecture.md#physical-ranges) is refused,
    naming its field and the bound it broke."""
    with pytest.raises(ValueError, match=message):
        load_scenario("experiment2", [override])


def test_large_but_physical_values_pass():
    s = load_scenario("experiment2", ["camera.noise_std_px=20", "target.turn_rate_radps=2.0"])
    assert s.camera_params.noise_std_px == 20.0
