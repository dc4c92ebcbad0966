"""``mmvs replay``: a recording's camera and odometry fed, open loop, into a controller.

The recorded messages become available at their log times
(:class:`~mmvs_drake.bridge.timeline.SensorTimelines`); a remote station
(:func:`~mmvs_drake.bridge.wiring.make_remote_station`) offers them as the station's
sensor ports, with the marker detector on the recorded images (or the recorded features),
and the controller is wired to it as in ``mmvs run``. Its ``v_ref`` is read at each
recorded command's exact time (:data:`~mmvs_drake.bridge.record.EXACT_TIMES`; else just
before its nanosecond, :data:`SAMPLE_LEAD_S`), as the recording's publication read it.
On a recording of our own run the controller reads, at each of its updates, what it read
then, so the replayed commands equal the recorded ones but for what the messages round
(:mod:`~mmvs_drake.bridge.codec`).
"""

from __future__ import annotations

import tempfile
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.record import Recording
from mmvs_drake.bridge.systems import CommandStream
from mmvs_drake.bridge.timeline import SensorTimelines, Timeline
from mmvs_drake.bridge.topics import GEOMETRIC_CAMERA_TOPICS, RENDERED_CAMERA_TOPICS, STATE_TOPICS
from mmvs_drake.bridge.wiring import make_remote_station
from mmvs_drake.robot.description import Robot
from mmvs_drake.scenarios.scenario import Scenario, load_scenario
from mmvs_drake.scenarios.station import station_info

#: Where the replayed commands go in the output file, beside the recorded ones.
REPLAY_PREFIX = "/replay"
CAMERA_INPUTS = ("images", "features")
#: How long before a recorded command's time the replay reads v_ref (s): less than any
#: two of the loop's event times apart, more than their rounding.
SAMPLE_LEAD_S = 5e-7


def recorded_scenario(
    recording: Recording, overrides=(), robot: str | None = None, controller: str | None = None
) -> Scenario:
    """The scenario a recording of ours holds (its metadata), with ``overrides``.

    Raises
    ------
    ValueError
        A file without one (give ``--scenario``).
    """
    text = recording.metadata.get("scenario")
    if not text:
        raise ValueError(
            f"{recording.path}: holds no mmvs scenario; give the robot's and camera's with "
            "--scenario NAME"
        )
    with tempfile.TemporaryDirectory() as folder:
        path = Path(folder) / "recorded_scenario.yaml"
        path.write_text(text)
        return load_scenario([str(path)], list(overrides), robot=robot, controller=controller)


