"""An experiment: the station, the scenario's controller and the loggers, composed.

::

    ┌─ station (make_station) ─────────────┐   features_px, valid, X_WC_frame,
    │ robot plant, scene, target, camera,  │── q, v, range_* ──►┌─ controller ──────────────┐
    │ range sensor                         │◄──────── v_ref ────│ any Controller (the paper's│
    └──────────────────────────────────────┘                    │ Fig. 3 by default)         │
                                                                └────────────────────────────┘

:func:`build_diagram` builds it for a scenario: the station, and its controller added by
:meth:`~mmvs_drake.control.interface.Controller.add_to`. The logged signals are the
scenario's ``loggers``, by the names of :func:`signal_ports`: the station's
(:data:`STATION_SIGNALS`), ``v_ref``, and those the controller offers
(:attr:`~mmvs_drake.control.interface.Controller.signals`). A ``Multiplexer``
(``log_signals_mux``) stacks them into one ``LogVectorOutput`` sink (``log_signals``) at
the frame rate, and :meth:`ExperimentDiagram.signal_logs` splits the log by signal again:
one sink rather than one per signal (docs/performance.md).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import Meshcat
from pydrake.systems.framework import Context, Diagram, DiagramBuilder, System
from pydrake.systems.primitives import LogVectorOutput, Multiplexer, VectorLogSink

from mmvs_drake.checks import require_positive
from mmvs_drake.control.interface import Controller
from mmvs_drake.scenarios.scenario import Scenario
from mmvs_drake.scenarios.station import Station, make_station
from mmvs_drake.vision.frame_recorder import FrameRecorder

#: The names of the Multiplexer that stacks the logged signals and of its one sink.
SIGNAL_MUX, SIGNAL_LOG = "log_signals_mux", "log_signals"
#: The name of the controller subsystem.
CONTROLLER = "controller"

#: The station's signals an experiment can log: name → its output port.
STATION_SIGNALS = {
    "features": "features_px",
    "features_true": "features_true_px",
    "tag_poses_true": "tag_poses_true",
    "valid": "valid",
    "q": "q",
    "v": "v",
    "q_true": "q_true",
    "v_true": "v_true",
    "p_WM": "target_p_WM",
    "target_positions": "target_positions",
    "target_v": "target_v_W",
    "laser_distance": "range_distance_m",
    "v_cmd": "v_cmd",
    "safety_active": "safety_active",
    "safety_amount": "safety_amount",
    "safety_stale": "safety_stale",
}


def signal_ports(controller: type[Controller]) -> dict[str, tuple[str, str]]:
    """The signals an experiment with ``controller`` can log: name → (subsystem, port)."""
    signals = {name: ("station", port) for name, port in STATION_SIGNALS.items()}
    signals["v_ref"] = (CONTROLLER, "v_ref")
    signals.update({name: (CONTROLLER, port) for name, port in controller.signals.items()})
    return signals


def logged_signals(scenario: Scenario) -> list[str]:
    """The names the scenario logs (every signal of :func:`signal_ports` when ``loggers``
    is null)."""
    known = signal_ports(scenario.controller.cls)
    if scenario.loggers is None:
        return list(known)
    if not scenario.loggers:
        raise ValueError(f"loggers: give at least one signal, or null for all of {sorted(known)}")
    for i, name in enumerate(scenario.loggers):
        if name not in known:
            raise ValueError(
                f"loggers[{i}]: unknown signal {name!r}; {scenario.controller.name} and the "
                f"station offer {sorted(known)}"
            )
    return list(dict.fromkeys(scenario.loggers))


@dataclass
class ExperimentDiagram:
    """A built experiment: its Diagram and the scenario (its target placed).

    Its parts are found by name: :attr:`station`, :attr:`controller`, :attr:`signal_log`.
    ``signal_slices[name]`` is where signal ``name`` sits in the rows of the one log
    (:meth:`signal_logs`).
    """

    diagram: Diagram
    scenario: Scenario
    signal_names: list[str]
    signal_slices: dict[str, slice]

    @property
    def station(self) -> Station:
        return self.diagram.GetSubsystemByName("station")

    @property
    def controller(self) -> System:
        return self.diagram.GetSubsystemByName(CONTROLLER)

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


def add_controller(builder: DiagramBuilder, station: Station, scenario: Scenario) -> System:
    """Adds the scenario's controller (``scenario.controller``) to ``builder`` and closes the
    loop on ``station`` by port name (:meth:`Controller.add_to`)."""
    choice = scenario.controller
    return choice.cls(choice.config, station.info).add_to(builder, station)


#: A hook that adds systems to an experiment: ``extend(builder, station, controller)``.
Extension = Callable[[DiagramBuilder, Station, System], None]


def build_diagram(
    scenario: Scenario,
    meshcat: Meshcat | None = None,
    video_fps: float | None = None,
    extend: Extension | None = None,
) -> ExperimentDiagram:
    """Builds the experiment of a loaded scenario.

    Parameters
    ----------
    scenario : the run's scenario; the station places its target.
    meshcat : when given, a MeshcatVisualizer draws the scene.
    video_fps : with the rendered camera, record what the robot saw at this rate
        (a :class:`~mmvs_drake.vision.frame_recorder.FrameRecorder` named
        ``frame_recorder``).
    extend : called with the builder, the station and the controller before the build
        (``mmvs run --record`` adds its recorders so).
    """
    names = logged_signals(scenario)
    if video_fps is not None:
        if not scenario.camera.rendered:
            raise ValueError(
                "--video-fps: recording needs the rendered camera (--camera rendered)"
            )
        require_positive("--video-fps", video_fps)
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario, meshcat))
    s = station.scenario
    controller = add_controller(builder, station, s)
    signals = signal_ports(s.controller.cls)
    ports = [builder.GetSubsystemByName(signals[n][0]).GetOutputPort(signals[n][1]) for n in names]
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
    if extend is not None:
        extend(builder, station, controller)
    diagram = builder.Build()
    diagram.set_name(f"mmvs_{s.name}")
    return ExperimentDiagram(diagram, s, names, slices)
