"""``mmvs control``: any controller as a process, driven by the station's messages.

The controller (``scenario.controller``, by the registry: shipped, plugin or
``module:attribute``) is wired by :meth:`~mmvs_drake.control.interface.Controller.add_to`
to a stand-in of the station (:func:`~mmvs_drake.bridge.wiring.make_remote_station`)
whose sensor ports are the messages received, as in one process. The node runs on the
station's clock, as a ROS 2 node with ``use_sim_time``: when ``/clock`` shows t, every
message up to t has arrived, and the node advances its diagram to t, so each block reads
what it would have read from the station's ports. After each advance it publishes
``v_ref`` through the :class:`~mmvs_drake.bridge.watchdog.CommandGate` (ramps from the
robot's measured v at its start, to zero while the sensors are stale). It starts at the
first clock after the odometry came (a restarted node joins a running station), and
stops at the scenario's duration with a zero command.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, System
from pydrake.systems.primitives import LogVectorOutput, Multiplexer

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.systems import CommandStream
from mmvs_drake.bridge.timeline import SensorTimelines
from mmvs_drake.bridge.topics import (
    GEOMETRIC_CAMERA_TOPICS,
    RENDERED_CAMERA_TOPICS,
    STATE_TOPICS,
)
from mmvs_drake.bridge.transport import Inbox, LinkFaults, Message
from mmvs_drake.bridge.watchdog import CommandGate
from mmvs_drake.bridge.wiring import make_remote_station
from mmvs_drake.scenarios.scenario import Scenario
from mmvs_drake.scenarios.station import station_info

#: How far past a clock time the node advances (s): the events at that time run, with
#: their times' rounding (a periodic event at 1.0080000000000002 for a clock at 1.008).
EPSILON_S = 1e-9


@dataclass
class ControlOptions:
    """The control process's settings.

    Attributes
    ----------
    stale_frames : the age, in camera frames, beyond which the newest frame or odometry
        is stale (the gate ramps the command to zero).
    wait_s : how long to wait for the station at the start.
    silence_s : how long the station may be silent before the node gives up.
    faults : the link's faults (tests: ``--link-delay``, ``--link-drop``).
    """

    stale_frames: float = 3.0
    wait_s: float = 30.0
    silence_s: float = 10.0
    faults: LinkFaults = field(default_factory=LinkFaults)

    def validate(self) -> None:
        for flag, value in (
            ("--stale-frames", self.stale_frames),
            ("--wait", self.wait_s),
            ("--silence", self.silence_s),
        ):
            if not (np.isfinite(value) and value > 0):
                raise ValueError(f"{flag} must be > 0, got {value!r}")


def subscribed_topics(rendered: bool) -> tuple[str, ...]:
    """The station's topics the node reads; ``/clock`` last (the station waits for it)."""
    camera = RENDERED_CAMERA_TOPICS if rendered else GEOMETRIC_CAMERA_TOPICS
    return (*STATE_TOPICS, *camera, "/scan", "/scan/nearest", "/clock")


class ClockFeeder:
    """Received messages into the timelines: each available from the clock time that
    follows it. Checks the station's camera against the scenario's once."""

    def __init__(self, timelines: SensorTimelines):
        self.timelines = timelines
        self.pending: list[Message] = []
        self.clock_ns: int | None = None
        self._camera_checked = False

    def feed(self, messages: list[Message]) -> int | None:
        """Take ``messages`` in order; returns the newest clock time (ns) seen so far."""
        for message in messages:
            if message.topic == "/clock":
                self.clock_ns = codec.decode_clock(message.data)
                for waiting in self.pending:
                    self.timelines.add(waiting.topic, waiting.data, self.clock_ns)
                self.pending.clear()
            elif message.topic == "/camera/camera_info":
                self._check_camera(message.data)
            else:
                self.pending.append(message)
        return self.clock_ns

    def _check_camera(self, data: bytes) -> None:
        if self._camera_checked:
            return
        _, width, height, focal = codec.decode_camera_info(data)
        camera = self.timelines.info.camera
        if (width, height, focal) != (camera.width_px, camera.height_px, camera.focal_px):
            raise ValueError(
                f"the station's camera is {width}×{height} px, f = {focal:g} px; this "
                f"scenario's is {camera.width_px}×{camera.height_px} px, f = "
                f"{camera.focal_px:g} px: run both with the same scenario"
            )
        self._camera_checked = True


