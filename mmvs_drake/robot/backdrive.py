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
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.drive import ReferenceRig, channel_units
from mmvs_drake.robot.limits import RobotLimits, robot_limits
from mmvs_drake.robot.plants import robot_plant_params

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
    ``q0``, while the channels ``swung`` reverse at their acceleration limits from
    ``start_s`` (none: the baseline); ``v_ref[:, 0]`` is also the initial velocity."""

    held: int
    sign: float
    swung: tuple[int, ...]
    q0: np.ndarray
    times: np.ndarray
    v_ref: np.ndarray  # (num_v, N), m/s and rad/s
    start_s: float = 0.0


@dataclass(frozen=True)
class Skipped:
    """A hold not probed: the arm joint ``held`` would travel ``travel`` (m or rad) at its
    limit over its longest probe, and its range leaves ``room`` clear of the clamp."""

    held: int
    sign: float
    travel: float
    room: float


@dataclass(frozen=True)
class ProbeResult:
    """What a probe measured, over the held channel's velocity limit: its peak ``|v|``,
    its speed when the swings start (``held_ratio``: what the drive could hold), and the
    peak of its baseline (the same hold, from the same pose, without swings); with its
    no-load ratio (the most the drive allows)."""

    probe: Probe
    peak_ratio: float
    held_ratio: float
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
) -> tuple[np.ndarray | None, float]:
    """The home pose with a held arm joint moved so that its ``travel`` (m or rad, in the
    direction ``sign``) is centred on home, clear of the position-limit clamp (None when
    its range is too short), and the room that range leaves."""
    q0 = robot.home_q().copy()
    k = held - robot.num_platform_v
    if k < 0:
        return q0, float("inf")
    lower, upper = lim.joint_lower_rad[k], lim.joint_upper_rad[k]
    span = upper - lower
    pad = lim.velocity[held] / clamp_gain + (RANGE_MARGIN * span if np.isfinite(span) else 0.0)
    low, high = lower + pad, upper - pad
    if travel > high - low:
        return None, float(high - low)
    first = q0[3 + k] - sign * travel / 2
    q0[3 + k] = (
        np.clip(first, low + travel, high) if sign < 0 else np.clip(first, low, high - travel)
    )
    return q0, float(high - low)


def _amplitudes(robot: Robot, velocity: np.ndarray, accel: np.ndarray) -> np.ndarray:
    """Each channel's swing amplitude (m/s, rad/s): :data:`SWING_FRACTION` of its velocity
    limit, an arm joint's at most ``SWING_RAMP_S × accel``."""
    amplitude = SWING_FRACTION * np.asarray(velocity, dtype=float)
    p = robot.num_platform_v
    amplitude[p:] = np.minimum(amplitude[p:], SWING_RAMP_S * np.asarray(accel)[p:])
    return amplitude


def hold_probes(
    robot: Robot, held: int, sign: float, accel: np.ndarray | None = None
) -> list[Probe] | Skipped:
    """The probes of one hold, all from one pose: the baseline (as long as the longest),
    each other channel's swing, all of them at once; ``accel`` (num_v) replaces the
    robot's acceleration limits. :class:`Skipped` when the joint's range cannot hold it."""
    lim = robot_limits(robot)
    clamp_gain = float(robot_plant_params(robot, "multibody").servo.joint_limit_gain)
    velocity = np.asarray(lim.velocity, dtype=float)
    accel = np.asarray(lim.acceleration if accel is None else accel, dtype=float)
    amplitude = _amplitudes(robot, velocity, accel)
    others = tuple(c for c in range(robot.num_v) if c != held)
    groups = [(c,) for c in others] + [others]
    lengths = [SETTLE_S + max(4 * amplitude[c] / accel[c] for c in g) + TAIL_S for g in groups]
    longest = max(lengths)
    q0, room = _start_pose(robot, lim, held, sign, velocity[held] * longest, clamp_gain)
    if q0 is None:
        return Skipped(held, sign, float(velocity[held] * longest), room)
    made = []
    for swung, length in [((), longest), *zip(groups, lengths, strict=True)]:
        times = np.arange(0.0, length + 0.5 * SAMPLE_S, SAMPLE_S)
        v_ref = np.zeros((robot.num_v, times.size))
        v_ref[held] = sign * velocity[held]
        for c in swung:
            v_ref[c] = swing(times, SETTLE_S, amplitude[c], accel[c])
        made.append(Probe(held, sign, swung, q0, times, v_ref, SETTLE_S))
    return made


