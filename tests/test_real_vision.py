"""Real vision without rendering: tags, calibrations, the lens model, IPPE and PBVS.

Each result is compared with an independent computation: OpenCV's own ``projectPoints``
for the lens, the pinhole for the undistorted features, the closed forms of Chaumette &
Hutchinson for the PBVS law, finite differences for its interaction matrix.
"""

from __future__ import annotations

import numpy as np
import pytest
from paper_robot import PIONEER

from mmvs_drake.benchmarks.flips import flip_run, tag_rotation
from mmvs_drake.control.pbvs import (
    R_CG_DESIRED,
    PbvsConfig,
    desired_tag_position,
    interaction_matrix,
    pbvs_command,
    pose_error,
)
from mmvs_drake.experiments.metrics import pose_flip_metrics
from mmvs_drake.robot.models import MARKER_SEPARATION_M
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.vision.calibration import (
    distortion_maps,
    features_to_pixels,
    load_calibration,
    pixels_to_features,
    project_pixels,
    render_margin_px,
)
from mmvs_drake.vision.camera import (
    CameraParams,
    geometric_camera_frame_lens,
    geometric_tag_frame,
    tag_centres,
)
from mmvs_drake.vision.markers import (
    AprilTagMarkers,
    ArucoMarkers,
    plate_side_m,
    tag_corners_G,
    tag_corners_W,
    validate_markers,
)
from mmvs_drake.vision.pose import (
    Disambiguation,
    disambiguate,
    ippe_solutions,
    is_flip,
    rotation_angle_deg,
    theta_u,
)
from mmvs_drake.vision.true_features import true_features_px, true_tag_poses

F = 550.0
WEBCAM = load_calibration("webcam_640x480")
ROS_FILE_VALUES = {
    "K": [[552.4, 0.0, 318.2], [0.0, 551.1, 241.6], [0.0, 0.0, 1.0]],
    "D": [-0.0052, 0.0018, 0.00021, -0.00017, 0.0],
}


def _rotation(rx: float, ry: float, rz: float) -> np.ndarray:
    import cv2

    R, _ = cv2.Rodrigues(np.array([rx, ry, rz]))
    return R


def _points_in_view(n: int, seed: int = 0) -> np.ndarray:
    """Points of C spread over the image (to its corners) at 0.8–4 m."""
    rng = np.random.default_rng(seed)
    z = rng.uniform(0.8, 4.0, n)
    u, v = rng.uniform(-318, 318, n), rng.uniform(-238, 238, n)
    return np.column_stack([u / F * z, v / F * z, z])


def _strong_lens(tmp_path):
    """A calibration with 8 % barrel at the corners (k1 = −0.15), in OpenCV's format."""
    import cv2

    path = tmp_path / "strong.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", np.array([[548.0, 0, 322.5], [0, 551.0, 236.0], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([[-0.15, 0.02, 0.001, -0.0005, 0.0]]))
    storage.release()
    return str(path)


# --- calibration files ----------------------------------------------------------------


def test_the_shipped_calibration_is_read_from_its_ros_file():
    np.testing.assert_array_equal(WEBCAM.K, ROS_FILE_VALUES["K"])
    np.testing.assert_array_equal(WEBCAM.D, ROS_FILE_VALUES["D"])
    assert (WEBCAM.width_px, WEBCAM.height_px, WEBCAM.name) == (640, 480, "webcam_640x480")
    # The 0.1–0.3 % of radial distortion at the corners (barrel: negative).
    assert -0.003 <= WEBCAM.corner_radial_distortion() <= -0.001


def test_an_opencv_file_of_the_same_camera_reads_the_same(tmp_path):
    import cv2

    path = tmp_path / "webcam.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", np.array(ROS_FILE_VALUES["K"]))
    storage.write("distortion_coefficients", np.array([ROS_FILE_VALUES["D"]]))
    storage.release()
    assert "!!opencv-matrix" in path.read_text()
    opencv = load_calibration(str(path))
    np.testing.assert_array_equal(opencv.K, WEBCAM.K)
    np.testing.assert_array_equal(opencv.D, WEBCAM.D)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("image_width: 640\nimage_height: 480\n", "no camera_matrix"),
        (
            "image_width: 640\nimage_height: 480\ncamera_matrix: {data: [1, 0, 0, 0, 1, 0]}\n"
            "distortion_coefficients: {data: [0, 0, 0, 0, 0]}\n",
            "camera_matrix must hold 3×3",
        ),
        (
            "image_width: 640\nimage_height: 480\ndistortion_model: equidistant\n"
            "camera_matrix: {data: [500, 0, 320, 0, 500, 240, 0, 0, 1]}\n"
            "distortion_coefficients: {data: [0, 0, 0, 0]}\n",
            "distortion_model must be plumb_bob",
        ),
    ],
)
def test_a_bad_calibration_file_is_refused_naming_the_field(tmp_path, text, message):
    path = tmp_path / "bad.yaml"
    path.write_text(text)
    with pytest.raises(ValueError, match=message):
        load_calibration(str(path))


