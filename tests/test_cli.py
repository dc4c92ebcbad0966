"""The `mmvs` command: files of a run, the diagram, errors that name what is wrong."""

import json
import re
import shutil
import xml.etree.ElementTree as ET

import numpy as np
import pytest
import yaml

from mmvs_drake.experiments.cli import main
from mmvs_drake.robot.description import load_robot

SIGNALS_N5 = ("v_c", "v_ref", "v")
SIGNALS_N3 = ("xi", "target_p", "target_p_hat", "target_v", "target_v_hat")
METRICS = (
    "final_max_abs_feature_error_px",
    "rms_feature_error_px",
    "min_obstacle_clearance_m",
    "max_abs_v_ref",
    "chi_hat_final",
    "chi_hat_rel_change_last5s",
    "rms_velocity_tracking_error",
    "sim_time_s",
    "wall_time_s",
    "realtime_factor",
    "chatter_v_c",
    "chatter_v_ref",
    "chatter_v",
    "v_ref_rate_at_limit_fraction",
    "scenario",
    "plant",
    "camera",
    "controller",
    "seed",
)
FIGURES = (
    "fig06_image_plane.png",
    "fig07_feature_errors.png",
    "fig08_platform_commands.png",
    "fig09_joint_commands.png",
    "fig10_stroboscopic.png",
    "fig14_target_velocity.png",
    "fig15_chi_hat.png",
)


@pytest.fixture(scope="module")
def short_run(tmp_path_factory):
    out = tmp_path_factory.mktemp("run") / "e2"
    code = main(
        [
            "run",
            "experiment2",
            "--plant",
            "reduced",
            "--duration",
            "3",
            "--seed",
            "4",
            "--out",
            str(out),
        ]
    )
    assert code == 0
    return out


def test_run_writes_signals_with_the_documented_shapes(short_run):
    s = np.load(short_run / "signals.npz")
    n = s["t"].shape[0]
    assert n == pytest.approx(3.0 * 25, abs=2)  # sampled at the control rate (25 Hz)
    assert s["xi_d"].shape == (3,) and s["xi_valid"].shape == (n,)
    for name in SIGNALS_N5:
        assert s[name].shape == (n, 5), name
    for name in SIGNALS_N3:
        assert s[name].shape == (n, 3), name
    assert s["q"].shape == (n, 6)
    assert s["chi_hat"].shape == (n, 6)
    assert s["obstacle_clearance"].shape == (n,) and np.all(np.isfinite(s["obstacle_clearance"]))
    assert s["arm_manipulability"].shape == (n,)
    np.testing.assert_array_equal(s["xi_d"], [0, -50, 50])
    # The robot starts where the scenario says, and q follows the logged velocities.
    np.testing.assert_allclose(s["q"][0], [0, 0, 0, 0, 0.35, -0.15], atol=1e-9)
    # The target's logged pose is the one that moved its geometry (marker 2 on the mast).
    assert s["target_positions"].shape == (n, 4)
    np.testing.assert_allclose(s["target_positions"][:, [0, 1, 3]], s["p_WM"][:, 3:], atol=1e-12)
    assert s["target_positions"][0, 2] == 0.0  # experiment2's initial heading


