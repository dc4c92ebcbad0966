"""The multibody drive's servo and tire laws in numpy: the oracle of ``servo_law``.

The functions write the laws that :mod:`mmvs_drake.robot.servo_law` gives as symbolic
expressions (the blocks of ``MultibodyRobotDrive``, evaluated in C++);
:func:`drive_step` composes them into one step of the drive, with the numbers of a
``DriveLaw``.
"""

import math

import numpy as np

from mmvs_drake.robot.description import unicycle_velocity
from mmvs_drake.robot.limits import joint_rate_clamp
from mmvs_drake.robot.multibody_plant import DriveLaw, PlatformResistance, effort_envelope
from mmvs_drake.robot.plant_params import TireParams


def lateral_velocity(q: np.ndarray, v_plant: np.ndarray) -> float:
    """Side-slip velocity of P's origin along P's +y (left), m/s: ``−ẋ sin ψ + ẏ cos ψ``."""
    return -v_plant[0] * math.sin(q[2]) + v_plant[1] * math.cos(q[2])


def pi_efforts(
    v_ref: np.ndarray,
    v: np.ndarray,
    integral: np.ndarray,
    kp: np.ndarray,
    ki: np.ndarray,
    beta: float,
    upper: np.ndarray,
    lower: np.ndarray | None = None,
) -> tuple[np.ndarray, np.ndarray]:
    """PI efforts with set-point weighting, per channel: ``(saturated, unsaturated)``.

    ``unsaturated = kp·(β·v_ref − v) + ki·∫(v_ref − v) dt`` (the ISA form of a PI
    with set-point weight β), ``saturated = clip(unsaturated, lower, upper)``
    (N for u and v_y, N·m for the others; ``lower`` defaults to ``−upper``).
    """
    lower = -np.asarray(upper) if lower is None else lower
    raw = kp * (beta * v_ref - v) + ki * integral
    return np.clip(raw, lower, upper), raw


def anti_windup_step(
    integral: np.ndarray,
    error: np.ndarray,
    unsaturated: np.ndarray,
    upper: np.ndarray,
    dt: float,
    lower: np.ndarray | None = None,
) -> np.ndarray:
    """Next value of the servo integrators ``∫e`` by conditional integration.

    A channel integrates ``e·dt`` unless its unsaturated effort is outside
    ``[lower, upper]`` (``lower`` defaults to ``−upper``) and the error would
    push it further out (same sign).
    """
    lower = -np.asarray(upper) if lower is None else lower
    frozen = ((unsaturated > upper) & (error > 0)) | ((unsaturated < lower) & (error < 0))
    return np.where(frozen, integral, integral + dt * error)


def stalled_joints(
    effort: np.ndarray, unsaturated: np.ndarray, rate: np.ndarray, no_load: np.ndarray
) -> np.ndarray:
    """Which joint servos (n, bool) are saturated without making way.

    A servo stalls while its PI asks for more than the envelope gives
    (``unsaturated ≠ effort``) and the joint does not move in the direction of
    its effort faster than a tenth of its no-load speed
    (``sign(τ)·θ̇ < 0.1·θ̇_nl``): holding, or being back-driven, against a load
    it cannot carry. A joint driven at full speed (the envelope's back-EMF
    limit) moves with its effort and is not stalled.
    """
    saturated = np.abs(unsaturated - effort) > 1e-12
    return saturated & (np.sign(effort) * rate < 0.1 * no_load)


def joint_stop_torques(
    theta: np.ndarray,
    rate: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    stiffness: float,
    damping: float,
) -> np.ndarray:
    """Torques (n, N·m) of the arm's end stops: a spring–damper past each position limit.

    Past the upper limit ``τ = −k (θ − θ_upper) − c·max(θ̇, 0)``, past the
    lower ``τ = k (θ_lower − θ) − c·min(θ̇, 0)``, else 0 (k = ``stiffness``
    N·m/rad, c = ``damping`` N·m·s/rad; the damper resists only outward motion,
    so the stop does not hold a joint that leaves it).
    """
    theta = np.asarray(theta, dtype=float)
    rate = np.asarray(rate, dtype=float)
    over = theta - upper
    under = theta - lower
    tau = np.zeros_like(theta)
    up = over > 0
    down = under < 0
    tau[up] = -stiffness * over[up] - damping * np.maximum(rate[up], 0.0)
    tau[down] = -stiffness * under[down] - damping * np.minimum(rate[down], 0.0)
    return tau


def overload_timers_step(timers: np.ndarray, stalled: np.ndarray, dt: float) -> np.ndarray:
    """Next stall timers (n, s): each grows by ``dt`` while its joint is stalled, else 0."""
    return np.where(stalled, np.asarray(timers, dtype=float) + dt, 0.0)


