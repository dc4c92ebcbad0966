"""The multibody robot's servo and tire parameters: one schema for a robot's description
(``models/robots/<name>.yaml``: ``servo``, ``tires``) and for a scenario's overrides
(``robot.multibody.servo``, ``robot.multibody.tires``), whose empty fields are the
robot's (:meth:`ServoParams.filled`, :meth:`TireParams.filled`).

The laws that use them are in :mod:`mmvs_drake.robot.multibody_plant`.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from dataclasses import dataclass, field, fields
from typing import TYPE_CHECKING

import numpy as np

from mmvs_drake.checks import (
    require_at_most,
    require_nonnegative,
    require_nonnegative_diagonal,
    require_positive,
    require_positive_diagonal,
)

if TYPE_CHECKING:
    from mmvs_drake.robot.description import Robot


def _positive_entries(name: str, values: list[float], size: int | None) -> None:
    """Given (non-empty) gains: ``size`` entries (if known), all finite and > 0."""
    if values:
        require_positive_diagonal(name, values, size if size is not None else len(values))


def _nonnegative_entries(name: str, values: list[float], size: int | None) -> None:
    if values:
        require_nonnegative_diagonal(name, values, size if size is not None else len(values))


@dataclass
class ServoParams:
    """Gains and limits of the robot's own PI velocity servos.

    Per channel, with ``e = v_ref − v``::

        effort = sat(kp·(β·v_ref − v) + ki·∫e dt)

    a PI with set-point weight β (the ISA form found in commercial drives):
    the integral acts on the error, the proportional term on ``β·v_ref − v``.

    Design rule (the values are the robot's, ``servo`` of its description
    ``models/robots/<name>.yaml``, where each is derived). For a channel of
    inertia m and viscous friction b the loop is ``m s² + (kp + b) s + ki``
    with the zero of ``β kp s + ki``. The gains put a double pole at
    ``s = −a`` (``kp = 2 a m − b``, ``ki = a² m``) and β = 0.5 puts the zero on
    it, so the step response is first order, ``1 − e^{−a t}``: no overshoot,
    2 % settling ≈ 4/a. The platform's channels use the whole robot's mass and
    yaw inertia; the joints' use their inertias at the arm's optimal posture
    θd, reflected rotor inertia included, and a faster a than the platform's.
    In other postures the inertia, hence the speed, changes, as on the real
    arm; while a joint moves against a changing gravity torque the PI lags by
    ``(dτ_g/dt)/ki``.

    Measured step responses of the paper's robot (``pioneer_cyton``, from rest
    at θd, Coulomb friction included): u 0.3 m/s: no overshoot, 2 % settling
    0.72 s; ω 0.5 rad/s: none, 0.51 s; θ̇1 0.5 rad/s: none, 3 % settling
    0.09 s; θ̇2 ±0.3 rad/s: ≤ 1.3 %, 0.09 s; θ̇3 ±0.3 rad/s: none, 0.10 s.

    Limits are the robot's, from :func:`~mmvs_drake.robot.limits.robot_limits`
    (not parameters): stall efforts and the motors' torque–speed envelope
    (:func:`effort_envelope`), and the joints' position limits, towards which
    :func:`~mmvs_drake.robot.limits.joint_rate_clamp` brings each joint rate
    reference to 0 with ``joint_limit_gain``.

    Every field left empty (``[]`` or None, the defaults) is the robot's
    (:meth:`filled`); a scenario gives only what it changes.

    Attributes
    ----------
    kp_platform : list[float]
        Proportional gains of the platform's loops, one per platform velocity
        ``[u, ω]`` or ``[u, v_y, ω]``: N/(m/s), N·m/(rad/s).
    ki_platform : list[float]  Integral gains of the platform's loops, N/m, N·m/rad.
    kp_joints : list[float]  Proportional gains of the joint-rate loops, N·m/(rad/s).
    ki_joints : list[float]  Integral gains of the joint-rate loops, N·m/rad.
    setpoint_weight : float  β in [0, 1] (1: a plain PI); the robot's 0.5 puts
        the PI's zero on the double pole.
    joint_limit_gain : float
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`: a joint at
        distance d (rad) from a position limit moves towards it at most k·d.
        With the joint loops' 1/a lag the approach is critically damped when
        k ≤ a/4 (the paper's robot: 10/s at a = 40 rad/s; at
        |θ̇_ref| ≤ 1 rad/s the clamp acts only within 0.1 rad).
    overload_hold_s : float
        A joint servo saturated without making way (its PI asks for more than
        the envelope gives, and the joint moves in the direction of its effort at
        less than a tenth of its no-load speed) for longer than this (s) is
        overloaded.
    """

    kp_platform: list[float] = field(default_factory=list)
    ki_platform: list[float] = field(default_factory=list)
    kp_joints: list[float] = field(default_factory=list)
    ki_joints: list[float] = field(default_factory=list)
    setpoint_weight: float | None = None
    joint_limit_gain: float | None = None
    overload_hold_s: float | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "servo", robot: "Robot | None" = None) -> None:
        """Raise ``ValueError`` naming the field (e.g. ``servo.kp_platform must be …``).

        The sizes are checked against ``robot`` when it is given (platform
        velocities, arm joints).
        """
        p = robot.num_platform_v if robot is not None else None
        n = robot.num_arm_joints if robot is not None else None
        _positive_entries(f"{prefix}.kp_platform", self.kp_platform, p)
        _nonnegative_entries(f"{prefix}.ki_platform", self.ki_platform, p)
        _positive_entries(f"{prefix}.kp_joints", self.kp_joints, n)
        _nonnegative_entries(f"{prefix}.ki_joints", self.ki_joints, n)
        if self.joint_limit_gain is not None:
            require_positive(f"{prefix}.joint_limit_gain", self.joint_limit_gain)
        if self.overload_hold_s is not None:
            require_positive(f"{prefix}.overload_hold_s", self.overload_hold_s)
        if self.setpoint_weight is not None:
            require_nonnegative(f"{prefix}.setpoint_weight", self.setpoint_weight)
            require_at_most(f"{prefix}.setpoint_weight", self.setpoint_weight, 1.0)

    def filled(self, robot: "Robot | str | None" = None) -> "ServoParams":
        """A copy with every empty field the robot's (``servo`` of its description)."""
        from mmvs_drake.robot.description import as_robot  # which imports this module

        servo = as_robot(robot).description.servo
        return ServoParams(
            **{
                name: _given(getattr(self, name), getattr(servo, name))
                for name in _field_names(ServoParams)
            }
        )

    def kp(self) -> np.ndarray:
        """Proportional gains (num_v,) in the order of v (of a :meth:`filled` servo)."""
        return np.array([*self.kp_platform, *self.kp_joints], dtype=float)

    def ki(self) -> np.ndarray:
        """Integral gains (num_v,) in the order of v (of a :meth:`filled` servo)."""
        return np.array([*self.ki_platform, *self.ki_joints], dtype=float)


def _field_names(cls) -> list[str]:
    return [f.name for f in fields(cls)]


def _given(value, robot_value):
    """``value`` unless it is empty (``[]`` or None), else a copy of the robot's."""
    if value is None or (isinstance(value, list) and not value):
        return list(robot_value) if isinstance(robot_value, list) else robot_value
    return list(value) if isinstance(value, list) else value


@dataclass
class TireParams:
    """The tire / floor model of the platform (see the module docstring).

    Every field left None (the default) is the robot's (``tires`` of its
    description, where each value is derived; :meth:`filled`). An
    omnidirectional platform has no lateral tire force and its resistance is
    the description's ``omni_resistance``; of this model it uses only the
    smoothing speeds ``coulomb_speed_u`` (u and v_y) and ``coulomb_speed_w``.

    Attributes
    ----------
    c_lat : float
        Lateral viscous coefficient, N/(m/s): ``F_lat = −c_lat·v_lat``; the
        explicit step needs ``c_lat·h/m < 2`` and :class:`MultibodyRobotDrive`
        refuses more than 1 (the paper's robot: 5000, slip ≈ 1.3 mm/s at
        u = 0.5 m/s, ω = 1 rad/s, ``c_lat·h/m ≈ 0.38`` at h = 1 ms).
    rolling_viscous_u : float  Viscous rolling resistance b_u, N/(m/s).
    rolling_coulomb_u_N : float  Coulomb rolling resistance F_c, N.
    scrub_viscous_w : float  Viscous yaw (skid-steer scrub) resistance b_ω, N·m/(rad/s).
    scrub_coulomb_w_Nm : float  Coulomb yaw scrub resistance τ_c, N·m.
    coulomb_speed_u : float  Smoothing speed ε_u of ``tanh(u/ε_u)``, m/s.
    coulomb_speed_w : float  Smoothing rate ε_ω of ``tanh(ω/ε_ω)``, rad/s.
    """

    c_lat: float | None = None
    rolling_viscous_u: float | None = None
    rolling_coulomb_u_N: float | None = None
    scrub_viscous_w: float | None = None
    scrub_coulomb_w_Nm: float | None = None
    coulomb_speed_u: float | None = None
    coulomb_speed_w: float | None = None

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "tires") -> None:
        """Raise ``ValueError`` naming the field (the given ones)."""
        checks = {
            "c_lat": require_nonnegative,  # > 0 for a differential platform (resolved)
            "rolling_viscous_u": require_nonnegative,
            "rolling_coulomb_u_N": require_nonnegative,
            "scrub_viscous_w": require_nonnegative,
            "scrub_coulomb_w_Nm": require_nonnegative,
            "coulomb_speed_u": require_positive,
            "coulomb_speed_w": require_positive,
        }
        for name, check in checks.items():
            if getattr(self, name) is not None:
                check(f"{prefix}.{name}", getattr(self, name))

    def filled(self, robot: "Robot | str | None" = None) -> "TireParams":
        """A copy with every None field the robot's (``tires`` of its description)."""
        from mmvs_drake.robot.description import as_robot  # which imports this module

        tires = as_robot(robot).description.tires
        return TireParams(
            **{
                name: float(_given(getattr(self, name), getattr(tires, name)))
                for name in _field_names(TireParams)
            }
        )
