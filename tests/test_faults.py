"""The fault catalogue: each fault of the camera, the robot and the laser on its own,
with fixed inputs, against closed forms or hand-computed cases."""

from __future__ import annotations

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform, RotationMatrix
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import TrajectorySource
from pydrake.systems.sensors import ImageRgba8U
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.control.visual_servo import PaperController
from mmvs_drake.robot.odometry import Odometry, OdometryParams, odometry_reading
from mmvs_drake.robot.range_sensor import RangeSensorParams, noisy_range_m
from mmvs_drake.scenarios.faults import Payload, RobotFaults, payload_mass_kg
from mmvs_drake.scenarios.outage import Outage, SensorOutage
from mmvs_drake.scenarios.scenario import load_scenario, reference_chi
from mmvs_drake.scenarios.station import make_station
from mmvs_drake.vision.camera import (
    CameraParams,
    GeometricCamera,
    MarkerLoss,
    frame_dropped,
    frame_faults,
    geometric_camera_frame_by_marker,
    pixel_noise,
)
from mmvs_drake.vision.detector import MarkerDetector, detect_markers
from mmvs_drake.vision.occlusion import (
    occluded_markers,
    segment_hits_cylinder,
    segment_hits_sphere,
)

# A camera at (0, 0, 0.5) looking along +x of W (C: +z = W +x, +x = W −y, +y = W −z).
R_WC = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
P_WC = np.array([0.0, 0.0, 0.5])


# ----------------------------------------------------------------------------- camera: drops


def test_drop_fraction_matches_the_burst_probability():
    """P(frame dropped) = 1 − (1 − p)^B, and every drop lasts at least B frames."""
    p, burst, n = 0.05, 4, 20000
    params = CameraParams(drop_probability=p, drop_burst_frames=burst, seed=7)
    dropped = np.array([frame_dropped(params, k) for k in range(n)])
    expected = 1.0 - (1.0 - p) ** burst
    # Runs of B frames make the count's variance ≈ B times the binomial one; 5σ.
    sigma = np.sqrt(burst * expected * (1 - expected) / n)
    assert abs(dropped.mean() - expected) < 5 * sigma
    edges = np.flatnonzero(np.diff(np.concatenate([[0], dropped.astype(int), [0]])))
    runs = edges[1::2] - edges[::2]
    assert runs.min() >= burst
    # Reproducible, and off by default.
    assert [frame_dropped(params, k) for k in range(200)] == list(dropped[:200])
    assert not any(frame_dropped(CameraParams(seed=7), k) for k in range(200))


def test_dropped_frame_is_invalid_with_nan_features_on_the_camera_outputs():
    params = CameraParams(noise_std_px=0.0, drop_probability=0.3, drop_burst_frames=2, seed=3)
    camera = GeometricCamera(params)
    context = camera.CreateDefaultContext()
    camera.GetInputPort("X_WC").FixValue(context, RigidTransform(RotationMatrix(R_WC), P_WC))
    p_WM = np.array([[2.0, 0.1, 0.8], [2.0, 0.1, 0.5]])
    camera.GetInputPort("p_WM").FixValue(context, p_WM.reshape(-1))
    simulator = Simulator(camera, context)
    for k in range(40):
        simulator.AdvanceTo((k + 0.5) / params.rate_hz)
        features = camera.GetOutputPort("features_px").Eval(context)
        valid = camera.GetOutputPort("valid").Eval(context)
        if frame_dropped(params, k):
            np.testing.assert_array_equal(valid, [0.0, 0.0])
            assert np.all(np.isnan(features))
        else:
            np.testing.assert_array_equal(valid, [1.0, 1.0])
            assert np.all(np.isfinite(features))


# ----------------------------------------------------------------------- camera: marker loss