def resistance_efforts(u: float, w: float, tires: TireParams) -> tuple[float, float]:
    """Rolling resistance force (N, along P's +x) and scrub torque (N·m, about +z) of a
    differential platform.

    ``F = −(b_u u + F_c tanh(u/ε_u))``, ``τ = −(b_ω ω + τ_c tanh(ω/ε_ω))``.
    """
    f = -(
        tires.rolling_viscous_u * u
        + tires.rolling_coulomb_u_N * math.tanh(u / tires.coulomb_speed_u)
    )
    t = -(
        tires.scrub_viscous_w * w + tires.scrub_coulomb_w_Nm * math.tanh(w / tires.coulomb_speed_w)
    )
    return f, t


def platform_generalized_force(psi: float, f_x_P: float, f_y_P: float, tau_z: float) -> np.ndarray:
    """Generalized force (3,) of the planar joint for a force [f_x, f_y] in P at P's origin.

    Returns ``[F_x, F_y, τ_z]`` in W: the force rotated by ψ and the torque about +z.
    """
    c, s = math.cos(psi), math.sin(psi)
    return np.array([c * f_x_P - s * f_y_P, s * f_x_P + c * f_y_P, tau_z])


def drive_generalized_force(
    q: np.ndarray,
    v_plant: np.ndarray,
    servo_effort: np.ndarray,
    tires: TireParams,
    omni: PlatformResistance | None = None,
) -> np.ndarray:
    """Generalized force (3 + n,) of the robot: servo efforts plus tire forces.

    Parameters
    ----------
    q : (3 + n,) ``[x, y, ψ, θ1 … θn]``.
    v_plant : (3 + n,) ``[ẋ, ẏ, ψ̇, θ̇1 … θ̇n]`` (ẋ, ẏ in W).
    servo_effort : saturated efforts: differential ``[F_u (N), τ_ω (N·m), τ1 … τn]``;
        omnidirectional ``[F_x, F_y (N, along +x, +y of P), τ_ω, τ1 … τn]``.
    tires : the tire model: rolling, scrub and lateral forces (differential).
    omni : the resistance of an omnidirectional platform; None: differential
        (tire model, lateral force ``−c_lat·v_lat``).

    Returns
    -------
    (3 + n,) conjugate to v_plant: ``[F_x, F_y (N, in W), τ_z (N·m), τ1 … τn]``.
    """
    out = np.empty(len(v_plant))
    if omni is None:
        u = unicycle_velocity(q, v_plant)[0]
        f_res, t_res = resistance_efforts(u, v_plant[2], tires)
        f_lat = -tires.c_lat * lateral_velocity(q, v_plant)
        out[:3] = platform_generalized_force(
            q[2], servo_effort[0] + f_res, f_lat, servo_effort[1] + t_res
        )
        out[3:] = servo_effort[2:]
    else:
        c, s = math.cos(q[2]), math.sin(q[2])
        v_p = [c * v_plant[0] + s * v_plant[1], -s * v_plant[0] + c * v_plant[1], v_plant[2]]
        f = np.asarray(servo_effort[:3], dtype=float) + omni.efforts(v_p)
        out[:3] = platform_generalized_force(q[2], f[0], f[1], f[2])
        out[3:] = servo_effort[3:]
    return out


def drive_step(
    law: DriveLaw, v_ref: np.ndarray, x: np.ndarray, integral: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """One step of ``law``'s servos and tires: generalized force (num_q), next
    integrators (num_v), efforts (num_v), stalls (n).

    Parameters
    ----------
    v_ref : (num_v,) servo references.
    x : (2 num_q,) robot state ``[q, v_plant]``.
    integral : (num_v,) servo integrators ``∫(v_ref − v) dt``.

    Returns
    -------
    ``(force, integral_next, effort, stalled)``: ``force`` as
    :func:`drive_generalized_force` of the efforts ``effort`` (saturated by
    the envelope at the current speed) plus the end stops'
    :func:`joint_stop_torques`, the references' joint rates clamped by
    ``joint_rate_clamp``; ``integral_next`` as :func:`anti_windup_step`;
    ``stalled`` as :func:`stalled_joints`.
    """
    lim, robot = law.limits, law.robot
    nq, p = robot.num_q, robot.num_platform_v
    x = np.asarray(x, dtype=float)
    integral = np.asarray(integral, dtype=float)
    q, v_plant = x[:nq], x[nq:]
    v = robot.platform_velocity(q, v_plant)
    r = np.array(v_ref, dtype=float)
    r[p:] = joint_rate_clamp(
        q[3:], r[p:], lim.joint_lower_rad, lim.joint_upper_rad, law.servo.joint_limit_gain
    )
    lower, upper = effort_envelope(v, lim.effort, lim.no_load_speed)
    kp, ki, beta = law.servo.kp(), law.servo.ki(), law.servo.setpoint_weight
    effort, raw = pi_efforts(r, v, integral, kp, ki, beta, upper, lower)
    force = drive_generalized_force(q, v_plant, effort, law.tires, law.omni)
    force[3:] += joint_stop_torques(
        q[3:], v_plant[3:], lim.joint_lower_rad, lim.joint_upper_rad, *law.joint_stop
    )
    z_next = anti_windup_step(integral, r - v, raw, upper, law.dt, lower)
    stalled = stalled_joints(effort[p:], raw[p:], v[p:], lim.no_load_speed[p:])
    return force, z_next, effort, stalled
