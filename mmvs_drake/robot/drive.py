"""A test drive: the robot follows a path with turns and arm motion through its own servos.

The velocity reference ``v_ref`` (num_v, m/s and rad/s) of :func:`drive_profile`
(straight runs, left and right turns, a turn on the spot, the arm swinging all the
while) drives the robot of :func:`mmvs_drake.robot.plants.add_robot` in
:func:`run_drive`; :func:`summarize` reports the tracking error of each servo channel,
the largest side slip of the platform, the distance driven and the wall time.
``mmvs bench plants`` times it (docs/performance.md).
"""

from __future__ import annotations

import time

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.models import add_floor
from mmvs_drake.robot.multibody_plant import lateral_velocities
from mmvs_drake.robot.plants import add_robot, robot_plant_params

#: Platform segments of one 10 s cycle: (duration s, u m/s, ω rad/s); the
#: reference ramps linearly over RAMP_S into each segment.
_PLATFORM_CYCLE = (
    (1.0, 0.0, 0.0),  # standing
    (1.5, 0.4, 0.0),  # straight
    (2.0, 0.4, 0.8),  # left turn, radius 0.5 m
    (1.5, 0.5, 0.0),  # straight, faster
    (2.0, 0.3, -1.0),  # right turn, radius 0.3 m
    (1.0, 0.0, 1.0),  # turn on the spot
    (1.0, 0.0, 0.0),  # standing
)
RAMP_S = 0.25
#: Arm motion θ_i(t) = θ_i(0) + A_i (1 − cos Ω_i t): amplitudes (rad) and rates (rad/s),
#: our choice; joint i of an arm of n joints takes entry i mod 3, its amplitude bounded
#: by :data:`ARM_RANGE_FRACTION` of its room from the home pose to its upper limit.
_ARM_AMPLITUDE_RAD = np.array([0.4, 0.25, 0.3])
_ARM_RATE_RAD_S = np.array([0.6, 0.9, 1.1])
#: Our choice: the swing 2 A_i uses at most 90 % of the room to the upper limit.
ARM_RANGE_FRACTION = 0.9


def arm_motion(robot: Robot) -> tuple[np.ndarray, np.ndarray]:
    """Amplitudes A (n, rad) and rates Ω (n, rad/s) of the arm's swing from the home pose."""
    n = robot.num_arm_joints
    amplitude = np.resize(_ARM_AMPLITUDE_RAD, n)
    room = robot_limits(robot).joint_upper_rad - np.asarray(robot.description.home_arm_angles)
    amplitude = np.minimum(amplitude, 0.5 * ARM_RANGE_FRACTION * room)
    return amplitude, np.resize(_ARM_RATE_RAD_S, n)


def drive_profile(robot: Robot, duration_s: float, sample_s: float = 0.05) -> PiecewisePolynomial:
    """The drive's velocity reference v_ref(t) (num_v), as a first-order-hold trajectory.

    The platform repeats the 10 s cycle of straight runs and turns
    (u ≤ 0.5 m/s, |ω| ≤ 1 rad/s; an omnidirectional platform's v_y = 0); the
    joints follow ``θ̇_i = A_i Ω_i sin(Ω_i t)``, i.e.
    ``θ_i = θ_i(0) + A_i (1 − cos Ω_i t)`` (:func:`arm_motion`), which keeps
    them within the joint limits from the robot's home pose.
    """
    p = robot.num_platform_v
    amplitude, rate = arm_motion(robot)
    times = np.arange(0.0, duration_s + 0.5 * sample_s, sample_s)
    cycle = sum(seg[0] for seg in _PLATFORM_CYCLE)
    starts = np.cumsum([0.0] + [seg[0] for seg in _PLATFORM_CYCLE[:-1]])
    values = np.zeros((robot.num_v, times.size))
    for k, t in enumerate(times):
        tc = t % cycle
        i = int(np.searchsorted(starts, tc, side="right") - 1)
        _, u, w = _PLATFORM_CYCLE[i]
        _, u_prev, w_prev = _PLATFORM_CYCLE[i - 1]
        blend = min((tc - starts[i]) / RAMP_S, 1.0)
        values[0, k] = u_prev + blend * (u - u_prev)
        values[p - 1, k] = w_prev + blend * (w - w_prev)
        values[p:, k] = amplitude * rate * np.sin(rate * t)
    return PiecewisePolynomial.FirstOrderHold(times, values)