def test_marker_loss_window_hides_that_marker_only_inside_it():
    params = CameraParams(rate_hz=10.0, marker_loss=[MarkerLoss(marker=1, start_s=1.0, end_s=1.5)])
    features, valid = np.arange(4.0), np.ones(2)
    for k, lost in [(9, False), (10, True), (14, True), (15, False)]:  # t = k / 10 s
        out, v = frame_faults(features, valid, params, k)
        if lost:
            np.testing.assert_array_equal(v, [0.0, 1.0])
            assert np.all(np.isnan(out[:2]))
            np.testing.assert_array_equal(out[2:], [2.0, 3.0])
        else:
            np.testing.assert_array_equal(v, [1.0, 1.0])
            np.testing.assert_array_equal(out, features)


def test_marker_loss_entries_are_validated_by_name():
    with pytest.raises(ValueError, match=r"camera.marker_loss\[0\].end_s"):
        CameraParams(marker_loss=[MarkerLoss(marker=2, start_s=2.0, end_s=1.0)])
    with pytest.raises(ValueError, match=r"camera.drop_burst_frames"):
        CameraParams(drop_burst_frames=0)


# ------------------------------------------------------------------------- camera: occlusion


@pytest.mark.parametrize(
    ("end", "hit"),
    [
        ((4.0, 0.0, 0.5), False),  # level at 0.5 m, over the 0.35 m cylinder
        ((4.0, 0.0, 0.1), True),  # at x = 1.8 m the segment is at 0.32 m < 0.35 m
        ((4.0, 0.8, 0.1), False),  # nearest the axis: |(2, 0) × (4, 0.8)| / |(4, 0.8)| = 0.39 m
        ((1.7, 0.0, 0.1), False),  # ends before the cylinder
        ((2.0, 0.0, 0.2), True),  # ends inside it
    ],
)
def test_segment_cylinder_cases(end, hit):
    """Cylinder: axis (2, 0), r = 0.2 m, 0 <= z <= 0.35 m; segment from (0, 0, 0.5)."""
    assert segment_hits_cylinder(P_WC, np.array(end), (2.0, 0.0), 0.2, 0.35) is hit


def test_segment_cylinder_misses_aside_and_sphere_test():
    # A horizontal segment at z = 0.2 m, 0.21 m to the side of the axis, misses.
    assert not segment_hits_cylinder([0, 0.21, 0.2], [4, 0.21, 0.2], (2.0, 0.0), 0.2, 0.35)
    assert segment_hits_cylinder([0, 0.19, 0.2], [4, 0.19, 0.2], (2.0, 0.0), 0.2, 0.35)
    # Vertical segment through the top of the cylinder.
    assert segment_hits_cylinder([2.1, 0, 1.0], [2.1, 0, 0.3], (2.0, 0.0), 0.2, 0.35)
    assert not segment_hits_cylinder([2.1, 0, 1.0], [2.1, 0, 0.4], (2.0, 0.0), 0.2, 0.35)
    assert segment_hits_sphere([0, 0, 0], [2, 0, 0], [1.0, 0.02, 0.0], 0.03)
    assert not segment_hits_sphere([0, 0, 0], [2, 0, 0], [1.0, 0.04, 0.0], 0.03)
    assert not segment_hits_sphere([0, 0, 0], [2, 0, 0], [2.2, 0.0, 0.0], 0.03)


def test_geometric_camera_hides_markers_behind_the_obstacle_only_with_occlusion():
    """Markers at x = 4 m, 0.65 and 0.35 m high; a 0.45 m cylinder at x = 2 m hides the
    lower one (its line of sight is at 0.425 m there), not the upper (0.575 m)."""
    p_WM = np.array([[4.0, 0.0, 0.65], [4.0, 0.0, 0.35]])
    cylinders = [((2.0, 0.0), 0.2, 0.45)]
    np.testing.assert_array_equal(occluded_markers(P_WC, p_WM, cylinders), [False, True])
    on = CameraParams(noise_std_px=0.0, occlusion=True)
    _, valid = geometric_camera_frame_by_marker(R_WC, P_WC, p_WM, on, 0, cylinders)
    np.testing.assert_array_equal(valid, [1.0, 0.0])
    _, valid = geometric_camera_frame_by_marker(
        R_WC, P_WC, p_WM, CameraParams(noise_std_px=0.0), 0, cylinders
    )
    np.testing.assert_array_equal(valid, [1.0, 1.0])


