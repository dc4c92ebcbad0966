"""The Drake adapters of the link, thin over :mod:`~mmvs_drake.bridge.codec`, as Drake's
``LcmPublisherSystem`` and ``LcmSubscriberSystem`` are over LCM.

=====================  =========  ===========================================================
system                 side       what it does
=====================  =========  ===========================================================
:class:`SensorPublisher`   station    periodic publish events: the sensors' messages at the
                                  times the loop's blocks read them
:class:`CommandSubscriber` station    a discrete update each plant step: latches the commands
                                  received, zeroes a part whose command timed out; ``v_ref``
:class:`SensorSubscriber`  controller outputs named as the station's sensor ports, each the
                                  newest message available at the context's time
:class:`CommandPublisher`  controller publishes ``v_ref`` (forced, and optionally per-step
                                  publish events) through a :class:`CommandStream`
=====================  =========  ===========================================================

A *sink* is a callable ``sink(topic, t_s, data)``: a topic of the map, the simulated time
of the publication (a recording's log time) and the CDR bytes.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np
from pydrake.common.value import AbstractValue
from pydrake.math import RigidTransform
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem
from pydrake.systems.sensors import ImageRgba8U

from mmvs_drake.bridge import codec
from mmvs_drake.bridge.timeline import SensorTimelines, now_ns
from mmvs_drake.bridge.transport import Inbox
from mmvs_drake.bridge.watchdog import CommandGate, latch, latched_state, latched_v_ref
from mmvs_drake.control.interface import StationInfo
from mmvs_drake.robot.description import Robot

Sink = Callable[[str, float, bytes], None]


class SensorPublisher(LeafSystem):
    """Publishes the station's sensors (inputs named as its output ports) to a sink.

    One per-step discrete update event publishes, at the start of each step, each topic
    whose sample is due: it reads what the loop's discrete updates read at that time
    (after the multibody plant's step, an unrestricted update), and it adds no step to
    the simulation (a continuous plant's integration is the same with or without it).
    The samples (T the frame period, h the stage, t_c the capture offset):

    - ``/odom``, ``/joint_states``: every ``state_period_s`` from t_c, or every step
      (None);
    - ``/camera/features``, ``/camera/pose``: after each capture t_c + kT (stamped with
      it), the first step that sees the new frame (in the loop, t_c + kT + h);
    - ``/scan``, ``/scan/nearest``: after each reading of the range sensor at
      t_c + kT + 2h;
    - ``/camera/image_raw``, ``/camera/camera_info`` (``rendered``): at each capture, the
      image the station's detector reads then.

    A publication at t carries what a discrete update at t reads, so a controller that
    reads the newest message at each of its updates reads what it would read from the
    station's ports. ``after_step(t_s, published)`` is called last in each step (the
    station's ``/clock``).
    """

    def __init__(
        self,
        info: StationInfo,
        sink: Sink,
        rendered: bool,
        state_period_s: float | None = None,
        after_step: Callable[[float, bool], None] | None = None,
    ):
        super().__init__()
        self._info, self._sink, self._rendered = info, sink, rendered
        self._after_step = after_step
        robot, camera, timing = info.robot, info.camera, info.timing
        vector = self.DeclareVectorInputPort
        self._q, self._v = vector("q", robot.num_q), vector("v", robot.num_v)
        self._features = vector("features_px", 2 * camera.num_markers)
        self._valid = vector("valid", camera.num_markers)
        self._frame_index = vector("frame_index", 1)
        self._d, self._alpha = vector("range_distance_m", 1), vector("range_incidence_rad", 1)
        self._X_WC = self.DeclareAbstractInputPort(
            "X_WC_frame", AbstractValue.Make(RigidTransform())
        )
        if rendered:
            self._image = self.DeclareAbstractInputPort(
                "color_image", AbstractValue.Make(ImageRgba8U(camera.width_px, camera.height_px))
            )
        t_c, h = timing.capture_offset_s, timing.stage_s
        self._period_ns = 0 if state_period_s is None else codec.stamp_ns(state_period_s)
        self._frame_ns = codec.stamp_ns(timing.frame_period_s)
        # The next sample time (ns) of each group, and whether it is published at it
        # (a sample before the update) or after it.
        self._due = {"state": codec.stamp_ns(t_c) % max(self._period_ns, 1),
                     "camera": codec.stamp_ns(t_c), "scan": codec.stamp_ns(t_c + 2 * h),
                     "image": codec.stamp_ns(t_c)}  # fmt: skip
        self._last: dict[str, tuple[int, int]] = {}  # group → (its last step's ns, sample)
        self.DeclarePerStepDiscreteUpdateEvent(self._publish)

    def _take(self, group: str, t_ns: int, after: bool, period_ns: int) -> int | None:
        """The sample time due at ``t_ns`` (and the next one scheduled), or None.

        A sample read at its time (``after`` False) is published again by a later step
        that starts in the same nanosecond (an ``AdvanceTo`` boundary a rounding before an
        event: the newer value, after the event's updates, supersedes the older)."""
        if not after and t_ns == self._last.get(group, (None,))[0]:
            return self._last[group][1]
        due = self._due[group]
        if t_ns < due or (after and t_ns == due):
            return None
        if period_ns <= 0:  # every step
            self._due[group] = t_ns + 1
        else:  # the first sample time after t_ns (at t_ns when published after it)
            skipped = (t_ns - due) // period_ns + (0 if after and (t_ns - due) % period_ns else 1)
            self._due[group] = due + max(skipped, 1) * period_ns
        self._last[group] = (t_ns, due)
        return due

    def _publish(self, context: Context, discrete_state) -> None:
        t = context.get_time()
        t_ns = codec.stamp_ns(t)
        published = False
        if self._take("state", t_ns, False, self._period_ns) is not None:
            self._publish_state(context, t)
            published = True
        if self._rendered and self._take("image", t_ns, False, self._frame_ns) is not None:
            self._publish_image(context, t)
            published = True
        captured = self._take("camera", t_ns, True, self._frame_ns)
        if captured is not None:
            self._publish_camera(context, t, captured * 1e-9)
            published = True
        measured = self._take("scan", t_ns, True, self._frame_ns)
        if measured is not None:
            self._publish_scan(context, t, measured * 1e-9)
            published = True
        if self._after_step is not None:
            self._after_step(t, published)

    def _publish_state(self, context: Context, t: float) -> None:
        robot = self._info.robot
        q, v = self._q.Eval(context), self._v.Eval(context)
        self._sink("/odom", t, codec.encode_odometry(t, q, v, robot))
        self._sink("/joint_states", t, codec.encode_joint_states(t, q, v, robot))

    def _publish_camera(self, context: Context, t: float, captured_s: float) -> None:
        timing = self._info.timing
        k = float(self._frame_index.Eval(context)[0])  # the frame shown (latency: older)
        stamp = timing.capture_offset_s + k * timing.frame_period_s if k >= 0 else captured_s
        features = codec.encode_features(
            stamp, k, self._features.Eval(context), self._valid.Eval(context)
        )
        self._sink("/camera/features", t, features)
        pose = codec.encode_camera_pose(captured_s, self._X_WC.Eval(context))
        self._sink("/camera/pose", t, pose)

    def _publish_scan(self, context: Context, t: float, measured_s: float) -> None:
        params = self._info.range_sensor
        d, alpha = self._d.Eval(context)[0], self._alpha.Eval(context)[0]
        scan = codec.encode_scan(measured_s, d, alpha, params.max_range_m, params.rate_hz)
        self._sink("/scan", t, scan)
        self._sink("/scan/nearest", t, codec.encode_nearest(measured_s, d, alpha))

    def _publish_image(self, context: Context, t: float) -> None:
        camera = self._info.camera
        image = self._image.Eval(context)
        self._sink("/camera/image_raw", t, codec.encode_image(t, image.data))
        info = codec.encode_camera_info(t, camera.width_px, camera.height_px, camera.focal_px)
        self._sink("/camera/camera_info", t, info)


class CommandSubscriber(LeafSystem):
    """The station's receiver of ``/cmd_vel`` and ``/arm_controller/commands``.

    A periodic discrete update (``period_s``, ``offset_s``: each plant step) drains the
    ``inbox``, latches the newest command of each part and sets ``v_ref`` to it, or to
    zero for a part whose last command is older than ``timeout_s``
    (:func:`~mmvs_drake.bridge.watchdog.latched_v_ref`). Outputs ``v_ref`` (num_v) and
    ``timed_out`` (1.0 while a part is zeroed); ``on_command(t_s, message)`` sees each
    message received (the station's statistics and recording).
    """

    def __init__(
        self,
        robot: Robot,
        inbox: Inbox,
        period_s: float,
        offset_s: float,
        timeout_s: float,
        on_command: Callable | None = None,
    ):
        super().__init__()
        self._robot, self._inbox, self._timeout_s = robot, inbox, float(timeout_s)
        self._on_command = on_command
        self._latch = self.DeclareDiscreteState(latched_state(robot.num_v))
        self._v_ref = self.DeclareDiscreteState(robot.num_v)
        self._timed_out = self.DeclareDiscreteState(np.ones(1))
        self.DeclarePeriodicDiscreteUpdateEvent(period_s, offset_s, self._update)
        self.DeclareStateOutputPort("v_ref", self._v_ref)
        self.DeclareStateOutputPort("timed_out", self._timed_out)

    def _update(self, context: Context, state) -> None:
        t, robot = context.get_time(), self._robot
        latched = context.get_discrete_state(self._latch).get_value().copy()
        for message in self._inbox.drain():
            if self._on_command is not None:
                self._on_command(t, message)
            if message.topic == "/cmd_vel":
                base = codec.decode_twist(message.data, robot)[1]
                latched = latch(latched, robot.num_platform_v, t, base=base)
            elif message.topic == "/arm_controller/commands":
                arm = codec.decode_arm_command(message.data, robot)
                latched = latch(latched, robot.num_platform_v, t, arm=arm)
        v_ref, timed_out = latched_v_ref(latched, robot.num_platform_v, t, self._timeout_s)
        state.set_value(self._latch, latched)
        state.set_value(self._v_ref, v_ref)
        state.set_value(self._timed_out, [1.0 if timed_out else 0.0])


class SensorSubscriber(LeafSystem):
    """The station's sensor ports from received messages (:class:`SensorTimelines`): each
    output is the newest message available at the context's time.

    Outputs: ``q``, ``v``, ``X_WC_frame``, ``range_distance_m``, ``range_incidence_rad``,
    ``features_px``, ``valid``, ``frame_index`` (a geometric camera's) or ``color_image``
    (``rendered``), and ``sensor_ages_s`` (2: the newest camera frame's and odometry's
    age, s). They depend on time only: the node adds messages ahead of the context's time,
    never at or before it.
    """

    def __init__(self, timelines: SensorTimelines, rendered: bool):
        super().__init__()
        self._timelines = timelines
        info = timelines.info
        robot, camera = info.robot, info.camera
        time_only = {self.time_ticket()}
        vector = self.DeclareVectorOutputPort
        vector("q", robot.num_q, self._calc_q, prerequisites_of_calc=time_only)
        vector("v", robot.num_v, self._calc_v, prerequisites_of_calc=time_only)
        self.DeclareAbstractOutputPort(
            "X_WC_frame", lambda: AbstractValue.Make(RigidTransform()), self._calc_X_WC, time_only
        )
        vector("range_distance_m", 1, self._calc_d, prerequisites_of_calc=time_only)
        vector("range_incidence_rad", 1, self._calc_alpha, prerequisites_of_calc=time_only)
        if rendered:
            size = (camera.width_px, camera.height_px)
            self.DeclareAbstractOutputPort(
                "color_image",
                lambda: AbstractValue.Make(ImageRgba8U(*size)),
                self._calc_image,
                time_only,
            )
        else:
            r = camera.num_markers
            vector("features_px", 2 * r, self._calc_features, prerequisites_of_calc=time_only)
            vector("valid", r, self._calc_valid, prerequisites_of_calc=time_only)
            vector("frame_index", 1, self._calc_frame_index, prerequisites_of_calc=time_only)
        vector("sensor_ages_s", 2, self._calc_ages, prerequisites_of_calc=time_only)

    def _at(self, context: Context, topic: str):
        t = context.get_time()
        return self._timelines.timelines[topic].at(now_ns(t), t)

    def _calc_q(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        output.SetFromVector(self._timelines.q_v(now_ns(t), t)[0])

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        output.SetFromVector(self._timelines.q_v(now_ns(t), t)[1])

    def _calc_X_WC(self, context: Context, output: AbstractValue) -> None:
        output.set_value(self._at(context, "/camera/pose")[1])

    def _calc_d(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        output.SetAtIndex(0, self._timelines.range(now_ns(t), t)[0])

    def _calc_alpha(self, context: Context, output: BasicVector) -> None:
        t = context.get_time()
        output.SetAtIndex(0, self._timelines.range(now_ns(t), t)[1])

    def _calc_image(self, context: Context, output: AbstractValue) -> None:
        image = output.get_mutable_value()
        image.mutable_data[:] = self._at(context, "/camera/image_raw")[1]

    def _calc_features(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._at(context, "/camera/features")[2])

    def _calc_valid(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._at(context, "/camera/features")[3])

    def _calc_frame_index(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._at(context, "/camera/features")[1]))

    def _calc_ages(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._timelines.ages_s(now_ns(context.get_time())))


class CommandStream:
    """What the controller's ``v_ref`` becomes on the link: a command whenever it changes,
    and at least every ``heartbeat_s``; through a :class:`CommandGate` if given.

    ``sink`` gets both command topics; ``sent`` counts the commands.
    """

    def __init__(self, robot: Robot, sink: Sink, heartbeat_s: float, gate: CommandGate | None):
        self.robot, self.sink, self.heartbeat_s, self.gate = robot, sink, heartbeat_s, gate
        self.last: np.ndarray | None = None
        self.last_t_s = -np.inf
        self.sent = 0

    def offer(self, t_s: float, v_ref: np.ndarray, v=None, ages_s=None) -> None:
        """The controller's ``v_ref`` at ``t_s`` (with the measured ``v`` and the sensors'
        ages when gated)."""
        command = np.asarray(v_ref, dtype=float)
        if self.gate is not None:
            command = self.gate.step(t_s, command, v, ages_s)
        changed = self.last is None or not np.array_equal(command, self.last)
        if changed or t_s - self.last_t_s >= self.heartbeat_s - 1e-9:
            self.send(t_s, command)

    def send(self, t_s: float, command: np.ndarray) -> None:
        """Publish ``command`` now, stamped ``t_s``."""
        twist, arm = codec.encode_commands(t_s, command, self.robot)
        self.sink("/cmd_vel", t_s, twist)
        self.sink("/arm_controller/commands", t_s, arm)
        self.last, self.last_t_s = np.array(command, dtype=float), t_s
        self.sent += 1


class CommandPublisher(LeafSystem):
    """Publishes its input ``v_ref`` through a :class:`CommandStream`: on a forced publish
    (the control node's, after each advance), and at the end of every step if
    ``per_step`` (a recording's: it adds no step). A gated stream also reads ``v`` and
    ``sensor_ages_s``."""

    def __init__(self, stream: CommandStream, per_step: bool = False):
        super().__init__()
        self._stream = stream
        num_v = stream.robot.num_v
        self._v_ref = self.DeclareVectorInputPort("v_ref", num_v)
        if stream.gate is not None:
            self._v = self.DeclareVectorInputPort("v", num_v)
            self._ages = self.DeclareVectorInputPort("sensor_ages_s", 2)
        self.DeclareForcedPublishEvent(self._publish)
        if per_step:
            self.DeclarePerStepPublishEvent(self._publish)

    def _publish(self, context: Context) -> EventStatus:
        t, v_ref = context.get_time(), self._v_ref.Eval(context)
        if self._stream.gate is None:
            self._stream.offer(t, v_ref)
        else:
            self._stream.offer(t, v_ref, self._v.Eval(context), self._ages.Eval(context))
        return EventStatus.Succeeded()