class ReferenceRig:
    """``robot``'s plant ``plant`` (its own parameters, ``robot_plant_params``) on a floor,
    driven by a velocity reference that :meth:`run` replaces, the context reset from a
    default one each time; q, v (and a differential multibody platform's state) logged
    every ``log_period_s``. One build serves many runs (the back-drive probes)."""

    def __init__(self, robot: Robot, plant: str, log_period_s: float = 1e-3):
        self.robot = robot
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        params = robot_plant_params(robot, plant)
        self.ports = add_robot(builder, scene_graph, robot, params, add_scene=add_floor)
        rest = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.zeros((robot.num_v, 2)))
        self.source = builder.AddSystem(TrajectorySource(rest))
        builder.Connect(self.source.get_output_port(), self.ports.v_ref)
        self.logs = [
            LogVectorOutput(self.ports.q, builder, log_period_s),
            LogVectorOutput(self.ports.v, builder, log_period_s),
        ]
        if plant == "multibody" and not robot.holonomic:
            state_port = self.ports.plant.get_state_output_port(self.ports.instance)
            self.logs.append(LogVectorOutput(state_port, builder, log_period_s))
        self.diagram = builder.Build()
        self.default = self.diagram.CreateDefaultContext()
        self.simulator = Simulator(self.diagram)

    def run(
        self,
        trajectory: PiecewisePolynomial,
        duration_s: float,
        q0: np.ndarray | None = None,
        v0: np.ndarray | None = None,
    ) -> dict[str, object]:
        """Simulates ``duration_s`` driven by ``trajectory`` (num_v, m/s and rad/s) from
        ``q0`` (default: the home pose) at ``v0`` (default: rest; the servos' integrators
        preset to hold it).

        Returns a dict with ``t`` (N), ``q`` (N×num_q), ``v`` (N×num_v), ``lateral`` (N,
        m/s: a differential platform's side slip, from the multibody plant's state; zero
        for the reduced plant and an omnidirectional platform), ``wall_s`` and ``cpu_s``
        (the simulation's, build excluded).
        """
        robot = self.robot
        self.source.UpdateTrajectory(trajectory)
        context = self.simulator.get_mutable_context()
        context.SetTimeStateAndParametersFrom(self.default)
        self.ports.set_initial_state(
            context,
            robot.home_q() if q0 is None else q0,
            np.zeros(robot.num_v) if v0 is None else v0,
        )
        logs = [log.FindMutableLog(context) for log in self.logs]
        for log in logs:
            log.Clear()
        self.simulator.Initialize()
        wall0, cpu0 = time.perf_counter(), time.process_time()
        self.simulator.AdvanceTo(duration_s)
        wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
        t = np.array(logs[0].sample_times())
        lateral = np.zeros(t.size)
        if len(logs) == 3:
            x = logs[2].data().T
            lateral = lateral_velocities(x[:, : robot.num_q], x[:, robot.num_q :])
        return {
            "t": t,
            "q": np.array(logs[0].data().T),
            "v": np.array(logs[1].data().T),
            "lateral": lateral,
            "wall_s": wall,
            "cpu_s": cpu,
        }


def run_drive(
    robot: Robot,
    plant: str = "multibody",
    duration_s: float = 20.0,
    log_period_s: float = 1e-3,
) -> dict[str, object]:
    """Simulates the drive of :func:`drive_profile` on ``robot``'s plant ``plant`` (its own
    parameters) and returns what it measured: :meth:`ReferenceRig.run`'s dict with
    ``v_ref`` (N×num_v), ``duration_s``, ``log_period_s`` and ``channels`` (the names of v).
    """
    profile = drive_profile(robot, duration_s)
    result = ReferenceRig(robot, plant, log_period_s).run(profile, duration_s)
    result.update(
        v_ref=profile.vector_values(result["t"]).T,
        duration_s=duration_s,
        log_period_s=log_period_s,
        channels=channel_names(robot),
    )
    return result


def channel_units(robot: Robot) -> tuple[str, ...]:
    """The unit of each entry of v's position, ``("m", "rad", …)`` (a prismatic joint's
    m); its rate is that per second."""
    return (
        ("m",) * (robot.num_platform_v - 1)
        + ("rad",)
        + tuple(robot_limits(robot).joint_position_units)
    )


def channel_names(robot: Robot) -> tuple[str, ...]:
    """Names with units of the entries of v, e.g. ``("u (m/s)", "ω (rad/s)", …)``; a
    prismatic joint's rate in m/s."""
    return tuple(
        f"{name} ({unit}/s)"
        for name, unit in zip(robot.velocity_names, channel_units(robot), strict=True)
    )


def _run_time_line(result: dict[str, object]) -> str:
    """How long the drive took, with how often it was logged: a run logged every few
    milliseconds spends most of its time logging (each sample stops the integrator),
    so its simulated seconds per wall second are not the plant's realtime factor."""
    duration, wall = result["duration_s"], result["wall_s"]
    period = result.get("log_period_s")
    logged = f", q and v logged every {1e3 * period:g} ms" if period else ""
    return (
        f"run time: {duration:.1f} s simulated in {wall:.2f} s wall{logged} "
        f"({duration / wall:.1f} simulated s per wall s, the logging included)"
    )


def summarize(result: dict[str, object]) -> str:
    """The printed report of a drive: per-channel tracking errors, slip, speed."""
    v, v_ref, lateral = result["v"], result["v_ref"], result["lateral"]
    q, t = result["q"], result["t"]
    error = v_ref - v
    u_abs = np.abs(v[:, 0])
    lines = [f"{'channel':<14}{'RMS error':>12}{'max |error|':>14}{'max |ref|':>12}"]
    for i, name in enumerate(result["channels"]):
        lines.append(
            f"{name:<14}{np.sqrt(np.mean(error[:, i] ** 2)):>12.4f}"
            f"{np.max(np.abs(error[:, i])):>14.4f}{np.max(np.abs(v_ref[:, i])):>12.3f}"
        )
    excess = np.abs(lateral) / (0.01 * u_abs + 1e-3)
    k = int(np.argmax(np.abs(lateral)))
    distance = float(np.sum(np.hypot(np.diff(q[:, 0]), np.diff(q[:, 1]))))
    lines += [
        f"max lateral slip: {1e3 * np.max(np.abs(lateral)):.3f} mm/s "
        f"(at t = {t[k]:.3f} s, u = {v[k, 0]:.3f} m/s, ω = {v[k, 1]:.3f} rad/s); "
        f"max of |slip| / (1 % |u| + 1 mm/s): {np.max(excess):.3f}",
        f"distance driven: {distance:.2f} m; final q = {np.array2string(q[-1], precision=3)}",
        _run_time_line(result),
    ]
    return "\n".join(lines)