def probes(robot: Robot) -> tuple[list[Probe], list[Skipped]]:
    """:func:`hold_probes` of every channel at each sign of its limit (each hold's
    baseline first), and the holds skipped."""
    made, skipped = [], []
    for held in range(robot.num_v):
        for sign in (1.0, -1.0):
            found = hold_probes(robot, held, sign)
            if isinstance(found, Skipped):
                skipped.append(found)
            else:
                made += found
    return made, skipped


class Prober:
    """The probes' runs on one :class:`~mmvs_drake.robot.drive.ReferenceRig` of ``robot``'s
    multibody plant (its own parameters), v logged every :data:`LOG_S`."""

    def __init__(self, robot: Robot):
        self.robot = robot
        self.limits = robot_limits(robot)
        self.rig = ReferenceRig(robot, "multibody", LOG_S)

    def held_speeds(self, probe: Probe) -> tuple[float, float]:
        """The held channel's peak |v| over the probe, and its |v| at ``start_s`` (m/s or
        rad/s)."""
        trajectory = PiecewisePolynomial.FirstOrderHold(probe.times, probe.v_ref)
        result = self.rig.run(trajectory, float(probe.times[-1]), probe.q0, probe.v_ref[:, 0])
        v = np.abs(result["v"][:, probe.held])
        return float(np.max(v)), float(np.interp(probe.start_s, result["t"], v))

    def run(self, made: list[Probe]) -> list[ProbeResult]:
        """The results of ``made`` (each hold's baseline, when there, first)."""
        lim, results, baseline = self.limits, [], {}
        for probe in made:
            limit = float(lim.velocity[probe.held])
            peak, at_start = (x / limit for x in self.held_speeds(probe))
            key = (probe.held, probe.sign)
            if not probe.swung:
                baseline[key] = peak
            no_load = float(lim.no_load_speed[probe.held]) / limit
            results.append(
                ProbeResult(probe, peak, at_start, baseline.get(key, float("nan")), no_load)
            )
        return results

    def passing_limit(self, result: ProbeResult, steps: int = 8) -> float | None:
        """The largest of ``a·(1 − k/10)``, k = 1 … ``steps`` (a the reversing channel's
        acceleration limit), rounded to two digits, at which ``result``'s one-channel probe
        passes, measured; None if none does (or its hold no longer fits the range)."""
        probe = result.probe
        (c,) = probe.swung
        rate = float(self.limits.acceleration[c])
        for k in range(1, steps + 1):
            value = float(f"{rate * (1.0 - k / 10):.2g}")
            accel = np.array(self.limits.acceleration, dtype=float)
            accel[c] = value
            found = hold_probes(self.robot, probe.held, probe.sign, accel)
            if isinstance(found, Skipped):
                return None
            pair = next(p for p in found if p.swung == (c,))
            if self.run([pair])[0].passed:
                return value
        return None


def run_probes(
    robot: Robot, select: Callable[[Probe], bool] | None = None
) -> tuple[list[ProbeResult], list[Skipped]]:
    """Simulates :func:`probes` (those ``select`` keeps, and their baselines; default all)
    on ``robot``'s multibody plant; returns the results (baselines included) and the
    holds skipped."""
    made, skipped = probes(robot)
    if select is not None:
        kept = {(p.held, p.sign) for p in made if p.swung and select(p)}
        made = [p for p in made if (p.held, p.sign) in kept and (not p.swung or select(p))]
    return Prober(robot).run(made), skipped


def channel_label(robot: Robot, c: int) -> str:
    """``θ̇3 (elbow_joint)`` for an arm joint, the platform channel's name otherwise."""
    name = robot.velocity_names[c]
    k = c - robot.num_platform_v
    return f"{name} ({robot.arm_joints[k]})" if k >= 0 else name


def describe(robot: Robot, result: ProbeResult) -> str:
    """One line: which channel, held where, under which swing, peaked at what."""
    lim = robot_limits(robot)
    units = [f"{unit}/s" for unit in channel_units(robot)]
    probe = result.probe
    side = "+" if probe.sign > 0 else "−"
    h = probe.held
    held = f"{channel_label(robot, h)} held at {side}{lim.velocity[h]:g} {units[h]}"
    if not probe.swung:
        under = "alone"
    elif len(probe.swung) == 1:
        c = probe.swung[0]
        under = f"while {channel_label(robot, c)} reverses at {lim.acceleration[c]:g} {units[c]}²"
    else:
        under = "while all the other channels reverse at their limits"
    alone = "" if not probe.swung else f"alone {result.baseline_ratio:.3f} ×, "
    return (
        f"{held} {under}: {result.peak_ratio:.3f} × its limit "
        f"({alone}no-load {result.no_load_ratio:.3g} ×)"
    )
