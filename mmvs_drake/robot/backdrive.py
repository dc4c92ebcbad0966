"""The back-drive probes: can one channel's acceleration push another, held at its velocity
limit, past its no-load speed?

A joint's servo holds its rate relative to the link it sits on. When the platform turns or
accelerates, or another joint reverses, the inertia of what the servo carries loads it, and
the channel gives way until the servo's effort balances the load; at the velocity limit the
drive's envelope leaves only the headroom up to the no-load speed for that
(docs/robots.md#acceleration-limits). On the multibody plant, each channel of v is held
at + and − its velocity limit from the start (its servo's integrator preset to hold it):
alone (the baseline: gravity and the servo), while each other channel reverses at its
acceleration limit (0 → +A → −A → 0, A half its velocity limit, an arm joint's A at most
what it reaches in :data:`SWING_RAMP_S`), and while all the others reverse at once, in
phase. The held channel's peak speed is measured. The rule of ``mmvs check``
(:func:`mmvs_drake.robot.check.check_robot`): the baseline and every one-channel probe
within the no-load speed; the all-at-once probe is reported, a warning past it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from pydrake.geometry import SceneGraph
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder
from pydrake.systems.primitives import LogVectorOutput, TrajectorySource
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.drive import channel_names
from mmvs_drake.robot.limits import RobotLimits, robot_limits
from mmvs_drake.robot.models import add_floor
from mmvs_drake.robot.plants import add_robot, robot_plant_params

#: Time (s) the held channel keeps its limit (from the start, the servos' integrators
#: holding it there) before the swings, and after them.
SETTLE_S = 0.2
TAIL_S = 0.2
#: A swung channel's amplitude: this fraction of its velocity limit; an arm joint's at most
#: what its acceleration limit reaches in SWING_RAMP_S (s), so that a fast joint's swing
#: stays short (its servo follows a ramp within a few hundredths of a second; the
#: platform's, slower, gets the whole fraction).
SWING_FRACTION = 0.5
SWING_RAMP_S = 0.15
#: Sample step (s) of the probes' references; log period (s) of v.
SAMPLE_S = 0.01
LOG_S = 1e-3
#: A held arm joint's travel keeps this fraction of its range free at either end, beyond
#: the distance |v|/k at which the plant's position-limit clamp (gain k) would slow it.
RANGE_MARGIN = 0.02


@dataclass(frozen=True)
class Probe:
    """Channel ``held`` (an index of v) at ``sign`` × its velocity limit from the start, at
    ``q0``, while the channels ``swung`` reverse at their acceleration limits (none: the
    baseline); ``v_ref[:, 0]`` is also the initial velocity."""

    held: int
    sign: float
    swung: tuple[int, ...]
    q0: np.ndarray
    times: np.ndarray
    v_ref: np.ndarray  # (num_v, N), m/s and rad/s


@dataclass(frozen=True)
class ProbeResult:
    """A probe's held channel's peak ``|v|`` over its velocity limit, that of its baseline
    (the same hold without swings) and its no-load ratio (the most the drive allows)."""

    probe: Probe
    peak_ratio: float
    baseline_ratio: float
    no_load_ratio: float

    @property
    def passed(self) -> bool:
        return self.peak_ratio <= self.no_load_ratio + 1e-9


def swing(times: np.ndarray, start_s: float, amplitude: float, rate: float) -> np.ndarray:
    """A triangle from ``start_s``: 0 → +amplitude → −amplitude → 0 at slope ``rate``,
    so the rate reverses twice (+rate to −rate, then −rate to +rate); 0 outside."""
    period = 4.0 * amplitude / rate
    phase = np.clip((times - start_s) / period, 0.0, 1.0)
    shape = np.where(phase < 0.25, 4 * phase, np.where(phase < 0.75, 2 - 4 * phase, 4 * phase - 4))
    return amplitude * shape


def _start_pose(
    robot: Robot, lim: RobotLimits, held: int, sign: float, travel: float, clamp_gain: float
) -> np.ndarray | None:
    """The home pose with a held arm joint moved so that its ``travel`` (m or rad, in the
    direction ``sign``) is centred on home, clear of the position-limit clamp; None when
    its range is too short."""
    q0 = robot.home_q().copy()
    k = held - robot.num_platform_v
    if k < 0:
        return q0
    lower, upper = lim.joint_lower_rad[k], lim.joint_upper_rad[k]
    span = upper - lower
    pad = lim.velocity[held] / clamp_gain + (RANGE_MARGIN * span if np.isfinite(span) else 0.0)
    low, high = lower + pad, upper - pad
    if travel > high - low:
        return None
    first = q0[3 + k] - sign * travel / 2
    q0[3 + k] = (
        np.clip(first, low + travel, high) if sign < 0 else np.clip(first, low, high - travel)
    )
    return q0


def probes(robot: Robot) -> tuple[list[Probe], list[tuple[int, float, tuple[int, ...]]]]:
    """Every channel held at each sign of its limit: alone (the baseline, as long as the
    longest of its probes), under each other channel's swing, and under all the others'
    at once. Returns the probes (each held channel's baseline first) and the
    ``(held, sign, swung)`` of those an arm joint's range cannot hold for their length."""
    lim = robot_limits(robot)
    clamp_gain = float(robot_plant_params(robot, "multibody").servo.joint_limit_gain)
    velocity, accel = np.asarray(lim.velocity), np.asarray(lim.acceleration)
    amplitude = SWING_FRACTION * velocity
    p = robot.num_platform_v
    amplitude[p:] = np.minimum(amplitude[p:], SWING_RAMP_S * accel[p:])
    made, skipped = [], []
    for held in range(robot.num_v):
        others = tuple(c for c in range(robot.num_v) if c != held)
        start = SETTLE_S
        groups = [(c,) for c in others] + [others]
        lengths = [start + max(4 * amplitude[c] / accel[c] for c in g) + TAIL_S for g in groups]
        for sign in (1.0, -1.0):
            for swung, length in [((), max(lengths)), *zip(groups, lengths, strict=True)]:
                times = np.arange(0.0, length + 0.5 * SAMPLE_S, SAMPLE_S)
                v_ref = np.zeros((robot.num_v, times.size))
                v_ref[held] = sign * velocity[held]
                travel = float(np.trapezoid(np.abs(v_ref[held]), times))
                q0 = _start_pose(robot, lim, held, sign, travel, clamp_gain)
                if q0 is None:
                    skipped.append((held, sign, swung))
                    continue
                for c in swung:
                    v_ref[c] = swing(times, start, amplitude[c], accel[c])
                made.append(Probe(held, sign, swung, q0, times, v_ref))
    return made, skipped


class _Rig:
    """One multibody diagram of the robot whose velocity reference is replaced per probe."""

    def __init__(self, robot: Robot):
        self.robot = robot
        builder = DiagramBuilder()
        scene_graph = builder.AddSystem(SceneGraph())
        params = robot_plant_params(robot, "multibody")
        self.ports = add_robot(builder, scene_graph, robot, params, add_scene=add_floor)
        rest = PiecewisePolynomial.FirstOrderHold([0.0, 1.0], np.zeros((robot.num_v, 2)))
        self.source = builder.AddSystem(TrajectorySource(rest))
        builder.Connect(self.source.get_output_port(), self.ports.v_ref)
        self.log = LogVectorOutput(self.ports.v, builder, LOG_S)
        self.diagram = builder.Build()
        self.default = self.diagram.CreateDefaultContext()
        self.simulator = Simulator(self.diagram)

    def peak(self, probe: Probe) -> float:
        """The held channel's peak |v| (m/s or rad/s) over the probe."""
        self.source.UpdateTrajectory(PiecewisePolynomial.FirstOrderHold(probe.times, probe.v_ref))
        context = self.simulator.get_mutable_context()
        context.SetTimeStateAndParametersFrom(self.default)
        self.ports.set_initial_state(context, probe.q0, probe.v_ref[:, 0])
        self.log.FindMutableLog(context).Clear()
        self.simulator.Initialize()
        self.simulator.AdvanceTo(float(probe.times[-1]))
        return float(np.max(np.abs(self.log.FindLog(context).data()[probe.held])))


def run_probes(
    robot: Robot, select: Callable[[Probe], bool] | None = None
) -> tuple[list[ProbeResult], list[tuple[int, float, tuple[int, ...]]]]:
    """Simulates :func:`probes` (those ``select`` keeps, and their baselines; default all)
    on ``robot``'s multibody plant (its own parameters); returns the results (baselines
    included) and the skipped ``(held, sign, swung)``."""
    lim = robot_limits(robot)
    made, skipped = probes(robot)
    if select is not None:
        kept = {(p.held, p.sign) for p in made if p.swung and select(p)}
        made = [p for p in made if (p.held, p.sign) in kept and (not p.swung or select(p))]
    rig = _Rig(robot)
    results, baseline = [], {}
    for probe in made:
        limit = float(lim.velocity[probe.held])
        peak = rig.peak(probe) / limit
        key = (probe.held, probe.sign)
        if not probe.swung:
            baseline[key] = peak
        no_load = float(lim.no_load_speed[probe.held]) / limit
        # A hold too long for its joint's range has no baseline: its shorter probes use
        # the probe's own peak (no push is attributed).
        results.append(ProbeResult(probe, peak, baseline.get(key, peak), no_load))
    return results, skipped


def passing_rate(result: ProbeResult, rate: float) -> float:
    """The reversing channel's acceleration limit at which ``result``'s push (its peak over
    its baseline) would end at the no-load speed, if the push grows in proportion to it."""
    push = result.peak_ratio - result.baseline_ratio
    room = result.no_load_ratio - result.baseline_ratio
    return rate * room / push if push > 0 else float("inf")


def describe(robot: Robot, result: ProbeResult) -> str:
    """One line: which channel, held where, under which swing, peaked at what."""
    names = robot.velocity_names
    lim = robot_limits(robot)
    units = [name[name.index("(") + 1 : -1] for name in channel_names(robot)]
    probe = result.probe
    side = "+" if probe.sign > 0 else "−"
    held = f"{names[probe.held]} held at {side}{lim.velocity[probe.held]:g} {units[probe.held]}"
    if not probe.swung:
        under = "alone"
    elif len(probe.swung) == 1:
        c = probe.swung[0]
        under = f"while {names[c]} reverses at {lim.acceleration[c]:g} {units[c]}²"
    else:
        under = "while all the other channels reverse at their limits"
    return (
        f"{held} {under}: {result.peak_ratio:.3f} × its limit "
        f"(alone {result.baseline_ratio:.3f} ×, no-load {result.no_load_ratio:.3g} ×)"
    )
