"""The station (the world of a scenario) and the controller wired onto its ports."""

import numpy as np
import pytest
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.control.interface import SENSOR_PORTS, TRUTH_PORTS
from mmvs_drake.control.visual_servo import INPUTS, OUTPUTS, PaperController
from mmvs_drake.experiments.diagram import build_diagram, signal_ports
from mmvs_drake.experiments.run import run_scenario
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.station import Station, make_station

VECTOR_PORTS = {
    "q": 6,
    "v": 5,
    "features_px": 4,
    "features_true_px": 4,
    "valid": 2,
    "frame_index": 1,
    "range_distance_m": 1,
    "range_incidence_rad": 1,
    "target_p_WM": 6,
    "target_v_W": 3,
    "target_positions": 4,
}


@pytest.fixture(scope="module")
def station():
    return make_station(load_scenario("experiment1", ["camera.noise_std_px=0"]))


def test_station_exports_the_documented_ports(station):
    assert station.get_name() == "station"
    assert station.GetInputPort("v_ref").size() == 5
    for name, size in VECTOR_PORTS.items():
        assert station.GetOutputPort(name).size() == size, name
    for name in ("X_WC", "X_WC_frame", "query_object"):
        assert station.HasOutputPort(name)
    assert not station.HasOutputPort("color_image")  # the geometric camera has no image
    # Every output is a sensor or the truth.
    outputs = {station.get_output_port(i).get_name() for i in range(station.num_output_ports())}
    assert outputs == (set(SENSOR_PORTS) - {"color_image", "tag_corners_px"}) | set(TRUTH_PORTS)


def test_the_station_tells_a_controller_what_it_may_know(station):
    info = station.info
    assert info.robot is station.kinematics.robot and info.robot.name == "pioneer_cyton"
    assert info.camera.focal_px == 550.0 and info.timing.rate_hz == 25.0
    np.testing.assert_array_equal(info.xi_d_px, station.scenario.xi_d_px)
    assert info.range_sensor.rate_hz == 25.0  # at the loop's rate
    assert info.marker_separation_m == 0.30


def test_a_station_at_rest_shows_the_scenarios_initial_features(station):
    """v_ref = 0: the servos hold q0, and the first frame shows ξ(0) (noise off)."""
    builder = DiagramBuilder()
    builder.AddSystem(station)
    diagram = builder.Build()
    simulator = Simulator(diagram)
    context = simulator.get_mutable_context()
    station_context = station.GetMyMutableContextFromRoot(context)
    station.GetInputPort("v_ref").FixValue(station_context, np.zeros(5))
    station.set_initial_state(context)
    simulator.AdvanceTo(1.0)
    q = station.GetOutputPort("q").Eval(station_context)
    np.testing.assert_allclose(q, station.scenario.q0, atol=2e-3)
    features = station.GetOutputPort("features_px").Eval(station_context)
    xi = features[[0, 1, 3]]
    np.testing.assert_allclose(xi, station.scenario.xi0_px, atol=1.0)
    assert np.all(station.GetOutputPort("valid").Eval(station_context) == 1.0)
    # At rest, noise off, the true features are the camera's (the same pinhole, the same
    # pose): they differ only by the camera's noise and latency, and here there is none.
    true = station.GetOutputPort("features_true_px").Eval(station_context)
    np.testing.assert_allclose(true, features, atol=1e-9)


def test_the_experiment_is_the_station_the_controller_and_named_loggers():
    experiment = build_diagram(load_scenario("experiment1"))
    assert isinstance(experiment.station, Station)
    controller = experiment.controller
    assert controller.get_name() == "controller"
    for name in INPUTS:
        assert controller.HasInputPort(name)
    for name in OUTPUTS:
        assert controller.HasOutputPort(name)
    signals = signal_ports(PaperController)
    assert experiment.signal_names == list(signals)
    assert experiment.signal_log.get_name() == "log_signals"
    sizes = {
        name: experiment.signal_slices[name].stop - experiment.signal_slices[name].start
        for name in signals
    }
    station = experiment.station
    for name, (system, port) in signals.items():
        source = station if system == "station" else controller
        assert sizes[name] == source.GetOutputPort(port).size(), name
    assert experiment.signal_log.get_input_port().size() == sum(sizes.values())
    kinematic = controller.GetSubsystemByName("kinematic_controller")
    assert kinematic.get_name() == "kinematic_controller"


def test_the_scenario_chooses_the_loggers_by_name():
    experiment = build_diagram(load_scenario("experiment1", ["loggers=[q, v_ref, q]"]))
    assert experiment.signal_names == ["q", "v_ref"]
    # A run refuses, before simulating, a list that leaves out what its metrics read.
    with pytest.raises(ValueError, match=r"loggers: this run needs the signals \['features', "):
        run_scenario(load_scenario("experiment1", ["loggers=[q, v_ref]"]))
    with pytest.raises(ValueError, match=r"loggers: give at least one signal"):
        build_diagram(load_scenario("experiment1", ["loggers=[]"]))
    with pytest.raises(ValueError, match=r"loggers\[1\]: unknown signal 'speed'"):
        build_diagram(load_scenario("experiment1", ["loggers=[q, speed]"]))


@pytest.mark.render
def test_a_rendered_station_exports_its_image():
    station = make_station(load_scenario("experiment1", ["camera.model=rendered"]))
    assert station.HasOutputPort("color_image")
    sensor = station.GetSubsystemByName("rgbd_sensor_eye_in_hand")
    assert sensor.get_name() == "rgbd_sensor_eye_in_hand"