def command_series(recording_or_messages, robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """(times ns, v_ref N×num_v) of a command stream: each ``/cmd_vel`` with the newest
    ``/arm_controller/commands`` at its time (``{topic: [(t_ns, data)]}``)."""
    messages = getattr(recording_or_messages, "messages", recording_or_messages)
    arm = Timeline(np.zeros(robot.num_arm_joints))
    for t_ns, data in messages.get("/arm_controller/commands", []):
        arm.append(t_ns, codec.decode_arm_command(data, robot))
    times, values = [], []
    for t_ns, data in messages.get("/cmd_vel", []):
        times.append(t_ns)
        values.append(np.concatenate([codec.decode_twist(data, robot)[1], arm.at(t_ns)]))
    return np.array(times, dtype=np.int64), np.array(values).reshape(-1, robot.num_v)


def held_difference(
    times_a: np.ndarray, values_a: np.ndarray, times_b: np.ndarray, values_b: np.ndarray
) -> np.ndarray:
    """max over time of |a − b| per entry (num_v), a and b held between their samples,
    at every sample time of either (zero before a stream's first)."""
    union = np.union1d(times_a, times_b)

    def held(times, values):
        i = np.searchsorted(times, union, side="right") - 1
        out = np.zeros((union.size, values.shape[1]))
        out[i >= 0] = values[i[i >= 0]]
        return out

    if union.size == 0:
        return np.zeros(values_a.shape[1])
    return np.max(np.abs(held(times_a, values_a) - held(times_b, values_b)), axis=0)


@dataclass
class ReplayResult:
    """The replayed commands beside the recorded ones (times ns, values N×num_v)."""

    recorded_t: np.ndarray
    recorded: np.ndarray
    replayed_t: np.ndarray
    replayed: np.ndarray
    messages: list[tuple[str, int, bytes]]
    camera_input: str

    @property
    def max_abs_difference(self) -> np.ndarray:
        return held_difference(self.recorded_t, self.recorded, self.replayed_t, self.replayed)


def sensor_timelines(recording: Recording, scenario: Scenario, camera_input: str):
    """The recording's sensors as timelines (available from their log times)."""
    info = station_info(scenario)
    camera = RENDERED_CAMERA_TOPICS if camera_input == "images" else GEOMETRIC_CAMERA_TOPICS
    camera = tuple(t for t in camera if t != "/camera/camera_info")
    recording.require(STATE_TOPICS, "the odometry")
    recording.require(camera, f"the camera's {camera_input}")
    timelines = SensorTimelines(info)
    for topic in (*STATE_TOPICS, *camera, "/scan", "/scan/nearest"):
        messages = recording.messages.get(topic, [])
        for (t_ns, data), exact in zip(messages, recording.exact(topic), strict=True):
            timelines.add(topic, data, t_ns, exact)
    return timelines


def replay(recording: Recording, scenario: Scenario, camera_input: str | None = None):
    """Replays ``recording`` into ``scenario``'s controller (see the module docstring):
    its ``v_ref`` at each recorded command's log time (each ``/odom`` one when the file
    has no commands), as a publication then would have seen it."""
    if camera_input is None:
        camera_input = "images" if "/camera/image_raw" in recording.messages else "features"
    if camera_input not in CAMERA_INPUTS:
        raise ValueError(f"--camera-input {camera_input!r}: one of {CAMERA_INPUTS}")
    timelines = sensor_timelines(recording, scenario, camera_input)
    info = timelines.info
    unused = CommandStream(info.robot, lambda *message: None, info.timing.frame_period_s, None)
    builder = DiagramBuilder()
    remote = builder.AddSystem(make_remote_station(timelines, unused, camera_input == "images"))
    choice = scenario.controller
    controller = choice.cls(choice.config, info).add_to(builder, remote)
    simulator = Simulator(builder.Build())
    recorded_t, recorded = command_series(recording, info.robot)
    source = "/cmd_vel" if recorded_t.size else "/odom"
    times = np.array([t for t, _ in recording.messages[source]], dtype=np.int64)
    simulator.Initialize()
    v_ref = controller.GetOutputPort("v_ref")
    context = controller.GetMyContextFromRoot(simulator.get_context())
    values, messages = [], []
    for t_ns, exact in zip(times, recording.exact(source), strict=True):
        # At the publication's exact time when the file has it, else just before its
        # nanosecond: after every update of an earlier time, whatever the rounding of the
        # event times (an update "at 0.03" may fall at 0.029999999999999999).
        at = exact if exact is not None else t_ns * 1e-9 - SAMPLE_LEAD_S
        if at > simulator.get_context().get_time():
            simulator.AdvanceTo(at)
        values.append(v_ref.Eval(context).copy())
        twist, arm = codec.encode_commands(t_ns * 1e-9, values[-1], info.robot)
        messages += [("/cmd_vel", int(t_ns), twist), ("/arm_controller/commands", int(t_ns), arm)]
    replayed = np.array(values).reshape(-1, info.robot.num_v)
    return ReplayResult(recorded_t, recorded, np.asarray(times), replayed, messages, camera_input)


def write_replay(path: Path, recording: Recording, result: ReplayResult, names) -> dict:
    """An MCAP of the recorded commands and, under :data:`REPLAY_PREFIX`, the replayed
    ones; returns the messages written per channel."""
    from mmvs_drake.bridge.record import McapRecorder
    from mmvs_drake.bridge.topics import TOPICS

    metadata = {"replay_of": str(recording.path), **recording.metadata}
    with McapRecorder(path, names, metadata) as recorder:
        for topic in ("/cmd_vel", "/arm_controller/commands"):
            for t_ns, data in recording.messages.get(topic, []):
                recorder.write(names[topic], TOPICS[topic].type, t_ns, data)
        for topic, t_ns, data in result.messages:
            recorder.write(REPLAY_PREFIX + names[topic], TOPICS[topic].type, t_ns, data)
    return dict(recorder.counts)
