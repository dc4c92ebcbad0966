"""The back-drive probe: can the platform's accelerations push an arm joint held at its
velocity limit past its no-load speed (or the arm's push the platform)?

A joint's servo holds its rate relative to the platform. When the platform turns or
accelerates, the arm's inertia loads that servo, which gives way until its effort
balances the load; at the velocity limit the drive's envelope leaves only the no-load
headroom for that (docs/robots.md#acceleration-limits). The robot's acceleration limits
must keep every channel within it, so the probe holds one channel at ± its velocity limit
and reverses another at its acceleration limit, on the multibody plant, and measures the
held channel's peak speed. ``mmvs check`` runs every pair (:func:`run_probes`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from pydrake.trajectories import PiecewisePolynomial

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.drive import channel_names, simulate_reference
from mmvs_drake.robot.limits import robot_limits

#: Time (s) the held channel keeps its limit before the swing, and after it.
SETTLE_S = 0.3
TAIL_S = 0.2
#: The swung channel's amplitude: this fraction of its velocity limit.
SWING_FRACTION = 0.5
#: Sample step (s) of the probe's reference.
SAMPLE_S = 0.01
#: An arm joint's motion during the probe leaves this fraction of its range free at
#: either end (the position limits' clamp would otherwise slow it).
RANGE_MARGIN = 0.05


@dataclass(frozen=True)
class Probe:
    """One probe: channel ``held`` (an index of v) at ``sign`` × its velocity limit while
    the channels ``swung`` reverse at their acceleration limits, from ``q0``."""

    held: int
    sign: float
    swung: tuple[int, ...]
    q0: np.ndarray
    times: np.ndarray
    v_ref: np.ndarray  # (num_v, N), m/s and rad/s

    @property
    def duration_s(self) -> float:
        return float(self.times[-1])


@dataclass(frozen=True)
class ProbeResult:
    """What a probe measured: the held channel's peak ``|v|`` over its velocity limit, and
    its no-load ratio (the most the drive allows, ``no_load_speed_ratio``)."""

    probe: Probe
    peak_ratio: float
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


def hold(times: np.ndarray, level: float, rate: float) -> np.ndarray:
    """``level`` reached from 0 at slope ``rate`` and kept."""
    return np.sign(level) * np.minimum(abs(level), rate * times)


def make_probe(robot: Robot, held: int, sign: float, swung: tuple[int, ...]) -> Probe | None:
    """The probe holding channel ``held`` and swinging ``swung``; None for an arm joint
    whose range cannot hold its limit for the probe's length."""
    lim = robot_limits(robot)
    velocity, accel = np.asarray(lim.velocity), np.asarray(lim.acceleration)
    ramp = velocity[held] / accel[held]
    start = ramp + SETTLE_S
    period = max(4.0 * SWING_FRACTION * velocity[c] / accel[c] for c in swung)
    duration = start + period + TAIL_S
    times = np.arange(0.0, duration + 0.5 * SAMPLE_S, SAMPLE_S)
    v_ref = np.zeros((robot.num_v, times.size))
    v_ref[held] = hold(times, sign * velocity[held], accel[held])
    for c in swung:
        v_ref[c] = swing(times, start, SWING_FRACTION * velocity[c], accel[c])
    q0 = robot.home_q().copy()
    k = held - robot.num_platform_v
    if k >= 0:  # an arm joint travels sign·∫v: centre that travel on its home position
        travel = float(np.trapezoid(np.abs(v_ref[held]), times))
        lower, upper = lim.joint_lower_rad[k], lim.joint_upper_rad[k]
        margin = RANGE_MARGIN * (upper - lower) if np.isfinite(upper - lower) else 0.0
        low, high = lower + margin, upper - margin  # where the joint may travel
        if travel > high - low:
            return None
        first = q0[3 + k] - sign * travel / 2
        start_q = (
            np.clip(first, low + travel, high) if sign < 0 else np.clip(first, low, high - travel)
        )
        q0[3 + k] = start_q
    return Probe(held, float(sign), tuple(swung), q0, times, v_ref)


def probes(robot: Robot) -> tuple[list[Probe], list[tuple[int, float, tuple[int, ...]]]]:
    """Every arm joint held (both signs) while each platform channel swings, and each
    platform channel held (both signs) while all the arm's joints swing together: the
    probes, and the ``(held, sign, swung)`` of those a joint's range cannot hold."""
    p, nv = robot.num_platform_v, robot.num_v
    pairs = [(held, s, (c,)) for held in range(p, nv) for c in range(p) for s in (1.0, -1.0)]
    pairs += [(held, s, tuple(range(p, nv))) for held in range(p) for s in (1.0, -1.0)]
    made = [(pair, make_probe(robot, *pair)) for pair in pairs]
    return [probe for _, probe in made if probe is not None], [
        pair for pair, probe in made if probe is None
    ]


def run_probe(robot: Robot, probe: Probe) -> ProbeResult:
    """Simulates ``probe`` on ``robot``'s multibody plant (its own parameters)."""
    lim = robot_limits(robot)
    trajectory = PiecewisePolynomial.FirstOrderHold(probe.times, probe.v_ref)
    result = simulate_reference(
        robot, "multibody", trajectory, probe.duration_s, log_period_s=1e-3, q0=probe.q0
    )
    peak = float(np.max(np.abs(result["v"][:, probe.held])) / lim.velocity[probe.held])
    no_load = float(lim.no_load_speed[probe.held] / lim.velocity[probe.held])
    return ProbeResult(probe, peak, no_load)


def run_probes(robot: Robot) -> list[ProbeResult]:
    """:func:`run_probe` of every one of :func:`probes`."""
    return [run_probe(robot, probe) for probe in probes(robot)[0]]


def describe(robot: Robot, result: ProbeResult) -> str:
    """One line: which channel, held where, under which swing, peaked at what."""
    names = robot.velocity_names
    lim = robot_limits(robot)
    probe = result.probe
    units = [name[name.index("(") + 1 : -1] for name in channel_names(robot)]
    swung = ", ".join(f"{names[c]} at {lim.acceleration[c]:g} {units[c]}²" for c in probe.swung)
    side = "+" if probe.sign > 0 else "−"
    return (
        f"{names[probe.held]} held at {side}its limit while {swung} reverse(s): "
        f"{result.peak_ratio:.3f} × its limit (no-load {result.no_load_ratio:.3g} ×)"
    )