def test_a_marker_hides_the_one_behind_it():
    p_WM = np.array([[2.0, 0.0, 0.5], [4.0, 0.0, 0.5]])  # marker 2 behind marker 1
    np.testing.assert_array_equal(
        occluded_markers(P_WC, p_WM, (), marker_radius_m=0.03), [False, True]
    )


# ----------------------------------------------------------------- camera: rendered noise


def _two_discs() -> np.ndarray:
    jj, ii = np.meshgrid(np.arange(640), np.arange(480))
    image = np.full((480, 640, 4), 255, dtype=np.uint8)
    image[..., :3] = (204, 229, 255)
    for (cx, cy), rgb in (((300.0, 150.0), (255, 0, 0)), ((300.0, 220.0), (0, 0, 255))):
        image[(jj - cx) ** 2 + (ii - cy) ** 2 <= 8.0**2, :3] = rgb
    return image


def test_rendered_camera_detections_get_the_seeded_pixel_noise():
    params = CameraParams(noise_std_px=2.0, seed=5)
    detector = MarkerDetector(params)
    context = detector.CreateDefaultContext()
    rgba = _two_discs()
    image = ImageRgba8U(640, 480)
    image.mutable_data[:] = rgba
    detector.GetInputPort("color_image").FixValue(context, AbstractValue.Make(image).get_value())
    simulator = Simulator(detector, context)
    simulator.AdvanceTo(0.5 / params.rate_hz)
    clean, valid = detect_markers(rgba)
    np.testing.assert_array_equal(valid, [1.0, 1.0])
    np.testing.assert_allclose(
        detector.GetOutputPort("features_px").Eval(context),
        clean + pixel_noise(params, 0),
        rtol=0,
        atol=1e-12,
    )
    assert np.abs(pixel_noise(params, 0)).max() > 0.1


# ------------------------------------------------------------------------ robot: odometry


