"""Runs recorded as MCAP and replayed (mmvs run --record, mmvs replay).

The file is a ROS 2 MCAP (profile ros2, ros2msg schemas, CDR): Foxglove's own decoder
(mcap-ros2-support, which shares no code with rosbags that wrote it) reads every message
from the schema the file carries, and the values are those of signals.npz. Replaying the
recording into the same controller gives its commands back to numerical precision; into
another controller, other commands.
"""

import numpy as np
import pytest
from mcap.reader import make_reader
from mcap_ros2.decoder import DecoderFactory

from mmvs_drake.bridge.command import recording_metadata
from mmvs_drake.bridge.record import (
    EXACT_TIMES,
    METADATA,
    McapRecorder,
    read_recording,
    recording_extension,
)
from mmvs_drake.bridge.replay import replay
from mmvs_drake.bridge.topics import TOPICS, type_hash
from mmvs_drake.experiments.cli import main
from mmvs_drake.experiments.run import RunSpec, run_scenario

GEOMETRIC_TOPICS = {
    "/odom", "/joint_states", "/camera/features", "/camera/pose", "/scan", "/scan/nearest",
    "/cmd_vel", "/arm_controller/commands",
}  # fmt: skip


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    """A 2 s Experiment II on the reduced plant, recorded as ``mmvs run --record`` does
    (its figures left out): (its signals, the file)."""
    path = tmp_path_factory.mktemp("recorded") / "run.mcap"
    scenario = RunSpec("experiment2", plant="reduced", duration_s=2.0).load()
    with McapRecorder(path, metadata=recording_metadata(scenario, "run")) as recorder:
        result = run_scenario(
            scenario, None, figures=False, replay=False, extend=recording_extension(recorder)
        )
    return result.signals, path


def _decoded(path):
    """{topic: [(log time ns, decoded message)]} by Foxglove's decoder, and the file's
    header, schemas and channels."""
    with open(path, "rb") as file:
        reader = make_reader(file, decoder_factories=[DecoderFactory()])
        messages = {}
        for _, channel, message, decoded in reader.iter_decoded_messages():
            messages.setdefault(channel.topic, []).append((message.log_time, decoded))
        summary = reader.get_summary()
        return messages, reader.get_header(), summary


def test_the_recording_is_a_ros2_mcap_of_every_topic(recorded):
    _, path = recorded
    messages, header, summary = _decoded(path)
    assert header.profile == "ros2"
    assert set(messages) == GEOMETRIC_TOPICS
    for channel in summary.channels.values():
        schema = summary.schemas[channel.schema_id]
        assert (schema.encoding, channel.message_encoding) == ("ros2msg", "cdr")
        assert schema.name == TOPICS[channel.topic].type
        assert channel.metadata["topic_type_hash"] == type_hash(schema.name)
        assert "reliability" in channel.metadata["offered_qos_profiles"]
    assert len(messages["/camera/features"]) == len(messages["/scan"]) == 50  # 25 fps, 2 s
    metadata = read_recording(path).metadata
    assert metadata["made_by"] == "mmvs run" and "experiment2" in metadata["scenario"]
    assert {m.name for m in make_reader(open(path, "rb")).iter_metadata()} == {
        METADATA,
        EXACT_TIMES,
    }


def _at(messages, t_s):
    """The newest message logged at or before t_s (None before the first)."""
    times = np.array([t for t, _ in messages])
    i = int(np.searchsorted(times, round(t_s * 1e9), side="right")) - 1
    return messages[i][1] if i >= 0 else None


