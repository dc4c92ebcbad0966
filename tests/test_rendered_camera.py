"""Rendered camera (RgbdSensor + RenderEngineVtk + MarkerDetector) against geometry.

One diagram is built for the module: a SceneGraph with the robot (kinematic
MultibodyPlant: positions from a ConstantVectorSource through
MultibodyPositionToGeometryPose), the floor and a tall cylinder obstacle in the
robot's plant, the target in a second kinematic plant (add_kinematic_target),
the rendered camera on the robot's ``camera`` frame and a FrameRecorder. Each
observation sets the poses and advances the Simulator over one frame instant.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import textwrap
from dataclasses import dataclass

import numpy as np
import pytest
from paper_robot import PIONEER
from PIL import Image
from pydrake.geometry import SceneGraph
from pydrake.multibody.plant import MultibodyPlant
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ConstantVectorSource

from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.models import (
    MARKER_RADIUS_M,
    MARKER_SEPARATION_M,
    add_floor,
    add_obstacle,
)
from mmvs_drake.robot.plants import add_posed_robot
from mmvs_drake.vision.camera import CameraParams, geometric_camera_frame_by_marker
from mmvs_drake.vision.camera_config import (
    RENDER_ENGINES,
    default_camera_config,
    default_render_engine,
    resolve_renderer,
)
from mmvs_drake.vision.detector import detect_markers, sphere_image_ellipse, track_markers
from mmvs_drake.vision.frame_recorder import FrameRecorder, save_gif, save_video
from mmvs_drake.vision.projection import project
from mmvs_drake.vision.rendered_camera import (
    add_kinematic_target,
    add_rendered_camera,
    camera_info,
    marker_positions_W,
)

pytestmark = pytest.mark.render

PARAMS = CameraParams(noise_std_px=0.0)
F = PARAMS.focal_px
PERIOD = 1.0 / PARAMS.rate_hz
#: Arm angles that make the forearm, hence the optical axis, horizontal (pitch 0).
LEVEL_ARM = np.array([0.0, 0.3, -0.3])
OBSTACLE_XY = (-6.0, 0.0)
OBSTACLE_RADIUS = 0.15


def _marker_positions(target: np.ndarray) -> np.ndarray:
    """Closed form: the mast is at the target's centre, marker 2 at mast_height."""
    x, y, _, h = target
    return np.array([[x, y, h + MARKER_SEPARATION_M], [x, y, h]])


@dataclass
class Rig:
    simulator: Simulator
    robot_q: ConstantVectorSource
    target_positions: ConstantVectorSource
    target_plant: MultibodyPlant
    ports: object
    recorder: FrameRecorder
    kinematics: RobotKinematics
    camera_height: float
    frame: int = 0

    def observe(self, q: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Features and validity of the frame taken with the robot at q and the target."""
        context = self.simulator.get_mutable_context()
        for source, value in ((self.robot_q, q), (self.target_positions, target)):
            source.get_mutable_source_value(source.GetMyContextFromRoot(context)).SetFromVector(
                np.asarray(value, dtype=float)
            )
        # Exactly one frame instant, k·T, lies in ((k − ½)T, (k + ½)T].
        self.simulator.AdvanceTo((self.frame + 0.5) * PERIOD)
        self.frame += 1
        det_context = self.ports.detector.GetMyContextFromRoot(context)
        index = self.ports.frame_index.Eval(det_context)[0]
        assert index == self.frame - 1
        return (
            self.ports.features_px.Eval(det_context).copy(),
            self.ports.valid.Eval(det_context).copy(),
        )

    def geometric(self, q: np.ndarray, target: np.ndarray) -> tuple[np.ndarray, ...]:
        """GeometricCamera's frame (noise-free) for the same poses, and p_CM (2, 3)."""
        X_WC = self.kinematics.X_WC(q)
        p_WM = _marker_positions(target)
        features, valid = geometric_camera_frame_by_marker(
            X_WC.rotation().matrix(), X_WC.translation(), p_WM, PARAMS, 0
        )
        p_CM = np.array([X_WC.inverse() @ p for p in p_WM])
        return features, valid, p_CM


@pytest.fixture(scope="module")
def rig() -> Rig:
    kinematics = RobotKinematics(PIONEER)
    q_level = np.concatenate([[0.0, 0.0, 0.0], LEVEL_ARM])
    camera_height = float(kinematics.X_WC(q_level).translation()[2])

    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())

    def scene(plant):
        add_floor(plant)
        # Tall enough to hide marker 2 (at camera height) but not marker 1 from 1 m in front.
        add_obstacle(plant, OBSTACLE_XY, OBSTACLE_RADIUS, camera_height + 0.07)

    robot, robot_q = add_posed_robot(builder, scene_graph, PIONEER, np.zeros(6), scene)
    target_plant, target_input = add_kinematic_target(builder, scene_graph)
    target_positions = builder.AddSystem(ConstantVectorSource(np.array([2.0, 0.0, 0.0, 0.5])))
    builder.Connect(target_positions.get_output_port(), target_input)
    ports = add_rendered_camera(builder, scene_graph, robot, "camera", PARAMS)
    recorder = builder.AddSystem(FrameRecorder(PERIOD, PARAMS.width_px, PARAMS.height_px))
    builder.Connect(ports.color_image, recorder.get_input_port())
    simulator = Simulator(builder.Build())
    simulator.Initialize()
    # Frame 0 is recorded by Initialize, before a test sets any pose: take it and forget it,
    # so that the recorder holds exactly the frames the tests observe.
    simulator.AdvanceTo(0.5 * PERIOD)
    recorder.clear(recorder.GetMyContextFromRoot(simulator.get_mutable_context()))
    return Rig(
        simulator,
        robot_q,
        target_positions,
        target_plant,
        ports,
        recorder,
        kinematics,
        camera_height,
        frame=1,
    )