@dataclass
class ControlRun:
    """A built control node: its simulator, the timelines it reads, its command stream."""

    simulator: Simulator
    timelines: SensorTimelines
    stream: CommandStream
    publisher: System
    label: str
    signal_names: list[str]
    signal_slices: dict[str, slice]


def build_control(scenario: Scenario, link, options: ControlOptions) -> ControlRun:
    """The controller of ``scenario`` wired to a remote station on ``link``, logging
    ``v_ref`` and the signals it offers once a frame."""
    info = station_info(scenario)
    codec.warm_up(info.robot)
    rendered = scenario.camera.rendered
    timelines = SensorTimelines(info)
    frame_s = info.timing.frame_period_s
    gate = CommandGate(info.limits.acceleration, options.stale_frames * frame_s)
    stream = CommandStream(
        info.robot, lambda topic, _, data: link.publish(topic, data), frame_s, gate
    )
    builder = DiagramBuilder()
    remote = builder.AddSystem(make_remote_station(timelines, stream, rendered))
    choice = scenario.controller
    controller = choice.cls(choice.config, info).add_to(builder, remote)
    ports = {"v_ref": "v_ref", **choice.cls.signals}
    sizes = [controller.GetOutputPort(port).size() for port in ports.values()]
    mux = builder.AddNamedSystem("log_signals_mux", Multiplexer(sizes))
    for i, port in enumerate(ports.values()):
        builder.Connect(controller.GetOutputPort(port), mux.get_input_port(i))
    LogVectorOutput(mux.get_output_port(), builder, frame_s).set_name("log_signals")
    ends = np.cumsum([0, *sizes])
    slices = {n: slice(int(a), int(b)) for n, a, b in zip(ports, ends[:-1], ends[1:], strict=True)}
    diagram = builder.Build()
    diagram.set_name(f"mmvs_control_{scenario.name}")
    publisher = remote.GetSubsystemByName("command_publisher")
    return ControlRun(
        Simulator(diagram), timelines, stream, publisher, choice.label, list(ports), slices
    )


def wait_for_start(inbox: Inbox, feeder: ClockFeeder, wait_s: float) -> int:
    """The first clock time (ns) at which the odometry and joint states are available.

    Raises
    ------
    ValueError
        Nothing came within ``wait_s``.
    """
    deadline = time.monotonic() + wait_s
    start = None
    while time.monotonic() < deadline and start is None:
        for message in inbox.drain(timeout_s=0.05):  # one by one: the first such clock,
            clock = feeder.feed([message])  # not the batch's last (the rest are fed too)
            ready = clock is not None and all(feeder.timelines.has(t) for t in STATE_TOPICS)
            if ready and start is None:
                start = clock
    if start is not None:
        return start
    raise ValueError(
        f"no station's /clock with /odom and /joint_states within --wait {wait_s:g} s "
        "(start one with: mmvs station SCENARIO)"
    )


@dataclass
class ControlStats:
    """What the node did: its start and end (s of the station's clock), and how often
    the station went silent (the node sent zero)."""

    start_s: float = float("nan")
    end_s: float = float("nan")
    silences: int = 0


def _advance(run: ControlRun, clock_ns: int) -> None:
    """Advance to the clock time (and its events), then publish the command."""
    simulator = run.simulator
    simulator.AdvanceTo(clock_ns * 1e-9 + EPSILON_S)
    publisher = run.publisher
    publisher.ForcedPublish(publisher.GetMyContextFromRoot(simulator.get_context()))
    run.timelines.forget_before(clock_ns - 1_000_000_000)