def test_the_recorded_messages_are_the_logged_signals(recorded):
    """(On the reduced plant: the multibody plant steps by an unrestricted update, so a
    message of t carries its state after its step at t, which the loop's blocks read,
    and signals.npz the state before it.)"""
    signals, path = recorded
    messages, _, _ = _decoded(path)
    checked = 0
    # The last sample is at the run's end: no step starts there, whose messages the
    # recording holds (the blocks would read them at the next).
    for k, t in enumerate(signals["t"][:-1]):
        odom, joints = _at(messages["/odom"], t), _at(messages["/joint_states"], t)
        pose = odom.pose.pose
        q = [
            pose.position.x,
            pose.position.y,
            2 * np.arctan2(pose.orientation.z, pose.orientation.w),
        ]
        np.testing.assert_allclose(q, signals["q"][k, :3], rtol=0, atol=1e-15)
        np.testing.assert_array_equal(joints.position, signals["q"][k, 3:])
        v = [odom.twist.twist.linear.x, odom.twist.twist.angular.z, *joints.velocity]
        np.testing.assert_array_equal(v, signals["v"][k])
        features = _at(messages["/camera/features"], t)
        if features is None:  # before the first frame: nothing seen
            assert np.all(np.isnan(signals["features"][k])) and k == 0
        else:
            np.testing.assert_array_equal(features.features_px, signals["features"][k])
            np.testing.assert_array_equal(features.valid, signals["valid"][k])
        twist, arm = (
            _at(messages["/cmd_vel"], t).twist,
            _at(messages["/arm_controller/commands"], t),
        )
        np.testing.assert_array_equal(
            [twist.linear.x, twist.angular.z, *arm.data], signals["v_ref"][k]
        )
        checked += 1
        if k == 0:  # the range sensor's first reading is at 2 plant steps
            continue
        nearest = _at(messages["/scan/nearest"], t).point
        d = signals["laser_distance"][k]
        assert abs(np.hypot(nearest.x, nearest.y) - d) <= 4e-16 * d  # a few ulp
        assert _at(messages["/scan"], t).ranges[0] == np.float32(d)
    assert checked == len(signals["t"]) - 1 > 40 and np.max(np.abs(signals["v_ref"])) > 0.01