def _level_robot(camera_xy: tuple[float, float], kinematics: RobotKinematics) -> np.ndarray:
    """q of the robot facing +x with a level arm and its camera at ``camera_xy``."""
    q = np.concatenate([[0.0, 0.0, 0.0], LEVEL_ARM])
    p_WC = kinematics.X_WC(q).translation()
    q[:2] = np.asarray(camera_xy) - p_WC[:2]
    return q


def _target_at(q: np.ndarray, kinematics: RobotKinematics, u: float, v: float, z: float):
    """Target positions putting marker 2 at pixels (u, v) and depth z (m)."""
    X_WC = kinematics.X_WC(q)
    p_W2 = X_WC @ (z * np.array([u / F, v / F, 1.0]))
    return np.array([p_W2[0], p_W2[1], 0.3, p_W2[2]])


def test_target_positions_order_and_marker_positions(rig):
    target = np.array([1.2, -0.7, 0.9, 0.55])
    np.testing.assert_allclose(
        marker_positions_W(rig.target_plant, target), _marker_positions(target), atol=1e-12
    )
    assert rig.target_plant.num_positions() == 4


def test_principal_point_is_the_image_centre(rig):
    """Marker 2 on the optical axis of a level camera is at u = v = 0 (no half-pixel shift)."""
    info = camera_info(PARAMS)
    assert (info.center_x(), info.center_y()) == (320.0, 240.0)
    for depth in (0.9, 1.7):
        q = _level_robot((0.0, 0.0), rig.kinematics)
        features, valid = rig.observe(q, _target_at(q, rig.kinematics, 0.0, 0.0, depth))
        np.testing.assert_array_equal(valid, [1.0, 1.0])
        np.testing.assert_allclose(features[2:], [0.0, 0.0], atol=0.05)
        assert abs(features[0]) < 0.05  # marker 1 is straight above, u1 = 0 too
        assert features[1] < features[3]  # marker 1 above marker 2: v1 < v2


def test_perspective_bias_of_an_off_axis_marker_is_the_sphere_image_centre(rig):
    """At 0.8 m and u = ±250 px the centroid is 0.4 px outside the projection of the centre."""
    q = _level_robot((0.0, 0.0), rig.kinematics)
    for u in (-250.0, 250.0):
        target = _target_at(q, rig.kinematics, u, 0.0, 0.8)
        features, valid = rig.observe(q, target)
        _, _, p_CM = rig.geometric(q, target)
        centre, _, _ = sphere_image_ellipse(p_CM[1], MARKER_RADIUS_M, F)
        projection = project(p_CM[1], F)[0]
        np.testing.assert_array_equal(valid, [1.0, 1.0])
        assert abs(centre[0] - projection[0]) > 0.35  # the bias is real …
        np.testing.assert_allclose(features[2:], centre, atol=0.12)  # … and quantified
        assert np.all(np.abs(features[2:] - projection) < 1.0)


