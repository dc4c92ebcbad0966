"""The multibody robot's servo and tire laws as symbolic expressions, evaluated in C++.

Two :class:`~pydrake.systems.primitives.SymbolicVectorSystem` blocks of
:class:`~mmvs_drake.robot.multibody_plant.MultibodyRobotDrive` evaluate them at every
plant step (a Python callback there would cost more than the rest of the loop:
docs/performance.md):

- :func:`odometry_expressions`: what odometry and encoders measure, from the plant's
  state (``Robot.platform_velocity``, the side slip along P's +y, the envelope);
- :func:`servo_expressions`: the PI servos with set-point weight, the torque–speed
  envelope (:func:`~mmvs_drake.robot.multibody_plant.effort_envelope`),
  conditional-integration anti-windup, the joint-limit clamp of the references
  (:func:`~mmvs_drake.robot.limits.joint_rate_clamp`), the end stops, the tire forces
  and the stall timers of the overload monitor.

Sizes are the robot's (:class:`ServoLawConstants`). The tests compare the blocks with a
numpy oracle of the same laws (``tests/oracles/drive.py``) at states that reach every
branch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pydrake.symbolic as sym


def odometry_size(k: ServoLawConstants) -> int:
    """Entries of :func:`odometry_expressions`: ``q`` (num_q), ``v`` (num_v), ``v_lat``,
    ``cos ψ``, ``sin ψ``, the envelope's lower and upper efforts (num_v + num_v)."""
    num_q, num_v = 3 + k.num_arm_joints, len(k.kp)
    return num_q + 3 * num_v + 3


@dataclass(frozen=True)
class ServoLawConstants:
    """The numbers of the servo and tire laws, per channel of v (``[u, ω, θ1 … θn]``
    or ``[u, v_y, ω, θ1 … θn]``).

    Attributes
    ----------
    num_arm_joints : n.
    holonomic : an omnidirectional platform (3 platform channels, no lateral tire force).
    kp, ki : (num_v) proportional (N·s/m, N·m·s/rad) and integral (N/m, N·m/rad) gains.
    beta : set-point weight of the proportional term.
    stall, no_load : (num_v) stall efforts (N, N·m) and no-load speeds (m/s, rad/s).
    joint_lower, joint_upper : the joints' position limits (n, rad).
    clamp_gain : gain (1/s) of the joint-rate clamp towards the position limits.
    stop_stiffness, stop_damping : end stops (N·m/rad, N·m·s/rad).
    dt : the servos' step (s).
    c_lat : lateral tire coefficient (N·s/m; 0 for an omnidirectional platform).
    resist_viscous, resist_coulomb, resist_speed : the platform's resistance per
        platform channel (:class:`~mmvs_drake.robot.multibody_plant.PlatformResistance`).
    overload_hold_s : how long a joint servo may stall before ``overloaded`` (s).
    """

    num_arm_joints: int
    holonomic: bool
    kp: tuple[float, ...]
    ki: tuple[float, ...]
    beta: float
    stall: tuple[float, ...]
    no_load: tuple[float, ...]
    joint_lower: tuple[float, ...]
    joint_upper: tuple[float, ...]
    clamp_gain: float
    stop_stiffness: float
    stop_damping: float
    dt: float
    c_lat: float
    resist_viscous: tuple[float, ...]
    resist_coulomb: tuple[float, ...]
    resist_speed: tuple[float, ...]
    overload_hold_s: float

    @property
    def num_platform_v(self) -> int:
        return 3 if self.holonomic else 2


def _clip(x: sym.Expression, lo, hi) -> sym.Expression:
    return sym.min(sym.max(x, lo), hi)


def odometry_expressions(k: ServoLawConstants, x: np.ndarray) -> np.ndarray:
    """``[q, v, v_lat, cos ψ, sin ψ, lower, upper]`` (:func:`odometry_size`) of the plant state.

    ``x`` (2 num_q Variables) is ``[q, v_plant]``. ``v`` is the robot's:
    ``[u, ω, θ̇…]`` or ``[u, v_y, ω, θ̇…]`` with ``u = ẋ cos ψ + ẏ sin ψ``;
    ``v_lat = −ẋ sin ψ + ẏ cos ψ`` (m/s, along P's +y); ``lower``, ``upper``
    the torque–speed envelope at v
    (:func:`~mmvs_drake.robot.multibody_plant.effort_envelope`). The servos
    read these as variables, so that their expressions stay small.
    """
    nq = 3 + k.num_arm_joints
    c, s = sym.cos(x[2]), sym.sin(x[2])
    u = x[nq] * c + x[nq + 1] * s
    v_lat = -x[nq] * s + x[nq + 1] * c
    platform = [u, v_lat, x[nq + 2]] if k.holonomic else [u, x[nq + 2]]
    v = [*platform, *x[nq + 3 :]]
    ratio = [v[i] / k.no_load[i] for i in range(len(v))]
    lower = [-k.stall[i] * _clip(1.0 + ratio[i], -1.0, 1.0) for i in range(len(v))]
    upper = [k.stall[i] * _clip(1.0 - ratio[i], -1.0, 1.0) for i in range(len(v))]
    return np.array([*x[:nq], *v, v_lat, c, s, *lower, *upper], dtype=object)


