"""The bridge's functional core and its Drake adapters: the watchdogs' latch and gate, the
timelines a controller reads, the station's publisher and receiver, the delays."""

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder, EventStatus
from pydrake.systems.primitives import LogVectorOutput

from mmvs_drake.bridge import codec, latency
from mmvs_drake.bridge.station_node import clock_due
from mmvs_drake.bridge.systems import CommandStream, CommandSubscriber
from mmvs_drake.bridge.timeline import SensorTimelines, Timeline
from mmvs_drake.bridge.transport import Message
from mmvs_drake.bridge.watchdog import (
    CommandGate,
    latch,
    latched_state,
    latched_v_ref,
    ramp_toward,
)
from mmvs_drake.bridge.wiring import make_remote_station
from mmvs_drake.experiments.run import RunSpec
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.station import station_info

ACCELERATION = robot_limits(PIONEER).acceleration  # [4, 4, 4, 4, 4]


def test_the_latch_zeroes_each_part_whose_command_is_too_old():
    state = latched_state(5)
    v, stale = latched_v_ref(state, 2, 0.0, 0.12)
    assert stale and np.all(v == 0)  # nothing received yet
    state = latch(state, 2, 1.0, base=np.array([0.3, -0.2]))
    state = latch(state, 2, 1.05, arm=np.array([0.1, 0.2, 0.3]))
    v, stale = latched_v_ref(state, 2, 1.12, 0.12)
    np.testing.assert_array_equal(v, [0.3, -0.2, 0.1, 0.2, 0.3])
    assert not stale
    v, stale = latched_v_ref(state, 2, 1.13, 0.12)  # the base's is 0.13 s old
    np.testing.assert_array_equal(v, [0, 0, 0.1, 0.2, 0.3])
    assert stale


def test_a_ramp_moves_by_at_most_its_acceleration_and_lands_exactly():
    current, target = np.array([0.0, 1.0]), np.array([0.3, 0.99])
    step = ramp_toward(current, target, np.array([5.0, 10.0]), 0.02)
    np.testing.assert_array_equal(step, [0.1, 0.99])  # 5 m/s² · 0.02 s; within reach: exact


def test_the_gate_starts_from_the_measured_v_ramps_then_passes_through():
    gate = CommandGate(ACCELERATION, stale_s=0.12, transfer_s=0.05)
    fresh = np.array([0.0, 0.0])
    measured = np.array([0.2, 0.0, 0.0, 0.0, 0.0])
    target = np.array([0.5, 0.0, 0.0, 0.0, 0.0])
    first = gate.step(10.0, target, measured, fresh)
    np.testing.assert_array_equal(first, measured)  # no jump at the start
    commands = [first] + [gate.step(10.0 + 0.01 * k, target, measured, fresh) for k in range(1, 9)]
    increments = np.diff(np.array(commands)[:, 0])
    assert np.all(increments <= ACCELERATION[0] * 0.01 + 1e-12)
    assert commands[-1][0] == 0.5 and gate.passing and gate.resumes == 1
    jump = np.array([0.9, 0.0, 0.0, 0.0, 0.0])
    np.testing.assert_array_equal(gate.step(10.09, jump, measured, fresh), jump)  # passes


def test_the_gate_ramps_to_zero_while_the_sensors_are_stale_and_back_after():
    gate = CommandGate(ACCELERATION, stale_s=0.12, transfer_s=0.1)
    v = np.array([0.4, 1.0, 0.0, 0.0, 0.0])
    gate.step(0.0, v, v, np.zeros(2))
    stale = np.array([0.2, 0.0])  # the newest frame is 0.2 s old
    out = [gate.step(0.01 * k, v, v, stale) for k in range(1, 30)]  # ω: 1 rad/s in 0.25 s
    assert gate.stops == 1 and not gate.passing
    np.testing.assert_allclose(out[0], [0.36, 0.96, 0, 0, 0])  # 4 m/s², rad/s² · 0.01 s
    assert np.all(out[-1] == 0.0)
    back = [gate.step(0.3 + 0.01 * k, v, v, np.zeros(2)) for k in range(1, 40)]
    assert np.max(np.abs(np.diff(np.array(back), axis=0)) / 0.01 - ACCELERATION) <= 1e-9
    assert np.array_equal(back[-1], v) and gate.resumes == 1  # (none before the stop)


def test_the_gate_ramps_a_jump_that_comes_after_its_start_within_the_transfer():
    gate = CommandGate(ACCELERATION, stale_s=0.12, transfer_s=1.0)
    rest, fresh = np.zeros(5), np.zeros(2)
    for k in range(5):  # the controller holds zero until its first frame
        gate.step(0.01 * k, rest, rest, fresh)
    jump = np.array([0.5, 0.0, 0.0, 0.0, 0.0])
    assert gate.step(0.05, jump, rest, fresh)[0] == pytest.approx(0.04)  # 4 m/s² · 10 ms
    assert not gate.passing


def test_a_timeline_gives_the_newest_value_available_at_a_time():
    line = Timeline("none")
    line.append(10, "a")
    line.append(20, "b")
    assert [line.at(t) for t in (9, 10, 19, 20, 99)] == ["none", "a", "a", "b", "b"]
    with pytest.raises(ValueError, match="after 20"):
        line.append(15, "c")
    line.forget_before(25)
    assert line.at(30) == "b" and len(line) == 1
    # Two values of one nanosecond (steps at 8.008 and 8.008000000000001): each reader
    # gets the one of its own step.
    line.append(8_008_000_000, "before the plant's step", 8.008)
    line.append(8_008_000_000, "after it", 8.008000000000001)
    assert line.at(8_008_000_000, 8.008) == "before the plant's step"
    assert line.at(8_008_000_000, 8.008000000000001) == "after it"
    assert line.at(8_008_000_000) == line.at(8_008_000_001, 8.008000001) == "after it"


