"""The link's systems wired to a station or a controller, by the station's port names.

- :func:`add_sensor_publisher`: a :class:`~mmvs_drake.bridge.systems.SensorPublisher` on a
  station's sensor ports (the station process; ``mmvs run --record``).
- :func:`add_command_recorder`: the controller's ``v_ref`` as the command topics, at the
  end of each step when it changed (``mmvs run --record``).
- :func:`make_remote_station`: what a controller in its own process is wired to, a
  Diagram with the station's sensor output ports (from received or recorded messages)
  and its ``v_ref`` input (to the command topics): ``Controller.add_to`` wires any
  controller to it as to the simulated station.
"""

from __future__ import annotations

import numpy as np
from pydrake.systems.framework import Diagram, DiagramBuilder, System

from mmvs_drake.bridge.systems import (
    CommandPublisher,
    CommandStream,
    SensorPublisher,
    SensorSubscriber,
    Sink,
)
from mmvs_drake.bridge.timeline import SensorTimelines
from mmvs_drake.control.interface import StationInfo
from mmvs_drake.vision.detector import MarkerDetector

#: The station's ports a SensorPublisher reads (and ``color_image`` with the rendered camera).
PUBLISHED_PORTS = (
    "q",
    "v",
    "features_px",
    "valid",
    "frame_index",
    "X_WC_frame",
    "range_distance_m",
    "range_incidence_rad",
)


def stage_grid(info: StationInfo) -> tuple[float, float]:
    """(period, offset) of the plant-step grid of the loop: every stage from the capture."""
    timing = info.timing
    offset = float(np.round(np.mod(timing.capture_offset_s, timing.stage_s), 9))
    return timing.stage_s, offset


def add_sensor_publisher(
    builder: DiagramBuilder,
    station: System,
    info: StationInfo,
    sink: Sink,
    rendered: bool,
    state_period_s: float | None = None,
    after_step=None,
) -> SensorPublisher:
    """A :class:`SensorPublisher` named ``sensor_publisher`` on ``station``'s ports."""
    publisher = builder.AddNamedSystem(
        "sensor_publisher", SensorPublisher(info, sink, rendered, state_period_s, after_step)
    )
    for name in (*PUBLISHED_PORTS, *(("color_image",) if rendered else ())):
        builder.Connect(station.GetOutputPort(name), publisher.GetInputPort(name))
    return publisher


def command_recorder_stream(info: StationInfo, sink: Sink) -> CommandStream:
    """The stream of a recording: every change of v_ref, and once a frame, ungated."""
    return CommandStream(info.robot, sink, info.timing.frame_period_s, gate=None)


def add_command_recorder(
    builder: DiagramBuilder, controller: System, info: StationInfo, sink: Sink
) -> CommandPublisher:
    """A :class:`CommandPublisher` named ``command_recorder`` on ``controller``'s ``v_ref``,
    publishing at the end of each step when it changed (and once a frame)."""
    recorder = builder.AddNamedSystem(
        "command_recorder", CommandPublisher(command_recorder_stream(info, sink), per_step=True)
    )
    builder.Connect(controller.GetOutputPort("v_ref"), recorder.GetInputPort("v_ref"))
    return recorder


def make_remote_station(
    timelines: SensorTimelines, stream: CommandStream, rendered: bool
) -> Diagram:
    """The Diagram ``station`` of a controller in its own process (see the module
    docstring): a :class:`SensorSubscriber` of ``timelines``, the marker detector on its
    image with the ``rendered`` camera (the station's own, so the features are the same),
    and a :class:`CommandPublisher` of ``stream`` (on forced publishes) behind the input
    ``v_ref``."""
    info = timelines.info
    builder = DiagramBuilder()
    subscriber = builder.AddNamedSystem("sensor_subscriber", SensorSubscriber(timelines, rendered))
    publisher = builder.AddNamedSystem("command_publisher", CommandPublisher(stream))
    for name in ("q", "v", "X_WC_frame", "range_distance_m", "range_incidence_rad"):
        builder.ExportOutput(subscriber.GetOutputPort(name), name)
    camera = subscriber
    if rendered:
        camera = builder.AddNamedSystem("rendered_camera_detector", MarkerDetector(info.camera))
        builder.Connect(
            subscriber.GetOutputPort("color_image"), camera.GetInputPort("color_image")
        )
        builder.ExportOutput(subscriber.GetOutputPort("color_image"), "color_image")
    for name in ("features_px", "valid", "frame_index"):
        builder.ExportOutput(camera.GetOutputPort(name), name)
    builder.ExportInput(publisher.GetInputPort("v_ref"), "v_ref")
    if stream.gate is not None:
        builder.Connect(subscriber.GetOutputPort("v"), publisher.GetInputPort("v"))
        for name in ("sensor_ages_s",):
            builder.Connect(subscriber.GetOutputPort(name), publisher.GetInputPort(name))
    diagram = builder.Build()
    diagram.set_name("station")
    return diagram