def test_odometry_bias_is_added_and_noise_has_the_given_std():
    params = OdometryParams(
        q_bias=[0.1, -0.2, 0.05, 0.0, 0.0, 0.01],
        v_bias=[0.02, 0.0, 0.0, 0.0, -0.03],
        q_noise_std=[0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        v_noise_std=[0.0, 0.5, 0.0, 0.0, 0.0],
    )
    q, v = np.arange(6.0), np.arange(5.0)
    samples = np.array([odometry_reading(q, v, params, 4, k)[1] for k in range(20000)])
    q_meas, _ = odometry_reading(q, v, params, 4, 0)
    np.testing.assert_allclose(q_meas, q + params.q_bias, rtol=0, atol=1e-15)
    np.testing.assert_allclose(
        samples[:, [0, 2, 3, 4]], np.tile(v[[0, 2, 3, 4]] + [0.02, 0, 0, -0.03], (20000, 1))
    )
    assert samples[:, 1].mean() == pytest.approx(1.0, abs=5 * 0.5 / np.sqrt(20000))
    assert samples[:, 1].std() == pytest.approx(0.5, rel=0.03)
    assert not OdometryParams().active and params.active


def test_odometry_system_holds_the_noise_over_a_plant_step():
    params = OdometryParams(q_noise_std=[0.1] * 6)
    odometry = Odometry(params, seed=2, sample_period_s=0.002, robot=PIONEER)
    context = odometry.CreateDefaultContext()
    odometry.GetInputPort("q_true").FixValue(context, np.zeros(6))
    odometry.GetInputPort("v_true").FixValue(context, np.zeros(5))
    context.SetTime(0.0100004)  # sample k = 5
    q = odometry.GetOutputPort("q").Eval(context)
    np.testing.assert_array_equal(q, odometry_reading(np.zeros(6), np.zeros(5), params, 2, 5)[0])


def test_station_exports_biased_q_to_the_controller_and_the_truth_as_q_true():
    scenario = load_scenario(
        "experiment2", ["robot_faults.odometry.q_bias=[0.1, 0.0, 0.02, 0.0, 0.0, 0.0]"]
    )
    station = make_station(scenario)
    context = station.CreateDefaultContext()
    station.set_initial_state(context)
    q_true = station.GetOutputPort("q_true").Eval(context)
    np.testing.assert_allclose(q_true, scenario.q0, atol=1e-12)
    np.testing.assert_allclose(
        station.GetOutputPort("q").Eval(context),
        q_true + np.array([0.1, 0, 0.02, 0, 0, 0]),
        atol=1e-12,
    )


# ------------------------------------------------------------------------- robot: payload


def test_payload_sets_the_body_mass_in_the_context_from_its_time():
    scenario = load_scenario(
        "experiment2",
        ["robot_faults.payload={body: camera_link, mass_kg: 0.4, time_s: 0.02}"],
    )
    station = make_station(scenario)
    plant, instance = station.robot.plant, station.robot.instance
    body = plant.GetBodyByName("camera_link", instance)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.set_initial_state(context)
    station.GetInputPort("v_ref").FixValue(context, np.zeros(5))
    simulator.set_monitor(station.fault_monitor)
    plant_context = plant.GetMyContextFromRoot(context)
    simulator.AdvanceTo(0.01)
    assert body.get_mass(plant_context) == body.default_mass()
    simulator.AdvanceTo(0.03)
    expected = body.default_mass() + 0.4
    assert payload_mass_kg(plant, instance, scenario.robot_faults.payload) == expected
    assert body.get_mass(plant_context) == pytest.approx(expected, abs=1e-12)
    station.apply_faults(context)  # idempotent: never accumulates
    assert body.get_mass(plant_context) == pytest.approx(expected, abs=1e-12)


def test_payload_is_refused_for_the_reduced_plant_and_named():
    with pytest.raises(ValueError, match="robot_faults.payload needs robot.plant = multibody"):
        load_scenario(
            "experiment2",
            ["robot.plant=reduced", "robot_faults.payload={body: platform, mass_kg: 5.0}"],
        )
    with pytest.raises(ValueError, match="robot_faults.payload.body"):
        RobotFaults(payload=Payload(body="wheel")).validate("robot_faults", PIONEER)


# --------------------------------------------------------------------------- laser noise


def test_range_noise_has_the_given_std_and_stays_in_range():
    params = RangeSensorParams(range_noise_std_m=0.05)
    d = np.array([noisy_range_m(2.0, params, 1, k) for k in range(20000)])
    assert d.mean() == pytest.approx(2.0, abs=5 * 0.05 / np.sqrt(20000))
    assert d.std() == pytest.approx(0.05, rel=0.03)
    near = [noisy_range_m(0.01, params, 1, k) for k in range(200)]
    assert min(near) == 0.0
    with pytest.raises(ValueError, match="range_sensor.range_noise_std_m must be >= 0"):
        load_scenario("experiment2", ["range_sensor.range_noise_std_m=-1.0"])


# --------------------------------------------------------------------- dynamics, defaults


@pytest.mark.parametrize("error", [-0.5, 0.5])
def test_initial_chi_error_up_to_half_is_accepted(error):
    scenario = load_scenario("experiment2", [f"controller.initial_chi_error={error}"])
    params = PaperController(scenario.controller.config, make_station(scenario).info)
    np.testing.assert_allclose(
        params.block_params().adaptive.chi_hat0[:6],
        (1 + error) * reference_chi(scenario),
        rtol=1e-12,
    )


def test_every_fault_is_off_by_default():
    s = load_scenario([])
    assert s.camera.drop_probability == 0.0 and not s.camera.marker_loss
    assert not s.camera.model.occlusion
    assert s.robot_faults.payload is None and not s.robot_faults.odometry.active
    assert s.range_sensor.range_noise_std_m == 0.0
    outage = s.robot_faults.outage
    assert outage.camera is None and outage.odometry is None and outage.laser is None
    station = make_station(load_scenario("experiment2"))
    names = [system.get_name() for system in station.GetSystems()]
    assert not any(name.endswith("_outage") for name in names)
    # The odometry is always there (the controller's q and v), the truth when inactive.
    context = station.CreateDefaultContext()
    station.set_initial_state(context)
    for port in ("q", "v"):
        measured = station.GetOutputPort(port).Eval(context)
        assert measured.tolist() == station.GetOutputPort(f"{port}_true").Eval(context).tolist()


@pytest.mark.parametrize("occlusion", [False, True])
def test_station_camera_is_occluded_by_the_scenario_obstacle(occlusion):
    """A thin, tall obstacle halfway along the line of sight hides both markers."""
    base = load_scenario("experiment2")
    station = make_station(base)
    context = station.CreateDefaultContext()
    station.set_initial_state(context)
    p_WC = station.GetOutputPort("X_WC").Eval(context).translation()
    p_WM = station.GetOutputPort("target_p_WM").Eval(context).reshape(2, 3)
    middle = 0.5 * (p_WC[:2] + p_WM[1, :2])
    scenario = load_scenario(
        "experiment2",
        [
            f"obstacle_scene.center_xy=[{middle[0]}, {middle[1]}]",
            "obstacle_scene.radius_m=0.05",
            "obstacle_scene.height_m=2.0",
            f"camera.model.occlusion={str(occlusion).lower()}",
        ],
    )
    station = make_station(scenario)
    simulator = Simulator(station)
    context = simulator.get_mutable_context()
    station.set_initial_state(context)
    station.GetInputPort("v_ref").FixValue(context, np.zeros(5))
    simulator.AdvanceTo(0.01)  # the frame at t = 0 is on the outputs
    valid = station.GetOutputPort("valid").Eval(context)
    np.testing.assert_array_equal(valid, [0.0, 0.0] if occlusion else [1.0, 1.0])


def test_a_payload_above_the_bodys_rating_is_refused_at_load_naming_the_field():
    with pytest.raises(ValueError, match=r"robot_faults\.payload\.mass_kg: payload of 5 kg"):
        load_scenario(
            "experiment2", ["robot_faults.payload={body: camera_link, mass_kg: 5.0, time_s: 1}"]
        )


def test_an_outage_freezes_or_blanks_a_sensor_over_its_window():
    """A SensorOutage passes its input outside [start_s, end_s); inside, it repeats the
    value at start_s (freeze) or gives NaN (nan)."""
    for mode in ("freeze", "nan"):
        builder = DiagramBuilder()
        ramp = PiecewisePolynomial.FirstOrderHold([0.0, 10.0], [[0.0, 10.0]])
        clock = builder.AddSystem(TrajectorySource(ramp))  # a sensor reading the time
        outage = builder.AddSystem(SensorOutage({"reading": 1}, Outage(1.0, 2.0, mode)))
        builder.Connect(clock.get_output_port(), outage.GetInputPort("reading"))
        diagram = builder.Build()
        simulator = Simulator(diagram)
        context = simulator.get_mutable_context()
        shown = []
        for t in (0.5, 1.0, 1.5, 1.99, 2.0, 2.5):
            simulator.AdvanceTo(t)
            shown.append(
                outage.GetOutputPort("reading").Eval(outage.GetMyContextFromRoot(context))[0]
            )
        if mode == "freeze":
            assert shown == [0.5, 1.0, 1.0, 1.0, 2.0, 2.5]
        else:
            assert shown[0] == 0.5 and np.all(np.isnan(shown[1:4])) and shown[4:] == [2.0, 2.5]
    with pytest.raises(ValueError, match=r"robot_faults\.outage\.laser\.mode must be one of"):
        load_scenario("experiment2", ["robot_faults.outage.laser={start_s: 1.0, mode: stuck}"])
    with pytest.raises(ValueError, match=r"outage\.camera\.end_s must be > start_s"):
        load_scenario("experiment2", ["robot_faults.outage.camera={start_s: 2.0, end_s: 1.0}"])
