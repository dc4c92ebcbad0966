"""The Meshcat replay of a run (mmvs_drake.experiments.replay): a file, and no server URL."""

import logging

import numpy as np
import psutil

from mmvs_drake.experiments.replay import (
    MESHCAT_FOV_DEG,
    framing_camera,
    recorder_meshcat,
    write_replay_html,
)
from mmvs_drake.scenarios.scenario import load_scenario

NOTICE = "Meshcat listening"


def _signals(num_samples: int = 4) -> dict[str, np.ndarray]:
    q = np.tile([0.0, 0.0, 0.0, 0.0, 0.35, -0.15], (num_samples, 1))
    q[:, 0] = np.linspace(0.0, 0.3, num_samples)
    target = np.tile([2.0, 0.0, 0.0, 0.0], (num_samples, 1))
    return {"t": np.linspace(0.0, 0.3, num_samples), "q": q, "target_positions": target}


def test_write_replay_html_prints_no_meshcat_url(tmp_path, capfd, caplog):
    caplog.set_level(logging.INFO)
    drake_level = logging.getLogger("drake").level
    path = write_replay_html(_signals(), load_scenario("experiment2"), tmp_path / "replay.html")
    assert path.read_text().lstrip().lower().startswith("<!doctype html")
    out, err = capfd.readouterr()
    assert NOTICE not in out and NOTICE not in err and NOTICE not in caplog.text
    # Drake's logger is as it was, and the check above would see the notice.
    assert logging.getLogger("drake").level == drake_level
    recorder_meshcat()
    out, err = capfd.readouterr()
    assert NOTICE in out + err + caplog.text


# --- the view it opens on -----------------------------------------------------------------------


def _angle_from_axis_deg(camera: np.ndarray, target: np.ndarray, points: np.ndarray) -> np.ndarray:
    axis = (target - camera) / np.linalg.norm(target - camera)
    rays = points - camera
    cosines = rays @ axis / np.linalg.norm(rays, axis=1)
    return np.degrees(np.arccos(np.clip(cosines, -1.0, 1.0)))


def test_framing_camera_sees_every_point_within_half_the_field_of_view():
    rng = np.random.default_rng(11)
    for _ in range(20):
        points = rng.uniform([-5, -5, 0], [5, 5, 1.5], (30, 3)) * rng.uniform(0.05, 2.0)
        toward = rng.standard_normal(2)
        camera, target = framing_camera(points, toward, fov_deg=MESHCAT_FOV_DEG)
        assert np.all(_angle_from_axis_deg(camera, target, points) < MESHCAT_FOV_DEG / 2)
        # Looking along `toward` from above, at the centre of the points' box.
        np.testing.assert_allclose(target, (points.min(axis=0) + points.max(axis=0)) / 2)
        back = (camera - target)[:2]
        assert back @ toward < 0 and camera[2] > target[2]
        cross = back[0] * toward[1] - back[1] * toward[0]
        assert abs(cross) < 1e-9 * np.linalg.norm(back) * np.linalg.norm(toward)


#: Meshcat's own view when nothing sets it: from (3, 0, 1) m towards the origin.
MESHCAT_DEFAULT_VIEW = ([3.0, 0.0, 1.0], [0.0, 0.0, 0.0])


def _camera_in_html(html: str) -> tuple[np.ndarray, np.ndarray]:
    """The camera position and view target (W, z up) that a replay's HTML opens on."""
    import base64
    import re

    import msgpack

    position = target = None  # three.js is y up: (x, y, z) of W is (x, z, −y) there
    for data in re.findall(r'fetch\("data:application/octet-binary;base64,([^"]+)"\)', html):
        command = msgpack.unpackb(base64.b64decode(data))
        if command.get("type") == "set_target":
            target = np.array(command["value"])
        elif command.get("path") == "/Cameras/default/rotated/<object>" and (
            command.get("property") == "position"
        ):
            position = np.array(command["value"])
    if position is None and target is None:
        return tuple(np.array(p) for p in MESHCAT_DEFAULT_VIEW)
    assert position is not None and target is not None
    return tuple(np.array([p[0], -p[2], p[1]]) for p in (position, target))


def test_experiment2_replay_opens_on_the_robot_the_target_and_the_obstacle(tmp_path):
    scenario = load_scenario("experiment2")
    n = 6
    q = np.tile(scenario.q0, (n, 1))
    q[:, :2] = np.linspace([0.0, 0.0], [7.5, 2.8], n)  # the run's path, roughly
    target = np.tile([2.0, -0.43, 0.0, 0.61], (n, 1))
    target[:, :2] = np.linspace([2.0, -0.43], [8.5, 4.7], n)
    signals = {"t": np.linspace(0.0, 1.0, n), "q": q, "target_positions": target}
    html = write_replay_html(signals, scenario, tmp_path / "replay.html").read_text()
    camera, look_at = _camera_in_html(html)
    obstacle = scenario.obstacle_scene
    seen = np.vstack(
        [
            np.column_stack([q[:, :2], np.full(n, 0.5)]),  # the robot, all along
            np.column_stack([target[:, :2], target[:, 3]]),  # the target's marker 2
            [*obstacle.center_xy, obstacle.height_m],
        ]
    )
    assert np.all(_angle_from_axis_deg(camera, look_at, seen) < MESHCAT_FOV_DEG / 2)


def test_the_recording_meshcat_listens_on_loopback_only():
    meshcat = recorder_meshcat()
    ips = {
        c.laddr.ip
        for c in psutil.Process().net_connections(kind="inet")
        if c.status == psutil.CONN_LISTEN and c.laddr.port == meshcat.port()
    }
    assert ips and ips <= {"127.0.0.1", "::1"}, ips