def test_scenario_refuses_an_unknown_or_misfit_calibration(tmp_path):
    with pytest.raises(ValueError, match=r"camera.calibration: unknown camera calibration"):
        load_scenario("experiment2", ["camera.calibration=no_such_camera"])
    small = tmp_path / "small.yaml"
    small.write_text(
        "image_width: 320\nimage_height: 240\ncamera_matrix: {data: [275, 0, 160, 0, 275, "
        "120, 0, 0, 1]}\ndistortion_coefficients: {data: [0, 0, 0, 0, 0]}\n"
    )
    with pytest.raises(ValueError, match=r"is for 320×240 px images; the camera's are 640×480"):
        load_scenario("experiment2", [f"camera.calibration={small}"])


# --- the lens model against cv2.projectPoints -----------------------------------------


def test_undistorted_features_of_projected_points_are_the_pinhole_features():
    """project (cv2.projectPoints through K, D) then undistort = f·[x/z, y/z]."""
    p_C = _points_in_view(200)
    pixels = project_pixels(p_C, WEBCAM)
    np.testing.assert_allclose(
        pixels_to_features(pixels, WEBCAM, F), F * p_C[:, :2] / p_C[:, 2:], atol=1e-6
    )
    np.testing.assert_allclose(
        features_to_pixels(F * p_C[:, :2] / p_C[:, 2:], WEBCAM, F), pixels, atol=1e-9
    )
    # Without undistortion the lens's distortion stays in: up to ~0.9 px at the corners.
    raw = pixels_to_features(pixels, WEBCAM, F, undistort=False)
    error = np.linalg.norm(raw - F * p_C[:, :2] / p_C[:, 2:], axis=1)
    assert 0.5 < error.max() < 1.5


def test_distortion_maps_send_each_lens_pixel_where_the_pinhole_sees_the_point(tmp_path):
    """The remap of a pinhole render of K: a point the lens shows at projectPoints(p) (with
    D) samples the render where the pinhole of K (D = 0) shows p."""
    import cv2

    lens = load_calibration(_strong_lens(tmp_path))
    margin = render_margin_px(lens)
    map_x, map_y = distortion_maps(lens, margin)
    p_C = _points_in_view(300, seed=1)
    distorted = project_pixels(p_C, lens)
    inside = np.all((distorted >= 0) & (distorted <= [639, 479]), axis=1)
    pinhole, _ = cv2.projectPoints(p_C[inside], np.zeros(3), np.zeros(3), lens.K, None)
    pinhole = pinhole.reshape(-1, 2) + margin
    # Bilinear lookup of the maps at the (sub-pixel) distorted positions.
    x, y = distorted[inside].T
    j, i = np.floor(x).astype(int), np.floor(y).astype(int)
    a, b = x - j, y - i
    j1, i1 = np.minimum(j + 1, 639), np.minimum(i + 1, 479)

    def lookup(m):
        return (
            m[i, j] * (1 - a) * (1 - b)
            + m[i, j1] * a * (1 - b)
            + m[i1, j] * (1 - a) * b
            + m[i1, j1] * a * b
        )

    looked_up = np.column_stack([lookup(map_x), lookup(map_y)])
    np.testing.assert_allclose(looked_up, pinhole, atol=2e-3)
    # The lens moves these points by pixels: the test would see a wrong map.
    assert np.max(np.linalg.norm(distorted[inside] + margin - pinhole, axis=1)) > 10.0
    # The render never needs pixels beyond its margin.
    assert map_x.min() >= 0 and map_x.max() <= 639 + 2 * margin
    assert map_y.min() >= 0 and map_y.max() <= 479 + 2 * margin


