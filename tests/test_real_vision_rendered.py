"""Real vision, rendered: the lens's image against cv2.projectPoints, the tag detector
against the truth, the OpenCV colour detector against the scipy one.

Two rigs (RenderEngineVtk, headless): the robot (kinematic) and the floor, the target with
the paper's spheres or with AprilTags, the rendered camera through a calibrated lens.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pytest
from oracles.detector import use_scipy
from paper_robot import PIONEER
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import MARKER_RADIUS_M, add_floor
from mmvs_drake.robot.plants import add_posed_robot
from mmvs_drake.vision.calibration import project_pixels
from mmvs_drake.vision.camera import CameraParams
from mmvs_drake.vision.detector import detect_markers, sphere_image_ellipse
from mmvs_drake.vision.markers import AprilTagMarkers, tag_corners_W
from mmvs_drake.vision.rendered_camera import (
    RenderedCameraPorts,
    add_kinematic_target,
    add_rendered_camera,
    marker_positions_W,
)
from mmvs_drake.vision.tag_detector import detect_tags, make_aruco_detector

pytestmark = pytest.mark.render

F = 550.0
#: A level arm: the camera at about 0.47 m looking along W's +x.
Q = np.array([0.0, 0.0, 0.0, 0.0, 0.3, -0.3])
CENTRE = np.array([319.5, 239.5])


def _strong_lens(folder) -> str:
    """8 % barrel at the corners (k1 = −0.15), OpenCV's format: the lens moves points by
    pixels, so a wrong remap could not pass."""
    import cv2

    path = folder / "strong.yml"
    storage = cv2.FileStorage(str(path), cv2.FILE_STORAGE_WRITE)
    storage.write("image_width", 640)
    storage.write("image_height", 480)
    storage.write("camera_matrix", np.array([[548.0, 0, 322.5], [0, 551.0, 236.0], [0, 0, 1]]))
    storage.write("distortion_coefficients", np.array([[-0.15, 0.02, 0.001, -0.0005, 0.0]]))
    storage.release()
    return str(path)


@dataclass
class Rig:
    diagram: Diagram
    context: Context
    target: ConstantVectorSource
    target_plant: MultibodyPlant
    ports: RenderedCameraPorts
    params: CameraParams
    kinematics: RobotKinematics

    def image(self, target: np.ndarray) -> np.ndarray:
        """The lens's image of the target at ``[x, y, ψ, mast_height]``."""
        source = self.target.GetMyMutableContextFromRoot(self.context)
        self.target.get_mutable_source_value(source).SetFromVector(target)
        system = self.ports.lens if self.ports.lens is not None else self.ports.sensor
        image = self.ports.color_image.Eval(system.GetMyContextFromRoot(self.context))
        return np.array(image.data, copy=True)

    def p_C(self, points_W: np.ndarray) -> np.ndarray:
        X_CW = self.kinematics.X_WC(Q).inverse()
        return np.array([X_CW @ p for p in np.asarray(points_W).reshape(-1, 3)])

    def placed(self, u: float, v: float, depth: float, yaw: float = 0.0) -> np.ndarray:
        """Target positions putting marker 2 at ideal pixels (u, v) and depth (m)."""
        p_W2 = self.kinematics.X_WC(Q) @ (depth * np.array([u / F, v / F, 1.0]))
        return np.array([p_W2[0], p_W2[1], yaw, p_W2[2]])


def _rig(calibration: str, markers=None) -> Rig:
    kinematics = RobotKinematics(PIONEER)
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot, _ = add_posed_robot(builder, scene_graph, PIONEER, Q, add_scene=add_floor)
    target_plant, target_input = add_kinematic_target(builder, scene_graph, markers=markers)
    target = builder.AddSystem(ConstantVectorSource(np.array([2.0, 0.0, 0.0, 0.5])))
    builder.Connect(target.get_output_port(), target_input)
    params = CameraParams(noise_std_px=0.0, calibration=calibration, rate_hz=25.0)
    ports = add_rendered_camera(builder, scene_graph, robot, "camera", params, markers=markers)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    return Rig(diagram, context, target, target_plant, ports, params, kinematics)


@pytest.fixture(scope="module")
def sphere_rig(tmp_path_factory) -> Rig:
    return _rig(_strong_lens(tmp_path_factory.mktemp("lens")))


@pytest.fixture(scope="module")
def tag_rig() -> Rig:
    return _rig("webcam_640x480", AprilTagMarkers())


PLACEMENTS = [(-180.0, 40.0, 1.3), (150.0, 20.0, 1.6), (220.0, 60.0, 1.1), (-60.0, 90.0, 2.2)]