def follow_clock(
    run: ControlRun,
    inbox: Inbox,
    feeder: ClockFeeder,
    options: ControlOptions,
    end_s: float,
    echo=print,
    stats: ControlStats | None = None,
) -> ControlStats:
    """Run the controller on the station's clock until ``end_s`` (see the module
    docstring), filling ``stats``; a silence of ``stale`` wall time sends a zero command.

    Raises
    ------
    RuntimeError
        The station was silent for ``options.silence_s``.
    """
    stats = stats if stats is not None else ControlStats()
    start_ns = wait_for_start(inbox, feeder, options.wait_s)
    context = run.simulator.get_mutable_context()
    context.SetTime(start_ns * 1e-9)
    run.simulator.Initialize()
    stats.start_s = start_ns * 1e-9
    echo(f"  following the station's clock from t = {stats.start_s:.3f} s")
    stale_s = run.stream.gate.stale_s
    last_message, last_zero, done_ns = time.monotonic(), 0.0, start_ns - 1
    while done_ns * 1e-9 < end_s - 1e-6:
        messages = inbox.drain(timeout_s=min(stale_s, 0.05))
        now = time.monotonic()
        if messages:
            last_message = now
            clock = feeder.feed(messages)
            if clock is not None and clock > done_ns:
                _advance(run, clock)
                done_ns = clock
            continue
        if now - last_message > options.silence_s:
            raise RuntimeError(
                f"no message from the station for {options.silence_s:g} s "
                f"(its clock stopped at t = {done_ns * 1e-9:.3f} s)"
            )
        if now - last_message > stale_s and now - last_zero > stale_s:
            _send_zero(run, done_ns * 1e-9)
            stats.silences += now - last_zero > 2 * stale_s
            last_zero = now
    stats.end_s = done_ns * 1e-9
    _send_zero(run, stats.end_s)
    return stats


def _send_zero(run: ControlRun, t_s: float) -> None:
    """A zero command now, and the gate restarted from it (a later command ramps up)."""
    zero = np.zeros(run.timelines.info.robot.num_v)
    run.stream.gate.restart(t_s, zero)
    run.stream.send(t_s, zero)


def run_control(
    scenario: Scenario, link, options: ControlOptions, out: Path | None = None, echo=print
) -> dict:
    """Runs ``scenario``'s controller against the station on ``link``; returns (and
    writes to ``out``: ``control.json``, ``control_signals.npz``) what it did."""
    options.validate()
    run = build_control(scenario, link, options)
    inbox = link.subscribe(subscribed_topics(scenario.camera.rendered))
    feeder = ClockFeeder(run.timelines)
    echo(f"  controller {run.label}: waiting for the station (up to {options.wait_s:g} s)")
    stats = ControlStats()
    try:
        follow_clock(run, inbox, feeder, options, scenario.duration_s, echo, stats)
    finally:  # what it did, also when the station went silent
        summary = _summary(run, stats, link)
        if out is not None:
            out.mkdir(parents=True, exist_ok=True)
            (out / "control.json").write_text(json.dumps(summary, indent=2) + "\n")
            np.savez_compressed(out / "control_signals.npz", **control_signals(run))
    return summary


def _summary(run: ControlRun, stats: ControlStats, link) -> dict:
    gate = run.stream.gate
    return {
        "controller": run.label,
        "start_s": stats.start_s,
        "end_s": stats.end_s,
        "commands_sent": run.stream.sent,
        "sensor_stops": gate.stops,
        "resumes": gate.resumes,
        "resumed_at_s": gate.resumed_at_s,
        "station_silences": stats.silences,
        "messages_dropped": getattr(link, "dropped", 0),
    }


def control_signals(run: ControlRun) -> dict[str, np.ndarray]:
    """The node's logged signals (``t``, ``v_ref`` and the controller's), once a frame."""
    system = run.simulator.get_system()
    sink = system.GetSubsystemByName("log_signals")
    log = sink.FindLog(run.simulator.get_context())
    data = log.data().T
    signals = {"t": log.sample_times().copy()}
    for name in run.signal_names:
        values = data[:, run.signal_slices[name]]
        signals[name] = values[:, 0] if values.shape[1] == 1 else values.copy()
    return signals