def test_run_writes_metrics_figures_and_replay(short_run):
    metrics = json.loads((short_run / "metrics.json").read_text())
    for key in METRICS:
        assert key in metrics, key
    assert metrics["plant"] == "reduced" and metrics["seed"] == 4
    assert metrics["camera"] == "geometric" and metrics["controller"] == "paper+adaptive"
    assert metrics["sim_time_s"] == pytest.approx(3.0)
    assert len(metrics["max_abs_v_ref"]) == 5
    assert len(metrics["chatter_v_ref"]) == len(metrics["v_ref_rate_at_limit_fraction"]) == 5
    for name in FIGURES:
        path = short_run / name
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    html = (short_run / "replay.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:200].lower()
    assert len(html) > 100_000  # self-contained: the Meshcat viewer and the recording


def test_the_printout_gives_the_forward_channels_chatter():
    from mmvs_drake.experiments.cli import _chatter_text

    metrics = {
        "chatter_v_c": [0.0029, 1.0],
        "chatter_v_ref": [0.00441, 1.0],
        "chatter_v": [0.0019, 1.0],
        "v_ref_rate_at_limit_fraction": [0.012, 0.0],
    }
    expected = "0.0029, 0.00441, 0.0019 m/s; v_ref[u] at its acceleration limit 1.2 % of the run"
    assert _chatter_text(metrics) == expected
    metrics["chatter_v_c"] = None  # a controller that offers no v_c
    assert _chatter_text(metrics).startswith("—, 0.00441, 0.0019 m/s")


def test_same_seed_same_signals(tmp_path):
    outs = []
    for k in range(2):
        out = tmp_path / f"r{k}"
        args = ["run", "experiment1", "--plant", "reduced", "--duration", "1", "--seed", "3"]
        assert main([*args, "--out", str(out)]) == 0
        outs.append(np.load(out / "signals.npz"))
    np.testing.assert_array_equal(outs[0]["xi"], outs[1]["xi"])
    np.testing.assert_array_equal(outs[0]["v_ref"], outs[1]["v_ref"])


def test_diagram_svg(tmp_path):
    path = tmp_path / "e1.svg"
    assert main(["diagram", "experiment1", "--out", str(path)]) == 0
    root = ET.fromstring(path.read_text())
    text = " ".join(t.text or "" for t in root.iter() if t.tag.endswith("text"))
    for block in (
        "geometric_camera",
        "target_reconstructor",
        "alpha_beta_estimator",
        "kinematic_controller",
        "obstacle_avoidance",
        "adaptive_compensator",
    ):
        assert block in text, block


@pytest.mark.render
def test_run_saves_what_the_robot_saw(tmp_path, capsys):
    out = tmp_path / "video"
    argv = [
        "run",
        "experiment1",
        "--camera",
        "rendered",
        "--plant",
        "reduced",
        "--duration",
        "1",
        "--video-fps",
        "5",
        "--out",
        str(out),
    ]
    assert main(argv) == 0
    videos = list(out.glob("camera.*"))
    assert [v.name for v in videos] == ["camera.mp4"]  # imageio-ffmpeg is a dependency
    (wrote,) = [line for line in capsys.readouterr().out.splitlines() if "wrote" in line]
    assert wrote.endswith("replay.html, camera.mp4, fig*.png)"), wrote
    import imageio.v2 as imageio

    with imageio.get_reader(videos[0]) as reader:
        frames = [frame for frame in reader]
        fps = reader.get_meta_data()["fps"]
    assert fps == pytest.approx(5.0)
    assert len(frames) >= 5 and frames[0].shape == (480, 640, 3)  # 1 s at 5 fps
    # What the camera saw: the blue sky and floor, not a blank frame; and the robot moves.
    assert frames[0].std() > 5.0
    assert np.abs(frames[-1].astype(float) - frames[0].astype(float)).mean() > 0.01


@pytest.mark.parametrize(
    "argv,message",
    [
        (["run", "experiment1", "--set", "controller.kinematic.bogus=1"], "bogus"),
        (["run", "experiment1", "--set", "controller.adaptive.H=[1, -1]"], "adaptive.H"),
        (["run", "experiment1", "--controller", "pid"], "unknown controller 'pid'"),
        (["run", "experiment1", "--controller", "nomodule:X"], "cannot import the module"),
        (["run", "experiment1", "--set", "robot.plant=tank"], "robot.plant"),
        (["run", "experiment1", "--set", "noequals"], "KEY=VALUE"),
        (["run", "no_such_scenario"], "no_such_scenario"),
        (["run", "experiment1", "--video-fps", "5"], "--camera rendered"),
    ],
)
def test_bad_input_is_a_clear_error(argv, message, capsys):
    assert main(argv) == 2
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err


# --- help text, list, identify, bench -----------------------------------------------------------


def _options_without_help(help_text: str) -> list[str]:
    """The argument lines of an argparse ``--help`` that have no help text after them.

    An argument line is indented by two spaces; its help follows on the same
    line (after two or more spaces) or on the next, more indented, line.
    """
    lines = help_text.splitlines()
    missing = []
    in_arguments = False
    for k, line in enumerate(lines):
        if line.endswith(":") and not line.startswith(" "):
            in_arguments = line in ("options:", "optional arguments:", "positional arguments:")
            continue
        if not in_arguments or not line.startswith("  ") or line.startswith("   "):
            continue
        if len(re.split(r"\s{2,}", line.strip())) >= 2:
            continue  # the help is on the same line
        following = lines[k + 1] if k + 1 < len(lines) else ""
        if not following.startswith("   ") or not following.strip():
            missing.append(line.strip())
    return missing


def _help_of(argv, capsys) -> str:
    with pytest.raises(SystemExit) as exit_info:
        main([*argv, "--help"])
    assert exit_info.value.code == 0
    return capsys.readouterr().out


def test_options_without_help_finds_a_missing_help():
    text = "options:\n  -h, --help  show this\n  --bare N\n  --long-one X\n      its help\n"
    assert _options_without_help(text) == ["--bare N"]


@pytest.mark.parametrize("command", ["run", "compare", "diagram", "list", "identify", "bench"])
def test_every_option_has_help_text(command, capsys):
    text = _help_of([command], capsys)
    assert text.startswith(f"usage: mmvs {command}")
    assert _options_without_help(text) == []


def test_identify_help_lists_its_options(capsys):
    text = _help_of(["identify"], capsys)
    for option in (
        "--duration",
        "--seed",
        "--validation-duration",
        "--validation-seed",
        "--noise-std-u",
        "--noise-std-w",
        "--filter-bandwidth",
        "--out",
        "--write-model",
    ):
        assert option in text, option
    assert "results/identify/" in text  # the default χ file's folder
    assert "models/mobile_manipulator_chi.yaml" in text  # what --write-model replaces


def test_bench_help_names_the_benchmarks(capsys):
    from mmvs_drake.benchmarks.suite import BENCHMARKS
    from mmvs_drake.experiments.cli import BENCHMARK_NAMES

    assert (*BENCHMARKS, "all") == BENCHMARK_NAMES
    text = _help_of(["bench"], capsys)
    for name in BENCHMARK_NAMES:
        assert name in text, name


def test_list_prints_scenarios_robots_controllers_and_cameras(capsys):
    assert main(["list"]) == 0
    text = capsys.readouterr().out
    names = text.split()
    assert "experiment1" in names and "experiment2" in names
    for title in ("scenarios:", "robots:", "controllers:", "cameras:"):
        assert title in names
    for robot in ("pioneer_cyton", "husky_ur5e", "mecanum_cyton"):
        assert f"{robot} (--robot {robot}" in text
    for mode in ("adaptive", "fixed", "none", "geometric", "rendered"):
        assert (
            f"--{'camera' if mode in ('geometric', 'rendered') else 'controller'} {mode})" in text
        )
    for name in ("paper", "no_feedforward", "ibvs", "ibvs+fixed", "MODULE:ATTRIBUTE"):
        assert f"{name} (--controller" in text, name


def test_identify_writes_results_not_the_shipped_chi_file(tmp_path, monkeypatch, capsys):
    from mmvs_drake.robot.identification import chi_identified_path

    shipped = chi_identified_path(load_robot("pioneer_cyton"))
    before = shipped.read_bytes()
    monkeypatch.chdir(tmp_path)
    argv = ["identify", "--duration", "8", "--validation-duration", "4"]
    assert main(argv) == 0
    out = tmp_path / "results" / "identify" / "mobile_manipulator_chi.yaml"
    printed = capsys.readouterr().out
    assert "wrote results/identify/mobile_manipulator_chi.yaml" in printed
    hint = "--plant reduced --set robot.plant.chi=results/identify/mobile_manipulator_chi.yaml"
    assert hint in printed
    assert shipped.read_bytes() == before  # the χ every later run reads is untouched
    text = out.read_text(encoding="utf-8")
    meta = yaml.safe_load(text)
    assert len(meta["chi"]) == 6 and meta["duration"] == 8.0 and meta["seed"] == 1
    assert meta["fit_u_percent"] > 50 and meta["fit_w_percent"] > 50
    # The header records the command that regenerates the file.
    assert "# command: mmvs identify --duration 8 --seed 1 --validation-duration 4" in text
    assert "--out" not in text and "--write-model" not in text
    # A run reads it.
    from mmvs_drake.scenarios.scenario import load_scenario

    scenario = load_scenario("experiment2", ["robot.plant=reduced", f"robot.plant.chi={out}"])
    assert scenario.robot.plant.chi == str(out)


def test_identify_write_model_replaces_the_robots_chi_file_in_a_checkout(tmp_path, monkeypatch):
    from mmvs_drake.robot import package as models
    from mmvs_drake.robot.identification import chi_identified_path

    checkout = tmp_path / "models"  # a copy of the models folder of a checkout
    shutil.copytree(models.MODELS_DIR, checkout, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(models, "MODELS_DIR", checkout)
    shipped = chi_identified_path(load_robot("pioneer_cyton"))
    assert shipped == checkout / "mobile_manipulator_chi.yaml"
    before = shipped.read_text(encoding="utf-8")
    argv = ["identify", "--duration", "8", "--validation-duration", "4", "--write-model"]
    assert main(argv) == 0
    text = shipped.read_text(encoding="utf-8")
    assert text != before and yaml.safe_load(text)["duration"] == 8.0
    assert "--validation-seed 2 --noise-std-u 0" in text and text.count("--write-model") == 1


@pytest.mark.parametrize(
    "argv,message",
    [
        (["--write-model", "--out", "x.yaml"], "--out and --write-model: give one"),
        (["--out", "{models}/mobile_manipulator_chi.yaml"], "is in the shipped models folder"),
        (["--out", "{models}/other.yaml"], "--write-model (without --out) replaces"),
    ],
)
def test_identify_refuses_to_write_into_the_models_folder(argv, message, tmp_path, capsys):
    from mmvs_drake.robot import package as models

    folder = sorted(models.MODELS_DIR.iterdir())
    argv = [a.format(models=models.MODELS_DIR) for a in argv]
    assert main(["identify", *argv]) == 2  # at once, before the excitation run
    err = capsys.readouterr().err
    assert message in err and "Traceback" not in err
    assert sorted(models.MODELS_DIR.iterdir()) == folder


def test_identify_write_model_refuses_an_installed_package(tmp_path, monkeypatch, capsys):
    from mmvs_drake.robot import package as models

    site = tmp_path / "venv" / "lib" / "python3.11" / "site-packages"
    installed = site / "mmvs_drake" / "models"
    shutil.copytree(models.MODELS_DIR, installed, ignore=shutil.ignore_patterns("__pycache__"))
    monkeypatch.setattr(models, "MODELS_DIR", installed)
    before = (installed / "mobile_manipulator_chi.yaml").read_bytes()
    assert main(["identify", "--write-model"]) == 2
    err = capsys.readouterr().err
    assert f"belongs to the package installed in {site}" in err
    assert "--plant reduced --set robot.plant.chi=FILE" in err
    assert (installed / "mobile_manipulator_chi.yaml").read_bytes() == before


def test_identify_refuses_to_validate_on_its_own_seed(capsys):
    assert main(["identify", "--seed", "3", "--validation-seed", "3"]) == 2
    assert "--validation-seed" in capsys.readouterr().err


def test_bench_plants_passes_its_options_and_reports_tracking(capsys):
    argv = ["bench", "plants", "--duration", "2", "--repeats", "1", "--plants", "reduced"]
    assert main(argv) == 0
    out = capsys.readouterr().out
    rows = [line.split()[0] for line in out.splitlines() if line.strip()]
    assert "drive: 2 s simulated" in out and "reduced" in rows and "multibody" not in rows
    assert "tracking of the reduced robot on the 2 s drive" in out
    assert "distance driven" in out
    # One figure is the realtime factor (the table's), the other says what it measures.
    header = next(line for line in out.splitlines() if line.startswith("plant"))
    assert "realtime factor" in header
    assert "realtime" not in out.split("tracking of")[1]
    assert "q and v logged every 1 ms" in out and "the logging included" in out


# --- the output folder: checked first, written whole ---------------------------------------------


def test_a_staged_folder_replaces_the_old_one_only_when_complete(tmp_path):
    from mmvs_drake.experiments.run import staged_out_dir

    out = tmp_path / "out"
    out.mkdir()
    (out / "metrics.json").write_text("old\n")
    (out / "fig99_old.png").write_bytes(b"old")
    with pytest.raises(KeyboardInterrupt), staged_out_dir(out) as staging:
        assert staging.parent == tmp_path and staging.name.startswith(".out.partial-")
        (staging / "signals.npz").write_bytes(b"new")
        raise KeyboardInterrupt
    # Interrupted: the old run is untouched and the staging folder is gone.
    assert sorted(p.name for p in out.iterdir()) == ["fig99_old.png", "metrics.json"]
    assert [p.name for p in tmp_path.iterdir()] == ["out"]
    with staged_out_dir(out) as staging:
        (staging / "metrics.json").write_text("new\n")
    assert [p.name for p in out.iterdir()] == ["metrics.json"]
    assert (out / "metrics.json").read_text() == "new\n"
    assert [p.name for p in tmp_path.iterdir()] == ["out"]


def test_check_out_dir_creates_nothing_and_refuses_bad_folders(tmp_path, monkeypatch):
    from mmvs_drake.experiments.run import check_out_dir

    assert check_out_dir(tmp_path / "a" / "b") == tmp_path / "a" / "b"
    assert list(tmp_path.iterdir()) == []  # checked, not created
    (tmp_path / "a" / "b").mkdir(parents=True)
    (tmp_path / "file").write_text("x")
    with pytest.raises(ValueError, match="is a file, not a folder"):
        check_out_dir(tmp_path / "file")
    with pytest.raises(ValueError, match=r"cannot create the folder \(.*file is a file\)"):
        check_out_dir(tmp_path / "file" / "run")
    with pytest.raises(ValueError, match=r"not a run's \(a, file\)"):
        check_out_dir(tmp_path)
    # A run replaces its folder: never the one we stand in, nor one that holds it.
    monkeypatch.chdir(tmp_path / "a" / "b")
    for out in (".", ".."):
        with pytest.raises(ValueError, match="is the current folder or holds it"):
            check_out_dir(out)


def test_a_staged_folder_creates_its_parents_and_removes_them_if_interrupted(tmp_path):
    from mmvs_drake.experiments.run import staged_out_dir

    out = tmp_path / "new" / "deeper" / "run"
    with pytest.raises(KeyboardInterrupt), staged_out_dir(out):
        raise KeyboardInterrupt
    assert list(tmp_path.iterdir()) == []
    with staged_out_dir(out) as staging:
        (staging / "metrics.json").write_text("{}\n")
    assert [p.name for p in out.iterdir()] == ["metrics.json"]


@pytest.mark.parametrize("how", ["--video-fps without the rendered camera", "Ctrl-C"])
def test_a_failed_run_leaves_no_output_folder(how, tmp_path, monkeypatch, capsys):
    from mmvs_drake.experiments import run

    out = tmp_path / "results" / "e1"
    argv = ["run", "experiment1", "--plant", "reduced", "--duration", "1", "--out", str(out)]
    if how == "Ctrl-C":

        def interrupted(*args, **kwargs):
            raise KeyboardInterrupt

        monkeypatch.setattr(run, "simulate", interrupted)
        assert main(argv) == 130
    else:
        assert main([*argv, "--video-fps", "5"]) == 2
        assert "--camera rendered" in capsys.readouterr().err
    assert list(tmp_path.iterdir()) == []


def test_the_wrote_line_names_the_files_of_the_run(tmp_path):
    from mmvs_drake.experiments.cli import _written_files

    for name in ("metrics.json", "signals.npz", "fig06_a.png", "fig07_b.png", "replay.html"):
        (tmp_path / name).write_bytes(b"")
    assert _written_files(tmp_path) == ["signals.npz", "metrics.json", "replay.html", "fig*.png"]
    (tmp_path / "camera.mp4").write_bytes(b"")
    assert "camera.mp4" in _written_files(tmp_path)


def test_a_run_writes_metrics_last(tmp_path, monkeypatch):
    from mmvs_drake.experiments import run
    from mmvs_drake.scenarios.scenario import load_scenario

    seen = []
    original = run._write_run_files

    def spy(out, *args):
        original(out, *args)
        seen.append((out, sorted(p.name for p in out.iterdir())))

    monkeypatch.setattr(run, "_write_run_files", spy)
    scenario = load_scenario("experiment1", ["robot.plant=reduced", "duration_s=0.2"])
    out = tmp_path / "run"
    run.run_scenario(scenario, out, figures=False, replay=False)
    ((staging, names),) = seen
    assert staging != out and "metrics.json" not in names  # the rest first, in the staging folder
    assert sorted(p.name for p in out.iterdir()) == sorted([*names, "metrics.json"])