def test_geometric_camera_through_the_lens_gives_the_pinhole_features(tmp_path):
    calibration = _strong_lens(tmp_path)
    params = CameraParams(noise_std_px=0.0, calibration=calibration)
    p_C = np.array([[0.5, -0.35, 1.5], [0.5, 0.1, 1.5]])
    features, valid = geometric_camera_frame_lens(np.eye(3), np.zeros(3), p_C, params, 0)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    np.testing.assert_allclose(
        features, true_features_px(np.eye(3), np.zeros(3), p_C, F), atol=1e-6
    )
    # undistort=false: the distorted pixels reach the controller (several px off here).
    raw, _ = geometric_camera_frame_lens(
        np.eye(3), np.zeros(3), p_C, CameraParams(noise_std_px=0.0, calibration=calibration,
                                                  undistort=False), 0
    )  # fmt: skip
    assert np.max(np.abs(raw - features)) > 3.0
    # A point the pinhole would see at the corner falls off a barrel lens's image? No: a
    # barrel lens sees more; a point beyond the pinhole's corner is seen through it.
    beyond = np.array([[330 / F * 2.0, 250 / F * 2.0, 2.0], [0.0, 0.0, 2.0]])
    _, valid = geometric_camera_frame_lens(np.eye(3), np.zeros(3), beyond, params, 0)
    np.testing.assert_array_equal(valid, [1.0, 1.0])


# --- tags ------------------------------------------------------------------------------


def test_tag_geometry_faces_the_targets_back_upright():
    corners = tag_corners_W(np.array([[1.0, 2.0, 0.9], [1.0, 2.0, 0.6]]), 0.0, 0.12)
    tl, tr, _br, bl = corners[0]
    np.testing.assert_allclose(tr - tl, [0.0, -0.12, 0.0], atol=1e-15)  # x_G = −y_T
    np.testing.assert_allclose(tl - bl, [0.0, 0.0, 0.12], atol=1e-15)  # y_G = z_T (up)
    np.testing.assert_allclose(np.mean(corners, axis=1), [[1, 2, 0.9], [1, 2, 0.6]])
    assert plate_side_m(AprilTagMarkers(size_m=0.12)) == pytest.approx(0.15)  # 8 → 10 cells
    assert plate_side_m(ArucoMarkers(size_m=0.12)) == pytest.approx(0.16)  # 6 → 8 cells


@pytest.mark.parametrize(
    ("markers", "message"),
    [
        (AprilTagMarkers(family="tag99h9"), "family must be one of"),
        (AprilTagMarkers(ids=[0, 587]), r"ids\[1\] must be an integer in \[0, 587\)"),
        (ArucoMarkers(dictionary="DICT_APRILTAG_36h11"), "dictionary must be one of"),
        (ArucoMarkers(ids=[4]), "ids must be 2 different ids"),
        (AprilTagMarkers(size_m=0.25), "too large"),
    ],
)
def test_bad_markers_are_refused_naming_the_field(markers, message):
    with pytest.raises(ValueError, match=message):
        validate_markers(markers)


