"""The multibody robot's servo and tire laws as symbolic expressions, evaluated in C++.

The servos run at the plant's step (500 Hz), so a Python callback there costs
more than the rest of the loop together (``mmvs bench``: about 120 µs per
step for two callbacks, against 16 µs for Drake's own step of the plant).
This module writes the same laws once more, as ``pydrake.symbolic``
expressions, for two :class:`~pydrake.systems.primitives.SymbolicVectorSystem`
blocks that Drake evaluates in C++:

- :func:`odometry_expressions`: what odometry and encoders measure, from the
  plant's state (:func:`~mmvs_drake.robot.multibody_plant.unicycle_velocity`,
  :func:`~mmvs_drake.robot.multibody_plant.lateral_velocity`);
- :func:`servo_expressions`: the PI servos with set-point weight, the
  torque–speed envelope, conditional-integration anti-windup, the joint-limit
  clamp of the references, the end stops, the tire forces, and the stall
  timers of the overload monitor
  (:func:`~mmvs_drake.robot.multibody_plant.pi_efforts`, ``effort_envelope``,
  ``anti_windup_step``, ``joint_stop_torques``, ``drive_generalized_force``,
  ``stalled_joints``, ``overload_timers_step``, and
  :func:`~mmvs_drake.robot.limits.joint_rate_clamp`).

Those numpy functions stay the reference: ``tests/test_multibody_plant.py``
checks the blocks against them at random states that reach every branch.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pydrake.symbolic as sym

#: Positions and velocities of the robot's plant state ``[q (6), v_plant (6)]``.
NUM_PLANT_STATE = 12
#: Outputs of :func:`odometry_expressions`: ``q`` (6), ``v`` (5), ``v_lat``, ``cos ψ``,
#: ``sin ψ``, the envelope's lower and upper efforts (5 + 5).
NUM_ODOMETRY = 24


@dataclass(frozen=True)
class ServoLawConstants:
    """The numbers of the servo and tire laws, per channel ``[u, ω, θ1, θ2, θ3]``.

    Attributes
    ----------
    kp, ki : proportional (N·s/m, N·m·s/rad) and integral gains of the PI servos.
    beta : set-point weight of the proportional term.
    stall, no_load : stall efforts (N, N·m) and no-load speeds (m/s, rad/s).
    joint_lower, joint_upper : the joints' position limits (3, rad).
    clamp_gain : gain (1/s) of the joint-rate clamp towards the position limits.
    stop_stiffness, stop_damping : end stops (N·m/rad, N·m·s/rad).
    dt : the servos' step (s).
    c_lat, b_u, f_c, eps_u, b_w, t_c, eps_w : the tire model
        (:class:`~mmvs_drake.robot.multibody_plant.TireParams`).
    overload_hold_s : how long a joint servo may stall before ``overloaded`` (s).
    """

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
    b_u: float
    f_c: float
    eps_u: float
    b_w: float
    t_c: float
    eps_w: float
    overload_hold_s: float


def _clip(x: sym.Expression, lo, hi) -> sym.Expression:
    return sym.min(sym.max(x, lo), hi)


def odometry_expressions(k: ServoLawConstants, x: np.ndarray) -> np.ndarray:
    """``[q (6), v (5), v_lat, cos ψ, sin ψ, lower (5), upper (5)]`` (24) of the plant state.

    ``x`` (12 Variables) is ``[q, v_plant]``. ``v = [u, ω, θ̇1..3]`` with
    ``u = ẋ cos ψ + ẏ sin ψ``; ``v_lat = −ẋ sin ψ + ẏ cos ψ`` (m/s, along P's
    +y); ``lower``, ``upper`` the torque–speed envelope at v
    (:func:`~mmvs_drake.robot.multibody_plant.effort_envelope`). The servos
    read these as variables, so that their expressions stay small.
    """
    c, s = sym.cos(x[2]), sym.sin(x[2])
    v = [x[6] * c + x[7] * s, x[8], x[9], x[10], x[11]]
    v_lat = -x[6] * s + x[7] * c
    ratio = [v[i] / k.no_load[i] for i in range(5)]
    lower = [-k.stall[i] * _clip(1.0 + ratio[i], -1.0, 1.0) for i in range(5)]
    upper = [k.stall[i] * _clip(1.0 - ratio[i], -1.0, 1.0) for i in range(5)]
    return np.array([*x[:6], *v, v_lat, c, s, *lower, *upper], dtype=object)


def _sign_times(x, v) -> sym.Expression:
    """``sign(x)·v``."""
    return sym.if_then_else(x > 0, v, sym.if_then_else(x < 0, -v, 0.0))


def _channel(k: ServoLawConstants, i: int, r, v, z, lo, hi) -> tuple:
    """Effort, next integrator and stall of channel i (effort bounds ``lo``, ``hi``)."""
    e = r - v
    raw = k.kp[i] * (k.beta * r - v) + k.ki[i] * z
    above, below = raw > hi, raw < lo
    effort = sym.if_then_else(above, hi, sym.if_then_else(below, lo, raw))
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
    """End stop of joint j, as :func:`~mmvs_drake.robot.multibody_plant.joint_stop_torques`."""
    up, lo = k.joint_upper[j], k.joint_lower[j]
    past_up = -k.stop_stiffness * (theta - up) - k.stop_damping * sym.max(rate, 0.0)
    past_lo = -k.stop_stiffness * (theta - lo) - k.stop_damping * sym.min(rate, 0.0)
    return sym.if_then_else(theta > up, past_up, sym.if_then_else(theta < lo, past_lo, 0.0))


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
    v_ref : (5) Variables, the references ``[u_ref, ω_ref, θ̇1..3_ref]``.
    odometry : (14) Variables, the outputs of :func:`odometry_expressions`.
    z : (5) Variables, the servo integrators ``∫(v_ref − v) dt`` (m, rad).
    timers : (3) Variables, how long each joint servo has been stalled (s).

    Returns
    -------
    ``(force, next_state, effort, overloaded)``: the generalized force (6) on
    ``[x, y, ψ, θ1..3]`` (N in W, N·m), the next ``[z (5), timers (3)]``, the
    saturated efforts (5) and the overload flag (1.0 once a timer exceeds
    ``k.overload_hold_s``, else 0.0).
    """
    q, v = odometry[:6], odometry[6:11]
    v_lat, c, s = odometry[11], odometry[12], odometry[13]
    lower, upper = odometry[14:19], odometry[19:24]
    r = list(v_ref)
    for j in range(3):
        lo = k.clamp_gain * (k.joint_lower[j] - q[3 + j])
        hi = k.clamp_gain * (k.joint_upper[j] - q[3 + j])
        r[2 + j] = _clip(v_ref[2 + j], lo, hi)
    channels = [_channel(k, i, r[i], v[i], z[i], lower[i], upper[i]) for i in range(5)]
    effort = [ch[0] for ch in channels]
    u, w = v[0], v[1]
    f_x = effort[0] - k.b_u * u - k.f_c * sym.tanh(u / k.eps_u)
    f_y = -k.c_lat * v_lat
    t_z = effort[1] - k.b_w * w - k.t_c * sym.tanh(w / k.eps_w)
    stops = [_stop_torque(k, j, q[3 + j], v[2 + j]) for j in range(3)]
    force = [c * f_x - s * f_y, s * f_x + c * f_y, t_z]
    force += [effort[2 + j] + stops[j] for j in range(3)]
    timers_next = [sym.if_then_else(channels[2 + j][2], timers[j] + k.dt, 0.0) for j in range(3)]
    longest = sym.max(sym.max(timers[0], timers[1]), timers[2])
    overloaded = sym.if_then_else(longest > k.overload_hold_s, 1.0, 0.0)
    next_state = [ch[1] for ch in channels] + timers_next
    return (
        np.array(force, dtype=object),
        np.array(next_state, dtype=object),
        np.array(effort, dtype=object),
        overloaded,
    )