def test_rendered_points_land_where_cv2_project_points_puts_them(sphere_rig):
    """The markers' centroids in the lens's image are at cv2.projectPoints (K, D) of the
    point their pinhole image is centred on (the sphere's ellipse centre, not its centre:
    docs/paper.md#detector-design), where the lens moves them by 2–8 px: a median error
    of 0.15 px at most (a half-pixel slip of the render's principal point or a wrong map
    would exceed it), 0.6 px at most anywhere (the colour detector's own error at these
    places without a lens reaches 0.36 px: the mast and the target's deck near marker 2)."""
    rig = sphere_rig
    shifts, errors = [], []
    for u, v, depth in PLACEMENTS:
        target = rig.placed(u, v, depth)
        features, valid = detect_markers(rig.image(target))
        assert np.all(valid == 1.0)
        measured = features.reshape(2, 2) + CENTRE
        p_C = rig.p_C(marker_positions_W(rig.target_plant, target))
        for k in range(2):
            centre, _, _ = sphere_image_ellipse(p_C[k], MARKER_RADIUS_M, F)
            ray = np.array([*(centre / F), 1.0])
            expected = project_pixels(ray, rig.params.lens)[0]
            errors.append(np.linalg.norm(measured[k] - expected))
            shifts.append(np.linalg.norm(expected - (F * ray[:2] + CENTRE)))
    assert np.median(errors) < 0.15 and max(errors) < 0.6, errors
    assert min(shifts) > 2.0 and max(shifts) > 7.0, shifts


def test_the_opencv_colour_detector_equals_the_scipy_one_on_rendered_frames(sphere_rig):
    for u, v, depth in PLACEMENTS:
        image = sphere_rig.image(sphere_rig.placed(u, v, depth))
        features, valid = detect_markers(image)
        with use_scipy():
            reference, reference_valid = detect_markers(image)
        np.testing.assert_array_equal(valid, reference_valid)
        np.testing.assert_allclose(features, reference, atol=0.05)


def test_tags_are_detected_where_cv2_project_points_puts_their_corners(tag_rig):
    """The rendered tags' corners (cv2.aruco, sub-pixel) in the lens's image against
    cv2.projectPoints of the true corners: within the detector's accuracy (corners 0.5 px
    RMS, centres 0.2 px RMS on these tags of 40–80 px), ids and corner order right."""
    rig = tag_rig
    markers = AprilTagMarkers()
    detector = make_aruco_detector(markers)
    corner_errors, centre_errors = [], []
    for u, v, depth, yaw in [(-150, 40, 1.3, 0.3), (120, 60, 1.8, -0.4), (0, 50, 1.0, 0.0)]:
        target = rig.placed(u, v, depth, yaw)
        corners, found = detect_tags(rig.image(target), detector, markers.ids)
        assert np.all(found)
        p_W = tag_corners_W(marker_positions_W(rig.target_plant, target), yaw, markers.size_m)
        expected = project_pixels(rig.p_C(p_W), rig.params.lens).reshape(2, 4, 2)
        corner_errors.append(np.linalg.norm(corners - expected, axis=2).ravel())
        centre_errors.append(np.linalg.norm(corners.mean(1) - expected.mean(1), axis=1))
        top_left = np.argmin(corners.sum(axis=2), axis=1)
        np.testing.assert_array_equal(top_left, [0, 0])  # seen upright, not mirrored
    corner_errors, centre_errors = np.concatenate(corner_errors), np.concatenate(centre_errors)
    assert np.sqrt(np.mean(corner_errors**2)) < 0.8 and corner_errors.max() < 1.8
    assert np.sqrt(np.mean(centre_errors**2)) < 0.4 and centre_errors.max() < 0.8


def test_tag_detector_gives_the_true_features_through_the_lens(tag_rig):
    """TagDetector's frame: the undistorted centres of the tags within 0.8 px of the ideal
    camera's projection of their true centres (features_true_px's coordinates)."""
    from mmvs_drake.vision.camera import tag_frame

    rig = tag_rig
    markers = AprilTagMarkers()
    detector = make_aruco_detector(markers)
    target = rig.placed(80.0, 30.0, 1.5, 0.2)
    corners, found = detect_tags(rig.image(target), detector, markers.ids)
    features, valid, _ = tag_frame(corners, found, rig.params, rig.params.lens, 0)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    p_C = rig.p_C(marker_positions_W(rig.target_plant, target))
    np.testing.assert_allclose(features.reshape(2, 2), F * p_C[:, :2] / p_C[:, 2:], atol=0.8)


@pytest.mark.slow
@pytest.mark.long
def test_experiment2_on_tags_with_rendered_images_meets_the_papers_bound():
    """``mmvs run experiment2 --set target.markers=apriltag --camera rendered``: the true
    final error within the paper's 4 px, the measured one too, the tags seen throughout."""
    from mmvs_drake.experiments.run import RunSpec, run_scenario

    spec = RunSpec("experiment2", ["target.markers=apriltag"], camera="rendered")
    metrics = run_scenario(spec.load(), None, figures=False, replay=False).metrics
    assert metrics["true_final_max_abs_feature_error_px"] <= 4.0
    assert metrics["final_max_abs_feature_error_px"] <= 4.0
    assert metrics["fraction_features_valid"] > 0.99
    assert metrics["min_obstacle_clearance_m"] > 0.2