def test_the_replay_gives_the_recorded_commands_back(recorded, tmp_path, capsys):
    _, path = recorded
    out = tmp_path / "replayed.mcap"
    assert main(["replay", str(path), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    difference = float(text.split("max |replayed − recorded| ")[1].split()[0])
    assert difference <= 1e-12, text
    written = read_recording(out).messages
    assert len(written["/replay/cmd_vel"]) == len(written["/cmd_vel"]) > 150
    result = replay(read_recording(path), RunSpec("experiment2", plant="reduced").load())
    assert np.max(np.abs(result.replayed - result.recorded)) <= 1e-12
    assert np.max(np.abs(result.recorded)) > 0.01


def test_another_controller_replays_other_commands(recorded, capsys):
    _, path = recorded
    assert main(["replay", str(path), "--controller", "ibvs"]) == 0
    text = capsys.readouterr().out
    assert "controller=ibvs+adaptive" in text
    assert float(text.split("max |replayed − recorded| ")[1].split()[0]) > 1e-3


@pytest.mark.render
def test_a_rendered_run_replays_from_its_images(tmp_path):
    path = tmp_path / "rendered.mcap"
    scenario = RunSpec("experiment2", camera="rendered", duration_s=0.4).load()
    with McapRecorder(path, metadata=recording_metadata(scenario, "run")) as recorder:
        run_scenario(
            scenario, None, figures=False, replay=False, extend=recording_extension(recorder)
        )
    recording = read_recording(path)
    assert (
        len(recording.messages["/camera/image_raw"])
        == len(recording.messages["/camera/camera_info"])
        == 10  # at 0 … 0.36 s
    )
    from_images = replay(recording, scenario)
    assert from_images.camera_input == "images"
    assert np.max(np.abs(from_images.recorded)) > 0.01
    assert np.max(np.abs(from_images.replayed - from_images.recorded)) <= 1e-12
    from_features = replay(recording, scenario, "features")
    assert np.max(np.abs(from_features.replayed - from_features.recorded)) <= 1e-12


def test_bad_recordings_are_refused_in_one_line(recorded, tmp_path, capsys):
    _, path = recorded
    bare = tmp_path / "bare.mcap"
    partial = read_recording(path)
    with McapRecorder(bare, metadata={"scenario": partial.metadata["scenario"]}) as recorder:
        for t_ns, data in partial.messages["/odom"]:
            recorder.write("/odom", TOPICS["/odom"].type, t_ns, data)
    for argv, words in (
        (["replay", str(tmp_path / "none.mcap")], "none.mcap: no such file"),
        (["replay", str(bare)], "no topic /joint_states"),
        (["replay", str(path), "--remap", "/nope=/x"], "no topic /nope"),
        (["run", "experiment2", "--duration", "0.1", "--record", str(tmp_path)], "is a folder"),
        (
            ["run", "experiment2", "--duration", "0.1", "--record", str(bare / "x" / "r.mcap")],
            "bare.mcap is a file, not a folder",
        ),
    ):
        assert main(argv) == 2
        error = capsys.readouterr().err.strip()
        assert error.startswith("mmvs: error: ") and words in error, error
        assert "\n" not in error
    (tmp_path / "text.mcap").write_text("not an mcap")
    assert main(["replay", str(tmp_path / "text.mcap")]) == 2
    assert "cannot read it as MCAP" in capsys.readouterr().err
    with McapRecorder(tmp_path / "anonymous.mcap") as recorder:
        recorder("/odom", 0.0, partial.messages["/odom"][0][1])
    assert main(["replay", str(tmp_path / "anonymous.mcap")]) == 2
    assert "--scenario NAME" in capsys.readouterr().err


def test_mmvs_run_record_option_records_the_run(tmp_path, capsys):
    from mmvs_drake.bridge.command import run_recording
    from mmvs_drake.experiments.cli import make_parser

    path = tmp_path / "short.mcap"
    args = make_parser().parse_args(["run", "experiment2", "--record", str(path)])
    scenario = RunSpec("experiment2", plant="reduced", duration_s=0.1).load()
    with run_recording(args, scenario) as extend:  # what cmd_run does
        run_scenario(scenario, None, figures=False, replay=False, extend=extend)
    assert f"recorded {path} (" in capsys.readouterr().out
    assert len(read_recording(path).messages["/camera/features"]) == 3  # after 0, 0.04, 0.08
    assert not list(tmp_path.glob(".*partial"))
    with pytest.raises(RuntimeError), run_recording(args, scenario):
        raise RuntimeError("a failed run")
    assert not list(tmp_path.glob(".*partial"))  # a failed run leaves no file but the last


def test_the_replay_is_exact_whatever_the_run_was_advanced_by(tmp_path):
    # AdvanceTo(0.3 + 0.3 + 0.3) stops a rounding before the events at 0.9 s: the step
    # boundary there must not change what the recording says the loop read at 0.9 s.
    from pydrake.systems.analysis import Simulator

    from mmvs_drake.experiments.diagram import build_diagram

    scenario = RunSpec("experiment2", duration_s=1.2).load()
    path = tmp_path / "sliced.mcap"
    with McapRecorder(path) as recorder:
        experiment = build_diagram(scenario, extend=recording_extension(recorder))
        simulator = Simulator(experiment.diagram)
        experiment.set_initial_conditions(simulator.get_mutable_context())
        simulator.Initialize()
        t = 0.0
        while t < 1.2 - 1e-9:
            t += 0.3  # 0.3, 0.6, 0.8999999999999999, 1.2
            simulator.AdvanceTo(t)
    result = replay(read_recording(path), scenario)
    assert np.max(np.abs(result.replayed - result.recorded)) <= 1e-12


def test_a_recording_s_missing_folder_is_created_as_out_s_is(tmp_path):
    from mmvs_drake.bridge.record import check_record_path

    path = tmp_path / "results" / "runs" / "e2.mcap"
    assert check_record_path(path) == path
    assert path.parent.is_dir() and not path.exists()