def test_geometric_tag_frame_projects_the_corners_and_centres(tmp_path):
    """Noise-free: the undistorted corners are the pinhole's, the centres the projections
    of the tags' centres; a tag facing away, behind or too small is not seen."""
    params = CameraParams(noise_std_px=0.0, calibration=_strong_lens(tmp_path))
    R_CG = _rotation(0.3, 0.4, 0.05) @ R_CG_DESIRED
    centres = np.array([[0.2, -0.15, 1.6], [0.2, 0.15, 1.6]])
    corners = centres[:, None, :] + tag_corners_G(0.12) @ R_CG.T
    features, valid, corners_px = geometric_tag_frame(np.eye(3), np.zeros(3), corners, params, 0)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    pinhole = F * corners[..., :2] / corners[..., 2:]
    np.testing.assert_allclose(corners_px.reshape(2, 4, 2), pinhole, atol=1e-6)
    np.testing.assert_allclose(
        features.reshape(2, 2), F * centres[:, :2] / centres[:, 2:], atol=1e-6
    )
    away = centres[:, None, :] + tag_corners_G(0.12) @ (R_CG @ np.diag([-1.0, 1.0, -1.0])).T
    _, valid, _ = geometric_tag_frame(np.eye(3), np.zeros(3), away, params, 0)
    np.testing.assert_array_equal(valid, [0.0, 0.0])
    far = centres * [1, 1, 5.0]  # 0.12 m at 8 m: 8 px sides, below TAG_MIN_SIDE_PX
    far_corners = far[:, None, :] + tag_corners_G(0.12) @ R_CG.T
    _, valid, corners_px = geometric_tag_frame(np.eye(3), np.zeros(3), far_corners, params, 0)
    np.testing.assert_array_equal(valid, [0.0, 0.0])
    assert np.all(np.isnan(corners_px))


def test_tag_centre_is_the_projection_of_the_square_centre_in_perspective():
    R = _rotation(0.6, -0.5, 0.2) @ R_CG_DESIRED
    corners = np.array([0.1, 0.05, 0.9]) + tag_corners_G(0.2) @ R.T
    image = F * corners[:, :2] / corners[:, 2:]
    np.testing.assert_allclose(tag_centres(image[None])[0], F * np.array([0.1, 0.05]) / 0.9)
    assert np.linalg.norm(image.mean(axis=0) - F * np.array([0.1, 0.05]) / 0.9) > 0.5


def test_true_tag_poses_are_the_tag_frames_in_the_camera():
    R_WC, p_WC = _rotation(0.1, -0.2, 0.3), np.array([0.5, -0.3, 0.6])
    p_WM = np.array([[2.0, 0.5, 0.9], [2.0, 0.5, 0.6]])
    poses = true_tag_poses(R_WC, p_WC, p_WM, 0.4)
    corners = tag_corners_W(p_WM, 0.4, 0.1)
    for k in range(2):
        R_CG, p_CG = poses[k, :9].reshape(3, 3), poses[k, 9:]
        expected = (corners[k] - p_WC) @ R_WC  # the corners in C
        np.testing.assert_allclose(p_CG + tag_corners_G(0.1) @ R_CG.T, expected, atol=1e-12)


# --- IPPE, flips, disambiguation -------------------------------------------------------


def test_ippe_finds_the_true_pose_and_its_mirror():
    R_true = _rotation(0.0, np.radians(35.0), 0.0) @ R_CG_DESIRED
    p_true = np.array([0.1, -0.05, 1.5])
    corners = p_true + tag_corners_G(0.12) @ R_true.T
    solutions = ippe_solutions(F * corners[:, :2] / corners[:, 2:], 0.12, F)
    assert len(solutions) == 2
    assert rotation_angle_deg(solutions[0].R_CG, R_true) < 1e-4
    np.testing.assert_allclose(solutions[0].p_CG, p_true, atol=1e-7)
    assert solutions[0].error_px < 1e-6 < solutions[1].error_px
    assert rotation_angle_deg(solutions[1].R_CG, R_true) > 30.0  # the mirrored tilt
    assert is_flip(solutions[1].R_CG, solutions[0].R_CG, R_true)
    assert not is_flip(solutions[0].R_CG, solutions[1].R_CG, R_true)
    assert ippe_solutions(np.full((4, 2), np.nan), 0.12, F) == []