@pytest.fixture(scope="module")
def info():
    return station_info(RunSpec("experiment2", plant="reduced").load())


def test_the_remote_station_offers_the_messages_at_their_times(info):
    timelines = SensorTimelines(info)
    q0 = PIONEER.home_q() + 0.1
    for k, t in enumerate((0.0, 0.002)):
        data_odom = codec.encode_odometry(t, q0 + k, np.full(5, k), PIONEER)
        timelines.add("/odom", data_odom, codec.stamp_ns(t))
        timelines.add(
            "/joint_states",
            codec.encode_joint_states(t, q0 + k, np.full(5, k), PIONEER),
            codec.stamp_ns(t),
        )
    features = codec.encode_features(0.0, 0, [1.0, 2.0, 3.0, 4.0], [1.0, 1.0])
    timelines.add("/camera/features", features, codec.stamp_ns(0.002))
    sent = []
    stream = CommandStream(PIONEER, lambda *m: sent.append(m), 0.04, gate=None)
    remote = make_remote_station(timelines, stream, rendered=False)
    context = remote.CreateDefaultContext()
    remote.GetInputPort("v_ref").FixValue(context, np.full(5, 0.1))
    for t, k, seen in ((0.0, 0, False), (0.001, 0, False), (0.002, 1, True)):
        context.SetTime(t)
        q = remote.GetOutputPort("q").Eval(context)
        np.testing.assert_allclose(q, q0 + k, atol=1e-15)
        features_out = remote.GetOutputPort("features_px").Eval(context)
        assert np.all(np.isfinite(features_out)) == seen
        frame = remote.GetOutputPort("frame_index").Eval(context)[0]
        assert frame == (0 if seen else -1)
    remote.ForcedPublish(context)
    assert [m[0] for m in sent] == ["/cmd_vel", "/arm_controller/commands"]
    assert codec.decode_arm_command(sent[1][2], PIONEER).tolist() == [0.1, 0.1, 0.1]


class _Inbox:
    """Messages handed out at the first drain at or after their time."""

    def __init__(self, messages):
        self.messages, self.clock = sorted(messages, key=lambda m: m[0]), [0.0]

    def drain(self, timeout_s=None):
        due = [m for t, m in self.messages if t <= self.clock[0] + 1e-12]
        self.messages = [(t, m) for t, m in self.messages if t > self.clock[0] + 1e-12]
        return due


def test_the_station_follows_commands_and_its_watchdog_zeroes_them(info):
    twist, arm = codec.encode_commands(0.0, np.array([0.2, 0.1, 0.3, 0.3, 0.3]), PIONEER)
    base_at, arm_at = (
        Message("/cmd_vel", twist, 0.0),
        Message("/arm_controller/commands", arm, 0.0),
    )
    inbox = _Inbox([(0.010, base_at), (0.010, arm_at), (0.030, arm_at)])
    builder = DiagramBuilder()
    receiver = builder.AddSystem(CommandSubscriber(PIONEER, inbox, 0.002, 0.0, timeout_s=0.12))
    log = LogVectorOutput(receiver.GetOutputPort("v_ref"), builder, 0.002)
    diagram = builder.Build()
    simulator = Simulator(diagram)

    def follow_time(context):
        inbox.clock[0] = context.get_time()  # due at the update at this time
        return EventStatus.Succeeded()

    simulator.set_monitor(follow_time)
    simulator.AdvanceTo(0.3)
    data = log.FindLog(simulator.get_context())
    t, v = data.sample_times(), data.data().T
    moving = np.nonzero(v[:, 0] != 0)[0]
    # Latched at 0.010; a log at t shows the update at t − 0.002.
    assert np.isclose(t[moving[0]], 0.012)
    assert np.isclose(t[moving[-1]], 0.132)  # the update at 0.010 + 0.12: still fresh
    arm_on = np.nonzero(v[:, 2] != 0)[0]
    assert np.isclose(t[arm_on[-1]], 0.152)  # the arm's command came again at 0.030
    assert np.all(v[t > 0.153] == 0)


def test_the_clock_is_due_after_a_publication_and_at_the_loop_stages(info):
    T, h = info.timing.frame_period_s, info.timing.stage_s
    assert [clock_due(t, False, info) for t in (0.0, h, 5 * h, 6 * h, T - h)] == [
        True, True, True, False, False,
    ]  # fmt: skip
    assert clock_due(6 * h, True, info)


def test_the_delays_of_commands_and_frames():
    clock_ns = np.array([0, 10_000_000, 20_000_000])
    clock_wall = np.array([100.0, 100.01, 100.02])  # real time
    stamps = np.array([10_000_000, 20_000_000])
    arrivals = np.array([100.013, 100.021])
    np.testing.assert_allclose(
        latency.command_ages_s(stamps, arrivals, clock_ns, clock_wall), [0.003, 0.001]
    )
    frames_ns, frames_wall = np.array([0, 40_000_000]), np.array([100.002, 100.042])
    delays = latency.camera_to_command_s(frames_ns, frames_wall, stamps, arrivals, 8_000_000)
    np.testing.assert_allclose(delays, [0.011])  # the second frame has no answer yet
    assert latency.summary_ms(np.array([0.001, 0.003]))["median_ms"] == pytest.approx(2.0)
    assert latency.stop_time_s(np.arange(5.0), np.array([1, 1, 0.5, 0.001, 0]), 1.0, 0.01) == 3.0
