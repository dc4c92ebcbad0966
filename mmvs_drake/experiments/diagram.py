"""An experiment: the station, the controller of Fig. 3 and the loggers, composed.

::

    ┌─ station (make_station) ─────────────┐   features_px, valid, X_WC_frame,
    │ robot plant, scene, target, camera,  │── q, v, range_* ──►┌─ visual_servo_controller ─┐
    │ range sensor                         │◄──────── v_ref ────│ reconstruction, α-β, eq. 9,│
    └──────────────────────────────────────┘                    │ avoidance, compensator     │
                                                                └────────────────────────────┘

:func:`build_diagram` builds it for a scenario. The logged signals are the
scenario's ``loggers``, by the names of :data:`SIGNALS`: a ``Multiplexer``
(``log_signals_mux``) stacks them into one ``LogVectorOutput`` sink
(``log_signals``) at the frame rate, and :meth:`ExperimentDiagram.signal_logs`
splits the log by signal again. One sink rather than one per signal: every sink
is a periodic event that the Simulator checks at every step, and 25 of them cost
about a fifth of a geometric run on the reduced plant (``docs/performance.md``).
The loop's timing is the scenario's :class:`~mmvs_drake.control.timing.LoopTiming`
(``docs/architecture.md``).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, Diagram, DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from mmvs_drake.checks import require_positive
from mmvs_drake.control.visual_servo import add_visual_servo_controller
from mmvs_drake.scenarios.scenario import Scenario, visual_servo_params
from mmvs_drake.scenarios.station import Station, make_station
from mmvs_drake.vision.frame_recorder import FrameRecorder

#: The names of the Multiplexer that stacks the logged signals and of its one sink.
SIGNAL_MUX, SIGNAL_LOG = "log_signals_mux", "log_signals"

#: The signals an experiment can log: name → (subsystem, output port).
SIGNALS = {
    "features": ("station", "features_px"),
    "valid": ("station", "valid"),
    "q": ("station", "q"),
    "v": ("station", "v"),
    "q_true": ("station", "q_true"),
    "v_true": ("station", "v_true"),
    "p_WM": ("station", "target_p_WM"),
    "target_positions": ("station", "target_positions"),
    "target_v": ("station", "target_v_W"),
    "laser_distance": ("station", "range_distance_m"),
    "xi": ("visual_servo_controller", "xi_px"),
    "v_c": ("visual_servo_controller", "v_c"),
    "v_ref": ("visual_servo_controller", "v_ref"),
    "chi_hat": ("visual_servo_controller", "chi_hat"),
    "arm_manipulability": ("visual_servo_controller", "arm_manipulability"),
    "visual_manipulability": ("visual_servo_controller", "visual_manipulability"),
    "condition_number": ("visual_servo_controller", "condition_number"),
    "stopped": ("visual_servo_controller", "stopped"),
    "searching": ("visual_servo_controller", "searching"),
    "v_c_scale": ("visual_servo_controller", "v_c_scale"),
    "target_p_hat": ("visual_servo_controller", "target_p_W_hat"),
    "target_v_hat": ("visual_servo_controller", "target_v_W_hat"),
    "coasting": ("visual_servo_controller", "coasting"),
    "depths": ("visual_servo_controller", "depths_m"),
    "obstacle_v": ("visual_servo_controller", "obstacle_v"),
}


def logged_signals(scenario: Scenario) -> list[str]:
    """The names the scenario logs (all of :data:`SIGNALS` when ``loggers`` is null)."""
    if scenario.loggers is None:
        return list(SIGNALS)
    if not scenario.loggers:
        raise ValueError(
            f"loggers: give at least one signal, or null for all of {sorted(SIGNALS)}"
        )
    for i, name in enumerate(scenario.loggers):
        if name not in SIGNALS:
            raise ValueError(f"loggers[{i}]: unknown signal {name!r}; known: {sorted(SIGNALS)}")
    return list(dict.fromkeys(scenario.loggers))


@dataclass
class ExperimentDiagram:
    """A built experiment: its Diagram and the resolved scenario.

    Its parts are found by name: :attr:`station`, :attr:`controller`,
    :attr:`signal_log`. ``signal_slices[name]`` is where signal ``name`` sits in
    the rows of the one log (:meth:`signal_logs`).
    """

    diagram: Diagram
    scenario: Scenario
    signal_names: list[str]
    signal_slices: dict[str, slice]

    @property
    def station(self) -> Station:
        return self.diagram.GetSubsystemByName("station")

    @property
    def controller(self) -> Diagram:
        return self.diagram.GetSubsystemByName("visual_servo_controller")

    @property
    def signal_log(self) -> VectorLogSink:
        """The one ``LogVectorOutput`` sink of every logged signal (``log_signals``)."""
        return self.diagram.GetSubsystemByName(SIGNAL_LOG)

    def signal_logs(self, root_context: Context) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The sample times (s) and each logged signal as an (N, size) array."""
        log = self.signal_log.FindLog(root_context)
        data = log.data().T
        logs = {name: data[:, self.signal_slices[name]].copy() for name in self.signal_names}
        return log.sample_times().copy(), logs

    def set_initial_conditions(self, root_context: Context) -> None:
        """The station's initial state (q0, v = 0, the target at its t = 0 pose)."""
        self.station.set_initial_state(root_context)


def build_diagram(
    scenario: Scenario, meshcat: Meshcat | None = None, video_fps: float | None = None
) -> ExperimentDiagram:
    """Builds the experiment of a (validated) scenario.

    Parameters
    ----------
    scenario : the run's scenario; the station resolves it.
    meshcat : when given, a MeshcatVisualizer draws the scene.
    video_fps : with the rendered camera, record what the robot saw at this rate
        (a :class:`~mmvs_drake.vision.frame_recorder.FrameRecorder` named
        ``frame_recorder``).
    """
    names = logged_signals(scenario)
    if video_fps is not None:
        if scenario.camera_type != "rendered":
            raise ValueError(
                "--video-fps: recording needs the rendered camera (--camera rendered)"
            )
        require_positive("--video-fps", video_fps)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario, meshcat))
    s = station.scenario
    add_visual_servo_controller(builder, station, visual_servo_params(s), station.kinematics)
    ports = [builder.GetSubsystemByName(SIGNALS[n][0]).GetOutputPort(SIGNALS[n][1]) for n in names]
    sizes = [port.size() for port in ports]
    mux = builder.AddNamedSystem(SIGNAL_MUX, Multiplexer(sizes))
    for i, port in enumerate(ports):
        builder.Connect(port, mux.get_input_port(i))
    LogVectorOutput(mux.get_output_port(), builder, station.timing.frame_period_s).set_name(
        SIGNAL_LOG
    )
    ends = np.cumsum([0, *sizes])
    slices = {
        name: slice(int(a), int(b)) for name, a, b in zip(names, ends[:-1], ends[1:], strict=True)
    }
    if video_fps is not None:
        camera = s.camera_params
        recorder = builder.AddNamedSystem(
            "frame_recorder", FrameRecorder(1.0 / video_fps, camera.width_px, camera.height_px)
        )
        builder.Connect(station.GetOutputPort("color_image"), recorder.get_input_port())
    diagram = builder.Build()
    diagram.set_name(f"mmvs_{s.name}")
    return ExperimentDiagram(diagram, s, names, slices)