def test_continuity_keeps_the_right_branch_through_ambiguous_frames():
    """A noisy sequence at 2.5 m: IPPE's lowest-error solution flips often, the continuity
    rule rarely (seeded; the benchmark's scene)."""
    case = flip_run(2.5, 0.5, seconds=20.0)
    assert case.flips_per_min["none"] > 60.0
    assert case.flips_per_min["continuity"] < 0.2 * case.flips_per_min["none"]
    assert case.frames == 500


def test_disambiguation_rules():
    R_a = tag_rotation(0.0, 40.0)
    R_b = _rotation(0.0, np.radians(50.0), 0.0) @ R_a
    from mmvs_drake.vision.pose import PoseSolution

    good = PoseSolution(R_a, np.zeros(3), 0.30)
    mirror = PoseSolution(R_b, np.zeros(3), 0.25)
    # First frame: the lowest error; then the branch of lower mean error wins only once
    # its evidence is lower (a single better fit of the mirror does not flip it).
    choice, state = disambiguate([good, mirror], Disambiguation(), "continuity")
    assert choice == 0
    state = Disambiguation(R_a, (0.1**2, 2.0**2))
    choice, state = disambiguate([mirror, good], state, "continuity")
    assert choice == 1 and rotation_angle_deg(state.R_CG, R_a) == 0.0
    choice, _ = disambiguate([mirror, good], state, "none")
    assert choice == 0
    assert disambiguate([], state, "continuity") == (-1, Disambiguation())


def test_pose_flip_metrics_count_against_the_truth():
    R_true = tag_rotation(0.0, 30.0)
    R_mirror = _rotation(0.0, np.radians(45.0), 0.0) @ R_true
    t = np.arange(6) * 0.04
    estimate = np.full((6, 27), np.nan)
    truth = np.tile(np.concatenate([R_true.reshape(-1), [0, 0, 2], R_true.reshape(-1), [0, 0, 2]]),
                    (6, 1))  # fmt: skip
    for i, choice in enumerate([0, 1, 1, 0, 0, 1]):
        estimate[i, :3] = [t[i], 1, choice]
        estimate[i, 3:12], estimate[i, 15:24] = R_true.reshape(-1), R_mirror.reshape(-1)
    metrics = pose_flip_metrics({"t": t, "pose_estimate": estimate, "tag_poses_true": truth})
    assert metrics["pose_frames"] == 6 and metrics["pose_flips"] == 3
    assert metrics["pose_flips_per_min"] == pytest.approx(3 / (0.2 / 60))
    assert metrics["pose_flips_lowest_error_per_min"] == 0.0


# --- PBVS ---------------------------------------------------------------------------------


def test_the_desired_pose_gives_the_desired_features():
    xi_d = np.array([12.0, -50.0, 50.0])
    p1 = desired_tag_position(xi_d, F, MARKER_SEPARATION_M, 1)
    p2 = desired_tag_position(xi_d, F, MARKER_SEPARATION_M, 2)
    # Tag 2 is Δh below tag 1 in the tag's plane (y_G = −y_C for R*): the same pose.
    np.testing.assert_allclose(p2 - p1, [0.0, MARKER_SEPARATION_M, 0.0], atol=1e-12)
    np.testing.assert_allclose(F * p1[:2] / p1[2], xi_d[:2])
    np.testing.assert_allclose(F * p2[1] / p2[2], xi_d[2])
    np.testing.assert_allclose(pose_error(R_CG_DESIRED, p1, p1), np.zeros(6), atol=1e-12)