def test_rendered_features_match_geometric_camera_within_1px_at_20_poses(rig):
    rng = np.random.default_rng(20240611)
    raw, corrected = [], []
    count = 0
    while count < 20:
        q = np.array(
            [
                rng.uniform(-1.0, 1.0),
                rng.uniform(-1.0, 1.0),
                rng.uniform(-np.pi, np.pi),
                rng.uniform(-0.6, 0.6),
                rng.uniform(0.0, 0.9),
                rng.uniform(-1.3, -0.2),
            ]
        )
        target = _target_at(
            q,
            rig.kinematics,
            rng.uniform(-280.0, 280.0),
            rng.uniform(-200.0, 200.0),
            rng.uniform(0.8, 2.5),
        )
        target[2] = rng.uniform(-np.pi, np.pi)
        if not 0.35 <= target[3] <= 1.5:  # mast_height within its range, markers above the body
            continue
        if np.hypot(*(target[:2] - q[:2])) < 0.8:  # no target inside the robot
            continue
        geometric, geometric_valid, p_CM = rig.geometric(q, target)
        margin_ok = np.all(np.abs(geometric.reshape(2, 2)) < [290.0, 210.0])
        if not (
            geometric_valid.all() and margin_ok and np.all((p_CM[:, 2] > 0.8) & (p_CM[:, 2] < 2.5))
        ):
            continue
        features, valid = rig.observe(q, target)
        np.testing.assert_array_equal(valid, [1.0, 1.0])
        raw.append(features - geometric)
        centres = [sphere_image_ellipse(p, MARKER_RADIUS_M, F)[0] for p in p_CM]
        corrected.append(features - np.concatenate(centres))
        count += 1
    raw, corrected = np.array(raw), np.array(corrected)
    print(
        f"rendered − geometric: max {np.abs(raw).max():.3f} px; "
        f"rendered − sphere-image centre: max {np.abs(corrected).max():.3f} px, "
        f"mean {np.round(corrected.mean(axis=0), 3)} px"
    )
    assert np.abs(raw).max() < 1.0
    # What is left after the perspective correction is pixel sampling (≈ 0.1 px) and
    # the mast, which hides a sliver of a marker's rim seen from below or above and
    # moves v by up to ≈ 0.4 px (≈ 0.1 px on average here, always away from the mast).
    assert np.abs(corrected).max() < 0.6
    # No systematic offset in u (the mast is vertical: it does not bias u), none of
    # half a pixel in v: a wrong pixel convention would show here.
    mean = corrected.mean(axis=0)
    assert abs(mean[0]) < 0.1 and abs(mean[2]) < 0.1
    assert abs(mean[1]) < 0.25 and abs(mean[3]) < 0.25


def test_marker_hidden_by_the_obstacle_is_flagged_not_guessed(rig):
    x_o, y_o = OBSTACLE_XY
    depth = 2.0
    cases = {
        "full": (y_o, [1.0, 0.0]),  # the line of sight to marker 2 crosses the cylinder's axis
        "half": (y_o + OBSTACLE_RADIUS, [1.0, 0.0]),  # … is tangent to the cylinder
        "clear": (y_o + 0.6, [1.0, 1.0]),  # … passes beside it
    }
    for name, (camera_y, expected_valid) in cases.items():
        q = _level_robot((x_o - 1.0, camera_y), rig.kinematics)
        target = _target_at(q, rig.kinematics, 0.0, 0.0, depth)
        features, valid = rig.observe(q, target)
        geometric, geometric_valid, _ = rig.geometric(q, target)
        np.testing.assert_array_equal(geometric_valid, [1.0, 1.0])  # geometry does not know
        np.testing.assert_array_equal(valid, expected_valid, err_msg=name)
        assert np.all(np.isnan(features[2:])) == (expected_valid[1] == 0.0)
        np.testing.assert_allclose(features[:2], geometric[:2], atol=1.0, err_msg=name)


def test_marker_leaving_the_image_is_flagged(rig):
    q = _level_robot((0.0, 0.0), rig.kinematics)
    depth = 1.5
    radius_px = F * MARKER_RADIUS_M / depth
    half_width = 0.5 * PARAMS.width_px
    for u, expected in (
        (half_width - radius_px - 4.0, [1.0, 1.0]),  # whole, just inside
        (half_width, [0.0, 0.0]),  # cut in half by the border
        (half_width + 3.0 * radius_px, [0.0, 0.0]),  # entirely outside
        (-half_width, [0.0, 0.0]),
    ):
        target = _target_at(q, rig.kinematics, u, 0.0, depth)
        features, valid = rig.observe(q, target)
        np.testing.assert_array_equal(valid, expected, err_msg=f"u = {u}")
        if expected[0]:
            geometric, _, _ = rig.geometric(q, target)
            np.testing.assert_allclose(features, geometric, atol=1.0)
        else:
            assert np.all(np.isnan(features))


