"""The `mmvs` command: files of a run, the diagram, errors that name what is wrong."""

import json
import xml.etree.ElementTree as ET

import numpy as np
import pytest

from mmvs_drake.experiments.cli import main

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
    assert s["manipulability"].shape == (n,)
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
    assert metrics["camera"] == "geometric" and metrics["controller"] == "adaptive"
    assert metrics["sim_time_s"] == pytest.approx(3.0)
    assert len(metrics["max_abs_v_ref"]) == 5
    for name in FIGURES:
        path = short_run / name
        assert path.is_file() and path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n", name
    html = (short_run / "replay.html").read_text()
    assert html.lstrip().lower().startswith("<!doctype html") or "<html" in html[:200].lower()
    assert len(html) > 100_000  # self-contained: the Meshcat viewer and the recording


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
def test_run_saves_what_the_robot_saw(tmp_path):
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
    assert len(videos) == 1 and videos[0].stat().st_size > 10_000
    if videos[0].suffix == ".gif":
        from PIL import Image

        with Image.open(videos[0]) as gif:
            assert gif.size == (640, 480)
            assert gif.n_frames >= 2  # Pillow merges identical frames; the robot moves


@pytest.mark.parametrize(
    "argv,message",
    [
        (["run", "experiment1", "--set", "kinematic.bogus=1"], "bogus"),
        (["run", "experiment1", "--set", "adaptive.H=[1, -1]"], "adaptive.H"),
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