def test_pbvs_on_a_free_camera_is_chaumette_hutchinson_closed_form():
    """With M = I (a camera free in 6 DOF, no damping) v = −λ((t* − t) + [t]× θu), ω = −λ θu."""
    R = _rotation(0.2, -0.3, 0.1) @ R_CG_DESIRED
    t, t_star = np.array([0.1, -0.2, 1.8]), np.array([0.0, -0.15, 1.6])
    e = pose_error(R, t, t_star)
    v = pbvs_command(e, interaction_matrix(t, e), np.eye(3), np.eye(6), 0.7, 0.0, np.full(6, 1e9))
    tu = theta_u(R_CG_DESIRED @ R.T)
    np.testing.assert_allclose(v[:3], -0.7 * ((t_star - t) + np.cross(t, tu)), atol=1e-9)
    np.testing.assert_allclose(v[3:], -0.7 * tu, atol=1e-9)


def test_the_interaction_matrix_predicts_the_error_rate():
    """ė = L_e [v; ω] by finite differences of the error under a small camera motion."""
    import cv2

    R, t, t_star = _rotation(0.4, -0.2, 0.3) @ R_CG_DESIRED, np.array([0.2, 0.1, 1.5]), np.ones(3)
    twist = np.array([0.05, -0.02, 0.03, 0.1, -0.2, 0.15])
    h = 1e-6
    # The camera moves by the twist (in C): the tag's pose in the new camera frame.
    dR, _ = cv2.Rodrigues(-twist[3:] * h)
    R_new, t_new = dR @ R, dR @ (t - twist[:3] * h)
    e0, e1 = pose_error(R, t, t_star), pose_error(R_new, t_new, t_star)
    np.testing.assert_allclose((e1 - e0) / h, interaction_matrix(t, e0) @ twist, atol=2e-5)


def test_pbvs_command_stays_within_the_velocity_limits():
    e = np.array([1.0, -0.5, 2.0, 0.3, -0.2, 0.1])
    J_g = np.random.default_rng(3).normal(size=(6, 5))
    limits = np.array([0.7, 2.44, 1.0, 1.0, 1.0])
    v = pbvs_command(e, interaction_matrix(np.array([0, 0, 1.5]), e), np.eye(3), J_g, 5.0,
                     1e-2, limits)  # fmt: skip
    assert np.all(np.abs(v) <= limits + 1e-12) and np.any(np.isclose(np.abs(v), limits))


def test_pbvs_needs_tags_and_refuses_a_bad_config():
    from mmvs_drake.scenarios.station import make_station

    scenario = load_scenario("experiment2", controller="pbvs")
    with pytest.raises(ValueError, match="needs a target with tags"):
        scenario.controller.cls(
            scenario.controller.config, make_station(scenario).info
        ).make_system()
    with pytest.raises(ValueError, match="tag must be 1 or 2"):
        load_scenario("experiment2", ["controller.tag=3"], controller="pbvs")
    with pytest.raises(ValueError, match="disambiguation must be one of"):
        load_scenario("experiment2", ["controller.disambiguation=best"], controller="pbvs")
    assert PbvsConfig().disambiguation == "continuity"


def test_experiment_on_tags_loads_with_every_shipped_controller():
    for name in ("paper", "ibvs", "pbvs", "pbvs+lowest_error"):
        scenario = load_scenario("experiment2", ["target.markers=apriltag"], controller=name)
        assert scenario.target.markers == AprilTagMarkers()
    assert PIONEER.num_v == 5


def test_a_scenario_with_tags_and_a_lens_round_trips_through_its_yaml(tmp_path):
    from mmvs_drake.scenarios.scenario import scenario_yaml

    scenario = load_scenario("real_vision", ["target.markers.ids=[5, 9]"], controller="pbvs")
    path = tmp_path / "again.yaml"
    path.write_text(scenario_yaml(scenario))
    again = load_scenario(str(path))
    assert again.target.markers == AprilTagMarkers(ids=[5, 9])
    assert again.camera.calibration == "webcam_640x480"
    assert again.controller.label == "pbvs+continuity"