def test_recorder_frames_are_what_the_detector_saw_and_make_a_gif(rig, tmp_path):
    context = rig.simulator.get_mutable_context()
    recorder_context = rig.recorder.GetMyContextFromRoot(context)
    rig.recorder.clear(recorder_context)
    first = rig.frame
    count = 8
    q = _level_robot((0.0, 0.0), rig.kinematics)
    target = _target_at(q, rig.kinematics, -150.0, 40.0, 1.4)
    features = []
    for k in range(count):
        q_k = q.copy()
        q_k[2] = 0.02 * k  # the robot turns: every frame differs
        features.append(rig.observe(q_k, target)[0])
    frames = rig.recorder.frames(recorder_context)
    times = rig.recorder.times(recorder_context)
    assert len(frames) == count
    np.testing.assert_allclose(times, (first + np.arange(count)) * PERIOD, atol=1e-9)
    assert frames[0].shape == (PARAMS.height_px, PARAMS.width_px, 3)
    for frame, seen in zip(frames, features, strict=True):
        np.testing.assert_array_equal(detect_markers(frame)[0], seen)
    path = save_gif(frames, tmp_path / "robot_view.gif", fps=PARAMS.rate_hz)
    with Image.open(path) as gif:
        assert gif.n_frames == count
        assert gif.size == (PARAMS.width_px, PARAMS.height_px)
    # Without imageio, an .mp4 request falls back to a GIF.
    written = save_video(frames[:2], tmp_path / "robot_view.mp4", fps=PARAMS.rate_hz)
    assert written.exists() and written.suffix in (".mp4", ".gif")


def test_region_search_and_full_frame_search_give_the_same_detections(rig):
    """On rendered frames the detector's regions change no number, and are used.

    The target crosses the image at 1.5 m (up to 25 px per frame), the robot
    then jumps (the markers leave their regions), marker 2 goes behind the
    obstacle and comes back, and the target leaves the image: the detector's
    features equal ``detect_markers`` on the same frames, bit for bit.
    """
    context = rig.simulator.get_mutable_context()
    recorder_context = rig.recorder.GetMyContextFromRoot(context)
    rig.recorder.clear(recorder_context)
    q = _level_robot((0.0, 0.0), rig.kinematics)
    poses = [(q, _target_at(q, rig.kinematics, u, 30.0, 1.5)) for u in np.linspace(-250, 250, 21)]
    x_o, y_o = OBSTACLE_XY
    for dy in (0.6, 0.3, y_o, y_o, 0.3, 0.6):  # beside, behind and beside the obstacle
        q_o = _level_robot((x_o - 1.0, y_o + dy), rig.kinematics)
        poses.append((q_o, _target_at(q_o, rig.kinematics, 0.0, 0.0, 2.0)))
    poses += [(q, _target_at(q, rig.kinematics, u, 0.0, 1.5)) for u in (200.0, 315.0, 330.0)]
    seen = [rig.observe(q_k, target) for q_k, target in poses]
    frames = rig.recorder.frames(recorder_context)
    regions = np.full((2, 4), -1)
    in_region = 0
    for frame, (features, valid) in zip(frames, seen, strict=True):
        expected_features, expected_valid = detect_markers(frame)
        np.testing.assert_array_equal(features, expected_features)
        np.testing.assert_array_equal(valid, expected_valid)
        tracked = track_markers(frame, regions)
        np.testing.assert_array_equal(tracked.features_px, expected_features)
        regions = tracked.regions
        in_region += int(not tracked.full_frame.any())
    valid = np.array([v for _, v in seen])
    assert in_region >= 20  # the crossing, after its first frame, and beside the obstacle
    assert valid[23:25, 1].tolist() == [0.0, 0.0] and valid[25:27].all()  # hidden, then back
    assert not valid[-2:].any()  # the target leaves the image


def test_a_renderer_named_by_its_engine_gets_our_lights():
    lights = default_render_engine().lights
    for name, (_, renderer_name) in RENDER_ENGINES.items():
        config = default_camera_config()
        config.renderer_class = name
        resolved = resolve_renderer(config)
        assert type(resolved.renderer_class).__name__ == f"{name}Params"
        assert resolved.renderer_name == renderer_name
        assert [light.type for light in resolved.renderer_class.lights] == ["point", "directional"]
        assert resolved.renderer_class.lights[1].intensity == lights[1].intensity
    config = default_camera_config()
    config.renderer_class, config.renderer_name = "RenderEngineGl", "mine"
    assert resolve_renderer(config).renderer_name == "mine"
    config = default_camera_config()
    config.renderer_class = ""  # Drake's default engine: left to Drake
    assert resolve_renderer(config).renderer_class == ""