def _sign_times(x, v) -> sym.Expression:
    """``sign(x)·v``."""
    return sym.if_then_else(x > 0, v, sym.if_then_else(x < 0, -v, 0.0))


def _channel(k: ServoLawConstants, i: int, r, v, z, lo, hi) -> tuple:
    """Effort, next integrator and stall of channel i (effort bounds ``lo``, ``hi``)."""
    e = r - v
    raw = k.kp[i] * (k.beta * r - v) + k.ki[i] * z
    above, below = raw > hi, raw < lo
    # clip(raw, lo, hi) as min(max(·)): raw is evaluated once (lo ≤ hi always, so it is
    # the same number as the nested if_then_else on above/below, which evaluates raw up
    # to three times).
    effort = _clip(raw, lo, hi)
    frozen = sym.logical_or(sym.logical_and(above, e > 0), sym.logical_and(below, e < 0))
    z_next = sym.if_then_else(frozen, z, z + k.dt * e)
    # Stalled: saturated (at hi or lo), and not moving along the effort (sign(τ)·v)
    # faster than 0.1 v_nl.
    slow = 0.1 * k.no_load[i]
    stalled = sym.logical_or(
        sym.logical_and(above, _sign_times(hi, v) < slow),
        sym.logical_and(below, _sign_times(lo, v) < slow),
    )
    return effort, z_next, stalled


def _stop_torque(k: ServoLawConstants, j: int, theta, rate) -> sym.Expression:
    """End stop of joint j: past the upper limit ``−k (θ − θ_upper) − c·max(θ̇, 0)``, past
    the lower ``k (θ_lower − θ) − c·min(θ̇, 0)``, else 0 (the damper resists only outward
    motion)."""
    up, lo = k.joint_upper[j], k.joint_lower[j]
    past_up = -k.stop_stiffness * (theta - up) - k.stop_damping * sym.max(rate, 0.0)
    past_lo = -k.stop_stiffness * (theta - lo) - k.stop_damping * sym.min(rate, 0.0)
    return sym.if_then_else(theta > up, past_up, sym.if_then_else(theta < lo, past_lo, 0.0))


def _resisted(k: ServoLawConstants, i: int, effort, v) -> sym.Expression:
    """Platform channel i's effort less its resistance ``b v + c tanh(v/ε)``."""
    return effort - k.resist_viscous[i] * v - k.resist_coulomb[i] * sym.tanh(v / k.resist_speed[i])


def servo_expressions(
    k: ServoLawConstants,
    v_ref: np.ndarray,
    odometry: np.ndarray,
    z: np.ndarray,
    timers: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, sym.Expression]:
    """The servo and tire laws for one step.

    Parameters
    ----------
    k : the constants.
    v_ref : (num_v) Variables, the references of v.
    odometry : (:func:`odometry_size`) Variables, the outputs of :func:`odometry_expressions`.
    z : (num_v) Variables, the servo integrators ``∫(v_ref − v) dt`` (m, rad).
    timers : (n) Variables, how long each joint servo has been stalled (s).

    Returns
    -------
    ``(force, next_state, effort, overloaded)``: the generalized force (num_q) on
    ``[x, y, ψ, θ1..n]`` (N in W, N·m), the next ``[z (num_v), timers (n)]``, the
    saturated efforts (num_v) and the overload flag (1.0 once a timer exceeds
    ``k.overload_hold_s``, else 0.0).
    """
    n, p = k.num_arm_joints, k.num_platform_v
    nq, nv = 3 + n, p + n
    q, v = odometry[:nq], odometry[nq : nq + nv]
    v_lat, c, s = odometry[nq + nv], odometry[nq + nv + 1], odometry[nq + nv + 2]
    lower = odometry[nq + nv + 3 : nq + 2 * nv + 3]
    upper = odometry[nq + 2 * nv + 3 : nq + 3 * nv + 3]
    r = list(v_ref)
    for j in range(n):
        lo = k.clamp_gain * (k.joint_lower[j] - q[3 + j])
        hi = k.clamp_gain * (k.joint_upper[j] - q[3 + j])
        r[p + j] = _clip(v_ref[p + j], lo, hi)
    channels = [_channel(k, i, r[i], v[i], z[i], lower[i], upper[i]) for i in range(nv)]
    effort = [ch[0] for ch in channels]
    f_x = _resisted(k, 0, effort[0], v[0])
    if k.holonomic:
        f_y = _resisted(k, 1, effort[1], v[1])
        t_z = _resisted(k, 2, effort[2], v[2])
    else:
        f_y = -k.c_lat * v_lat
        t_z = _resisted(k, 1, effort[1], v[1])
    stops = [_stop_torque(k, j, q[3 + j], v[p + j]) for j in range(n)]
    force = [c * f_x - s * f_y, s * f_x + c * f_y, t_z]
    force += [effort[p + j] + stops[j] for j in range(n)]
    timers_next = [sym.if_then_else(channels[p + j][2], timers[j] + k.dt, 0.0) for j in range(n)]
    longest = timers[0]
    for j in range(1, n):
        longest = sym.max(longest, timers[j])
    overloaded = sym.if_then_else(longest > k.overload_hold_s, 1.0, 0.0)
    next_state = [ch[1] for ch in channels] + timers_next
    return (
        np.array(force, dtype=object),
        np.array(next_state, dtype=object),
        np.array(effort, dtype=object),
        overloaded,
    )
