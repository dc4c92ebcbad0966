"""``mmvs station``: the simulated station as a process, driven by commands over the link.

The station is ``mmvs run``'s (:func:`~mmvs_drake.scenarios.station.make_station`)
without its controller: a :class:`~mmvs_drake.bridge.systems.SensorPublisher` publishes
its sensors, a :class:`~mmvs_drake.bridge.systems.CommandSubscriber` feeds the commands
it receives to ``v_ref`` (zeroing a part whose command is older than
``command_timeout_frames`` frames), and the Simulator paces to ``realtime_factor`` ×
real time. It publishes ``/clock`` after each step's messages (a controller on the
station's clock computes the time t only when everything of t has arrived). It waits for
a controller to subscribe before it starts, and logs what ``mmvs run`` logs (``v_ref``
being what it received), plus what it saw of the link (:class:`StationLog`,
``link.json``).
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import ApplySimulatorConfig, Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from mmvs_drake.bridge import codec, latency
from mmvs_drake.bridge.systems import CommandSubscriber, Sink
from mmvs_drake.bridge.topics import COMMAND_TOPICS, TOPICS
from mmvs_drake.bridge.transport import Inbox, Message
from mmvs_drake.bridge.wiring import add_sensor_publisher, stage_grid
from mmvs_drake.control.interface import StationInfo
from mmvs_drake.control.timing import STAGES
from mmvs_drake.experiments.diagram import SIGNAL_LOG, STATION_SIGNALS, ExperimentDiagram
from mmvs_drake.experiments.metrics import json_safe, run_metrics
from mmvs_drake.scenarios.scenario import Scenario
from mmvs_drake.scenarios.station import make_station


@dataclass
class StationOptions:
    """The station process's settings.

    Attributes
    ----------
    realtime_factor : simulated seconds per wall second (``--realtime-factor``).
    wait_s : how long to wait for a controller before starting (0: start at once).
    command_timeout_frames : the watchdog's timeout, in camera frames.
    state_rate_hz : the rate of ``/odom`` and ``/joint_states`` (None: every plant step;
        100 Hz, a joint_state_broadcaster's, by default).
    stop_tolerance : the speed (max |v|, m/s or rad/s) below which the robot is at rest
        (1 cm/s, 0.01 rad/s).
    """

    realtime_factor: float = 1.0
    wait_s: float = 30.0
    command_timeout_frames: float = 3.0
    state_rate_hz: float | None = 100.0
    stop_tolerance: float = 0.01

    def validate(self) -> None:
        for name in ("realtime_factor", "command_timeout_frames"):
            value = getattr(self, name)
            if not (np.isfinite(value) and value > 0):
                flag = "--" + name.replace("_", "-").replace("-frames", "")
                raise ValueError(f"{flag} must be > 0, got {value!r}")
        if not self.wait_s >= 0:
            raise ValueError(f"--wait must be >= 0 s, got {self.wait_s!r}")
        if self.state_rate_hz is not None and not self.state_rate_hz > 0:
            raise ValueError(f"--state-rate must be > 0 Hz, got {self.state_rate_hz!r}")


class StationLog:
    """What the station saw of the link, on its wall clock (``time.monotonic()``): its
    clock publications, the frames it published (``frame_topic``: what the controller
    reads, the image or the features), the commands it received, the watchdog's events."""

    def __init__(self, frame_topic: str, capture_lag_s: float):
        self.frame_topic, self.capture_lag_s = frame_topic, capture_lag_s
        self.clock: list[tuple[int, float]] = []
        self.frames: list[tuple[int, float]] = []  # capture ns, publication wall s
        # stamp ns, arrival wall s, latched at (s), 1.0 if the twist changed
        self.commands: list[tuple[int, float, float, float]] = []
        self.watchdog: list[dict] = []
        self._timed_out = True
        self._stopping: dict | None = None
        self._last_twist = b""
        self.samples: dict[str, np.ndarray] = {}

    def published(self, topic: str, t_s: float, data: bytes) -> None:
        if topic == self.frame_topic:
            self.frames.append((codec.stamp_ns(t_s - self.capture_lag_s), time.monotonic()))

    def received(self, t_s: float, message: Message) -> None:
        if message.topic == "/cmd_vel":
            stamp = codec.twist_stamp_ns(message.data)
            twist = bytes(message.data[-48:])  # the Twist's six float64, CDR little-endian
            changed = not self.commands or twist != self._last_twist
            self.commands.append((stamp, message.arrived_s, t_s, float(changed)))
            self._last_twist = twist

    def step(self, t_s: float, timed_out: bool, speed, tolerance: float) -> None:
        """After each simulator step: the watchdog's state and (``speed()``, called only
        while the robot stops) the robot's max |v|."""
        self.clock.append((codec.stamp_ns(t_s), time.monotonic()))
        if timed_out and not self._timed_out and self.commands:
            last = self.commands[-1][2]
            self._stopping = {"last_command_s": last, "timed_out_s": t_s, "at_rest_s": None}
            self.watchdog.append(self._stopping)
        if self._stopping is not None and speed() < tolerance:
            self._stopping["at_rest_s"] = t_s
            self._stopping = None
        self._timed_out = timed_out

    def report(self, info: StationInfo) -> dict:
        """``link.json``: the delays (ms, :mod:`~mmvs_drake.bridge.latency`) and events."""
        clock = np.array(self.clock, dtype=float).reshape(-1, 2)
        commands = np.array(self.commands, dtype=float).reshape(-1, 4)
        frames = np.array(self.frames, dtype=float).reshape(-1, 2)
        timing = info.timing
        stage_s = timing.offset_s("kinematic_controller") - timing.capture_offset_s
        stamps, arrivals = commands[:, 0], commands[:, 1]
        ages = latency.command_ages_s(stamps, arrivals, clock[:, 0], clock[:, 1])
        changed = commands[:, 3] > 0.5  # a frame is answered by a new command
        delays = latency.camera_to_command_s(
            frames[:, 0], frames[:, 1], stamps[changed], arrivals[changed], codec.stamp_ns(stage_s)
        )
        self.samples = {"clock": clock, "frames": frames, "commands": commands}
        return {
            "commands_received": int(commands.shape[0]),
            "frames_published": int(frames.shape[0]),
            "frames_answered": int(delays.size),
            "camera_to_command": latency.summary_ms(delays),
            "command_age_on_arrival": latency.summary_ms(ages),
            "watchdog": self.watchdog,
        }


def _tee(*calls):
    """One callable that calls each of ``calls`` (None left out) with its arguments."""
    calls = [call for call in calls if call is not None]

    def tee(*args) -> None:
        for call in calls:
            call(*args)

    return tee


@dataclass
class StationRun:
    """A built station process: the experiment (its diagram and logged signals), the
    receiver of the commands and what the station sees of the link."""

    experiment: ExperimentDiagram
    receiver: CommandSubscriber
    info: StationInfo
    log: StationLog
    interrupted_at_s: float | None = None


def _add_logger(builder: DiagramBuilder, station, receiver, period_s: float):
    """The station's signals and the received ``v_ref`` in one log (``log_signals``)."""
    ports = {name: station.GetOutputPort(port) for name, port in STATION_SIGNALS.items()}
    ports["v_ref"] = receiver.GetOutputPort("v_ref")
    ports["command_timed_out"] = receiver.GetOutputPort("timed_out")
    sizes = [port.size() for port in ports.values()]
    mux = builder.AddNamedSystem("log_signals_mux", Multiplexer(sizes))
    for i, port in enumerate(ports.values()):
        builder.Connect(port, mux.get_input_port(i))
    LogVectorOutput(mux.get_output_port(), builder, period_s).set_name(SIGNAL_LOG)
    ends = np.cumsum([0, *sizes])
    slices = {
        name: slice(int(a), int(b)) for name, a, b in zip(ports, ends[:-1], ends[1:], strict=True)
    }
    return list(ports), slices


def build_station(
    scenario: Scenario,
    inbox: Inbox,
    sink: Sink,
    options: StationOptions,
    on_command=None,
    publish_clock=None,
) -> StationRun:
    """The station of ``scenario`` with the link's systems: its sensors to ``sink``, the
    commands from ``inbox`` (each also given to ``on_command(t_s, message)``), and
    ``publish_clock(t_s)`` after each step's messages when :func:`clock_due`."""
    builder = DiagramBuilder()
    station = builder.AddSystem(make_station(scenario))
    info, rendered = station.info, station.scenario.camera.rendered
    codec.warm_up(info.robot)
    frame_topic = "/camera/image_raw" if rendered else "/camera/features"
    log = StationLog(frame_topic, 0.0 if rendered else info.timing.stage_s)
    period, offset = stage_grid(info)
    timeout = options.command_timeout_frames * info.timing.frame_period_s
    receiver = CommandSubscriber(
        info.robot, inbox, period, offset, timeout, _tee(log.received, on_command)
    )
    builder.AddNamedSystem("command_subscriber", receiver)
    builder.Connect(receiver.GetOutputPort("v_ref"), station.GetInputPort("v_ref"))
    state_period = None if options.state_rate_hz is None else 1.0 / options.state_rate_hz

    def after_step(t_s: float, published: bool) -> None:
        if publish_clock is not None and clock_due(t_s, published, info):
            publish_clock(t_s)

    sink = _tee(log.published, sink)
    add_sensor_publisher(builder, station, info, sink, rendered, state_period, after_step)
    names, slices = _add_logger(builder, station, receiver, info.timing.frame_period_s)
    diagram = builder.Build()
    diagram.set_name(f"mmvs_station_{station.scenario.name}")
    experiment = ExperimentDiagram(diagram, station.scenario, names, slices)
    return StationRun(experiment, receiver, info, log)


def clock_due(t_s: float, published: bool, info: StationInfo) -> bool:
    """Whether the station publishes ``/clock`` after the messages of a step that starts
    at ``t_s``: when it published some, and at each stage of the loop after a capture (a
    controller's blocks update then: :data:`~mmvs_drake.control.timing.STAGES`)."""
    timing = info.timing
    phase = np.mod(t_s - timing.capture_offset_s, timing.frame_period_s)
    return published or phase <= (len(STAGES) - 1) * timing.stage_s + 1e-9


def _monitor(run: StationRun, tolerance: float):
    """The simulator's monitor: the station's faults and the watchdog's log."""
    station, receiver = run.experiment.station, run.receiver
    last = [-np.inf]

    v_true = station.GetOutputPort("v_true")
    timed_out_port = receiver.GetOutputPort("timed_out")

    def monitor(root_context) -> EventStatus:
        station.apply_faults(root_context)
        t = root_context.get_time()
        if t > last[0]:
            last[0] = t
            timed_out = timed_out_port.Eval(receiver.GetMyContextFromRoot(root_context))[0]

            def speed() -> float:
                v = v_true.Eval(station.GetMyContextFromRoot(root_context))
                return float(np.max(np.abs(v)))

            run.log.step(t, timed_out > 0.5, speed, tolerance)
        return EventStatus.Succeeded()

    return monitor


def simulate_station(
    run: StationRun,
    options: StationOptions,
    duration_s: float,
    progress=None,
    publish_clock=None,
) -> tuple[Simulator, float]:
    """Simulates the station at ``options.realtime_factor``; returns the simulator and the
    wall time (s). ``progress(t_s)`` is called about once a simulated second;
    ``publish_clock(duration_s)`` at the end."""
    experiment = run.experiment
    simulator = Simulator(experiment.diagram)
    ApplySimulatorConfig(experiment.scenario.simulator_config, simulator)
    simulator.set_target_realtime_rate(options.realtime_factor)
    simulator.set_monitor(_monitor(run, options.stop_tolerance))
    experiment.set_initial_conditions(simulator.get_mutable_context())
    start = time.monotonic()
    simulator.Initialize()
    t = 0.0
    try:
        while t < duration_s - 1e-9:
            t = min(t + 1.0, duration_s)
            simulator.AdvanceTo(t)
            if progress is not None:
                progress(t)
    except KeyboardInterrupt:  # Ctrl-C: the run ends here, its logs kept
        run.interrupted_at_s = simulator.get_context().get_time()
    if publish_clock is not None and run.interrupted_at_s is None:
        publish_clock(duration_s)  # the end: no step starts there
    return simulator, time.monotonic() - start


def wait_for_controller(link, wait_s: float) -> bool:
    """Declare the station's publishers and wait up to ``wait_s`` for a subscriber of
    ``/clock`` (a control node subscribes to it last); True when one came."""
    link.declare([name for name, topic in TOPICS.items() if name not in COMMAND_TOPICS])
    deadline = time.monotonic() + wait_s
    while time.monotonic() < deadline:
        if link.has_subscriber("/clock"):
            return True
        time.sleep(0.02)
    return link.has_subscriber("/clock")


def write_station_files(
    out: Path, scenario: Scenario, signals: dict, metrics: dict, link: dict, samples=None
):
    """``signals.npz``, ``scenario.yaml``, ``link.json``, ``link_samples.npz`` (the
    :class:`StationLog`'s samples) and, last, ``metrics.json``."""
    from mmvs_drake.experiments.run import staged_out_dir
    from mmvs_drake.scenarios.scenario import scenario_yaml

    with staged_out_dir(out) as staging:
        np.savez_compressed(staging / "signals.npz", **signals)
        (staging / "scenario.yaml").write_text(scenario_yaml(scenario))
        (staging / "link.json").write_text(json.dumps(json_safe(link), indent=2) + "\n")
        if samples:
            np.savez_compressed(staging / "link_samples.npz", **samples)
        (staging / "metrics.json").write_text(json.dumps(json_safe(metrics), indent=2) + "\n")


def station_metrics(run: StationRun, signals: dict, wall_s: float, duration_s: float) -> dict:
    """``mmvs run``'s metrics of the station's signals (its received v_ref), and its
    identity; the controller's own signals are the control node's."""
    scenario = run.experiment.scenario
    return run_metrics(signals, scenario, "remote (mmvs control)", duration_s, wall_s)


def run_station(
    scenario: Scenario,
    link,
    options: StationOptions,
    recorder=None,
    out: Path | None = None,
    echo=print,
) -> dict:
    """Runs the station of ``scenario`` on ``link`` (a :class:`~mmvs_drake.bridge.transport.Link`)
    and returns ``{"metrics", "link", "signals"}``; ``recorder`` (a sink) records what it
    publishes and receives, ``out`` gets the run's files (:func:`write_station_files`).
    Ctrl-C ends the run where it is, with its files (``metrics["interrupted_at_s"]``).

    Raises
    ------
    ValueError
        No controller subscribed within ``options.wait_s``.
    """
    from mmvs_drake.experiments.run import collect_signals

    options.validate()
    inbox = link.subscribe(COMMAND_TOPICS, ordered=False)
    received = None if recorder is None else (lambda t, m: recorder(m.topic, t, m.data))
    sink = _tee(lambda topic, t, data: link.publish(topic, data), recorder)

    def clock(t_s: float) -> None:
        link.publish("/clock", codec.encode_clock(t_s))

    run = build_station(scenario, inbox, sink, options, received, clock)
    duration = run.experiment.scenario.duration_s
    if options.wait_s > 0:
        echo(f"  waiting for a controller (up to {options.wait_s:g} s): mmvs control …")
        if not wait_for_controller(link, options.wait_s):
            raise ValueError(
                f"no controller subscribed within --wait {options.wait_s:g} s "
                "(start one with: mmvs control SCENARIO)"
            )
    else:
        wait_for_controller(link, 0.0)
    echo(f"  running {duration:g} s at {options.realtime_factor:g}× real time")
    simulator, wall = simulate_station(run, options, duration, publish_clock=clock)
    signals = collect_signals(run.experiment, simulator.get_context())
    ran = duration if run.interrupted_at_s is None else run.interrupted_at_s
    metrics = station_metrics(run, signals, wall, ran)
    metrics["interrupted_at_s"] = run.interrupted_at_s
    report = run.log.report(run.info)
    if out is not None:
        write_station_files(out, scenario, signals, metrics, report, run.log.samples)
    return {"metrics": json_safe(metrics), "link": json_safe(report), "signals": signals}