#: Renders one frame with RenderEngineGl in its own process (an X display is needed, and
#: GLX contexts of two engines in one process can clash) and prints the features.
_GL_FRAME = textwrap.dedent(
    """
    import json, sys
    import numpy as np
    from pydrake.geometry import SceneGraph
    from pydrake.multibody.plant import MultibodyPlant
    from pydrake.systems.framework import DiagramBuilder
    from pydrake.systems.primitives import ConstantVectorSource
    from pydrake.systems.rendering import MultibodyPositionToGeometryPose
    from mmvs_drake.robot.description import load_robot
    from mmvs_drake.robot.models import add_floor, add_mobile_manipulator
    from mmvs_drake.vision.camera import CameraParams
    from mmvs_drake.vision.camera_config import default_camera_config
    from mmvs_drake.vision.detector import detect_markers
    from mmvs_drake.vision.rendered_camera import add_kinematic_target, add_rendered_camera

    q, target = (np.array(x) for x in json.loads(sys.argv[1]))
    builder = DiagramBuilder()
    scene_graph = builder.AddSystem(SceneGraph())
    robot = MultibodyPlant(0.0)
    robot.RegisterAsSourceForSceneGraph(scene_graph)
    add_mobile_manipulator(robot, load_robot("pioneer_cyton"))
    add_floor(robot)
    robot.Finalize()
    to_pose = builder.AddSystem(MultibodyPositionToGeometryPose(robot))
    builder.Connect(builder.AddSystem(ConstantVectorSource(q)).get_output_port(),
                    to_pose.get_input_port())
    builder.Connect(to_pose.get_output_port(),
                    scene_graph.get_source_pose_port(robot.get_source_id()))
    _, target_input = add_kinematic_target(builder, scene_graph)
    builder.Connect(builder.AddSystem(ConstantVectorSource(target)).get_output_port(),
                    target_input)
    config = default_camera_config()
    config.renderer_class = "RenderEngineGl"
    ports = add_rendered_camera(builder, scene_graph, robot, "camera",
                                CameraParams(noise_std_px=0.0), config=config)
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    image = ports.color_image.Eval(ports.sensor.GetMyContextFromRoot(context))
    features, valid = detect_markers(image.data)
    print(json.dumps([np.nan_to_num(features, nan=1e9).tolist(), valid.tolist()]))
    """
)


@pytest.mark.skipif(not os.environ.get("DISPLAY"), reason="RenderEngineGl needs an X display")
def test_render_engine_gl_sees_what_vtk_sees(rig):
    """With ``renderer_class: RenderEngineGl`` the markers are where VTK puts them (±0.2 px)."""
    q = _level_robot((0.0, 0.0), rig.kinematics)
    for u, v, depth in ((0.0, 0.0, 1.2), (-180.0, 60.0, 2.0)):
        target = _target_at(q, rig.kinematics, u, v, depth)
        vtk_features, vtk_valid = rig.observe(q, target)
        done = subprocess.run(
            [sys.executable, "-c", _GL_FRAME, json.dumps([q.tolist(), target.tolist()])],
            capture_output=True,
            text=True,
            timeout=120,
        )
        if "could not open the X display" in done.stderr:
            pytest.skip(f"DISPLAY={os.environ['DISPLAY']} cannot be opened")
        assert done.returncode == 0, done.stderr[-2000:]
        gl_features, gl_valid = json.loads(done.stdout.strip().splitlines()[-1])
        np.testing.assert_array_equal(gl_valid, vtk_valid)
        np.testing.assert_allclose(gl_features, vtk_features, atol=0.2)


def test_save_gif_rejects_bad_frames(tmp_path):
    with pytest.raises(ValueError, match="frames"):
        save_gif([], tmp_path / "x.gif", 30.0)
    with pytest.raises(ValueError, match="fps"):
        save_gif([np.zeros((4, 4, 3), np.uint8)], tmp_path / "x.gif", 0.0)
    with pytest.raises(ValueError, match=r"frames\[1\]"):
        save_gif(
            [np.zeros((4, 4, 3), np.uint8), np.zeros((4, 4), np.uint8)], tmp_path / "x.gif", 5
        )
