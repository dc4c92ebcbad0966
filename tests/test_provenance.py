"""No ground truth reaches a controller: the diagram's wiring, and the reconstruction."""

import numpy as np
import pytest
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import ZeroOrderHold

from mmvs_drake.control.visual_servo import PaperController
from mmvs_drake.experiments.diagram import build_diagram
from mmvs_drake.experiments.provenance import truth_leaks
from mmvs_drake.experiments.run import run_scenario
from mmvs_drake.scenarios import station as station_module
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.station import make_station


@pytest.mark.parametrize(
    ("robot", "overrides"),
    [
        ("pioneer_cyton", []),
        ("pioneer_cyton", ["robot.plant=reduced"]),
        ("husky_ur5e", ["robot_faults.odometry={q_bias: [0.1, 0, 0, 0, 0, 0, 0, 0, 0]}"]),
        ("mecanum_cyton", ["robot_faults.outage.camera={start_s: 1.0}"]),
    ],
)
def test_no_controller_input_is_fed_from_the_truth(robot, overrides):
    experiment = build_diagram(load_scenario("experiment2", overrides, robot=robot))
    assert truth_leaks(experiment.diagram, experiment.controller, experiment.station) == []


def _wired(station, rewire):
    """The paper's controller on ``station``, with ``rewire(builder, station, controller)``
    connecting some of its inputs instead of ``add_to``."""
    builder = DiagramBuilder()
    builder.AddSystem(station)
    controller = PaperController(station.scenario.controller.config, station.info).make_system()
    controller.set_name("controller")
    builder.AddSystem(controller)
    done = rewire(builder, station, controller)
    for i in range(controller.num_input_ports()):
        name = controller.get_input_port(i).get_name()
        if name not in done:
            builder.Connect(station.GetOutputPort(name), controller.get_input_port(i))
    builder.Connect(controller.GetOutputPort("v_ref"), station.GetInputPort("v_ref"))
    return builder.Build(), controller


def test_a_controller_fed_the_true_camera_pose_through_a_hold_is_caught():
    """A wire that carries the truth under a sensor's name: X_WC_frame from the true X_WC
    through a hold of the user's."""
    station = make_station(load_scenario("experiment2"))

    def rewire(builder, station, controller):
        hold = builder.AddSystem(ZeroOrderHold(0.04, AbstractValue.Make(RigidTransform())))
        builder.Connect(station.GetOutputPort("X_WC"), hold.get_input_port())
        builder.Connect(hold.get_output_port(), controller.GetInputPort("X_WC_frame"))
        return {"X_WC_frame"}

    diagram, controller = _wired(station, rewire)
    leaks = truth_leaks(diagram, controller, station)
    assert len(leaks) == 1
    assert leaks[0].input_port.endswith("controller:X_WC_frame")
    assert leaks[0].chain[-1].endswith("robot_camera_pose:X_WC")


def test_the_old_station_wiring_of_x_wc_frame_is_caught(monkeypatch):
    """X_WC_frame held from the plant's true camera pose (the station before issue 20)."""

    def old(builder, kinematics, timing, q):
        hold = builder.AddSystem(
            ZeroOrderHold(timing.frame_period_s, AbstractValue.Make(RigidTransform()))
        )
        hold.set_name("camera_pose_at_frame")
        true_pose = builder.GetSubsystemByName("robot_camera_pose").GetOutputPort("X_WC")
        builder.Connect(true_pose, hold.get_input_port())
        builder.ExportOutput(hold.get_output_port(), "X_WC_frame")

    monkeypatch.setattr(station_module, "_add_camera_pose_at_frame", old)
    experiment = build_diagram(load_scenario("experiment2"))
    leaks = truth_leaks(experiment.diagram, experiment.controller, experiment.station)
    assert [leak.input_port.rsplit(":", 1)[1] for leak in leaks] == ["X_WC_frame"]
    # …and q straight from the plant (no odometry between): caught too.
    monkeypatch.undo()

    def bare(builder, s, robot):
        return {"q": robot.q, "v": robot.v}

    monkeypatch.setattr(station_module, "_add_odometry", bare)
    experiment = build_diagram(load_scenario("experiment2"))
    leaks = truth_leaks(experiment.diagram, experiment.controller, experiment.station)
    assert {leak.input_port.rsplit(":", 1)[1] for leak in leaks} == {"q", "v", "X_WC_frame"}


def _planar(q):
    x, y, psi = q[:3]
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, x], [s, c, y], [0, 0, 1]])


def test_an_odometry_bias_moves_the_reconstruction_with_the_odometrys_world():
    """With q biased by b, the controller's world is the true one moved by
    X_WP(q + b) X_WP(q)⁻¹: the reconstructed target sits there, not at the truth."""
    bias = [0.3, 0.2, 0.05, 0.0, 0.0, 0.0]
    scenario = load_scenario(
        "experiment2",
        ["robot.plant=reduced", "duration_s=1.5", "camera.noise_std_px=0",
         f"robot_faults.odometry={{q_bias: {bias}}}"],
    )  # fmt: skip
    s = run_scenario(scenario, None, figures=False, replay=False).signals
    k = -1
    seen = s["target_p_hat"][k]
    truth = s["target_p"][k]
    moved = _planar(s["q"][k]) @ np.linalg.inv(_planar(s["q_true"][k])) @ [*truth[:2], 1.0]
    to_odometry_world = float(np.linalg.norm(seen[:2] - moved[:2]))
    to_truth = float(np.linalg.norm(seen[:2] - truth[:2]))
    assert to_odometry_world < 0.01
    assert to_truth > 0.3
    assert seen[2] == pytest.approx(truth[2], abs=0.01)  # the height does not move
