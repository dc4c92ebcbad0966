"""The reduced (velocity-input) model of the mobile manipulator: the fast plant.

The paper's model (1)–(2) with the platform's servo dynamics of Martins et al. (2008)
and first-order velocity servos on the arm joints; no geometry, no contact
(:mod:`mmvs_drake.robot.plants` adds the camera pose and the geometry). Sized by the
robot (n arm joints), on a differential platform::

    q = [x, y, ψ, θ1 … θn]      (m, m, rad, rad …; the pose of P in W)
    v = [u, ω, θ̇1 … θ̇n]        (m/s, rad/s, rad/s …)

    ẋ = u cos ψ,  ẏ = u sin ψ,  ψ̇ = ω,  θ̇_i = v[2 + i]
    [u̇, ω̇] = martins_accel(χ, [u, ω], [u_ref, ω_ref])
    τ_i θ̈_i + θ̇_i = θ̇_ref,i

that is eq. (2), ``M̄ v̇ + C̄(v) v = v_ref`` with ``M̄ = diag(θ1, θ2, τ1 … τn)``,
``C̄(v) = blkdiag([[θ4, −θ3 ω], [θ5 ω, θ6]], Iₙ)`` and Ḡ = 0. On an omnidirectional
platform ``v = [u, v_y, ω, θ̇1 … θ̇n]`` (u, v_y in P), ``ẋ = u cos ψ − v_y sin ψ``,
``ẏ = u sin ψ + v_y cos ψ`` and the platform's accelerations are
:func:`~mmvs_drake.robot.omni.omni_accel` (docs/robots.md).

The robot's limits (:func:`~mmvs_drake.robot.limits.robot_limits`) hold as on the
multibody plant: the references are saturated at the no-load speeds, the joint rates
clamped towards the position limits (:func:`~mmvs_drake.robot.limits.joint_rate_clamp`),
no velocity grows past its no-load speed and no joint moves past a limit
(docs/paper.md#reduced-plant). :class:`SymbolicReducedRobot` evaluates the equations in
C++; the tests compare it with a numpy oracle (``tests/oracles/reduced_plant.py``).
"""

import numpy as np
from pydrake.symbolic import (
    Expression,
    MakeVectorVariable,
    cos,
    if_then_else,
    logical_and,
    logical_or,
    sin,
)
from pydrake.symbolic import abs as sym_abs
from pydrake.symbolic import max as sym_max
from pydrake.symbolic import min as sym_min
from pydrake.systems.framework import (
    Context,
    Diagram,
    DiagramBuilder,
)
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, SymbolicVectorSystem

from mmvs_drake.checks import require_size
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import RobotLimits, robot_limits
from mmvs_drake.robot.plant_params import ReducedPlantParams


class _ReducedRobotParameters:
    """The robot and true parameters of a reduced robot (``self._chi``, ``self._tau_s``)."""

    _params: ReducedPlantParams
    _robot: Robot
    _chi: np.ndarray
    _tau_s: np.ndarray

    def _take_params(self, params: ReducedPlantParams, robot: Robot) -> None:
        """Validate ``params`` (complete) for ``robot``, keep χ and τ."""
        self._robot = robot
        params.require_complete("robot.plant", robot.kind, robot.num_arm_joints)
        self._params = params
        self._chi = params.chi_vector("robot.plant", robot.kind)
        self._tau_s = params.time_constants()

    @property
    def robot(self) -> Robot:
        """The robot this plant is sized for."""
        return self._robot

    @property
    def chi(self) -> np.ndarray:
        """The plant's true platform parameters χ (6 Martins', or 11 omnidirectional; a
        copy)."""
        return self._chi.copy()

    @property
    def joint_time_constants_s(self) -> np.ndarray:
        """The joint servo time constants τ (n,), s (a copy)."""
        return self._tau_s.copy()


def _set_reduced_state(
    system, robot: Robot, name: str, context: Context, q: np.ndarray, v: np.ndarray
) -> None:
    """Set the continuous state ``[q, v]`` of ``system`` in its own or a root context."""
    q = require_size(f"{name}.set_state q", q, robot.num_q)
    v = require_size(f"{name}.set_state v", v, robot.num_v)
    system.GetMyMutableContextFromRoot(context).SetContinuousState(np.concatenate([q, v]))


# --------------------------------------------------------------------------------------------
# The same equations, evaluated in C++
# --------------------------------------------------------------------------------------------


def _clip(value, lower, upper):
    """``np.clip`` of a symbolic value: ``min(max(value, lower), upper)``."""
    return sym_min(sym_max(value, lower), upper)


def _symbolic_platform_pose_rates(x, nq: int, p: int) -> list:
    """[ẋ, ẏ, ψ̇] of P in W: the unicycle's (p = 2) or the holonomic base's (p = 3)."""
    c, s, u = cos(x[2]), sin(x[2]), x[nq]
    if p == 2:
        return [u * c, u * s, Expression(x[nq + 1])]
    v_y = x[nq + 1]
    return [u * c - v_y * s, u * s + v_y * c, Expression(x[nq + 2])]


def _symbolic_platform_accel(chi, v, r) -> list:
    """The platform's accelerations as expressions: :func:`martins_accel` (6 parameters)
    or :func:`mmvs_drake.robot.omni.omni_accel` (11), in the same closed forms."""
    c = [float(k) for k in chi]
    if len(c) == 6:
        t1, t2, t3, t4, t5, t6 = c
        u, w = v
        return [
            (t3 / t1) * w**2 - (t4 / t1) * u + r[0] / t1,
            -(t5 / t2) * u * w - (t6 / t2) * w + r[1] / t2,
        ]
    u, v_y, w = v
    # rhs = r − C̄(v) v with C̄ of omni_coriolis_matrix, then M̄⁻¹ as omni_accel solves it.
    rhs = [
        r[0] - (c[8] * u - c[3] * w * v_y - c[5] * w * w),
        r[1] - (c[4] * w * u + c[9] * v_y),
        r[2] - (c[7] * w * u + c[10] * w),
    ]
    det = c[1] * c[2] - c[6] * c[7]
    return [
        rhs[0] / c[0],
        (c[2] * rhs[1] - c[6] * rhs[2]) / det,
        (c[1] * rhs[2] - c[7] * rhs[1]) / det,
    ]


def symbolic_reduced_dynamics(
    chi: np.ndarray, tau_s: np.ndarray, limits: RobotLimits, gain: float
) -> tuple[np.ndarray, np.ndarray, list[Expression]]:
    """The bounded dynamics of the reduced plant (module docstring) as symbolic expressions.

    The references saturated at the no-load speeds (``min(max(·))``) and the joint
    rates clamped as :func:`~mmvs_drake.robot.limits.joint_rate_clamp`; the platform's
    accelerations of :func:`~mmvs_drake.robot.martins.martins_accel` (or
    :func:`~mmvs_drake.robot.omni.omni_accel`) and the joints' first-order servos; a
    velocity at its no-load speed that does not grow further and a joint at a position
    limit that does not move past it (``if_then_else``).

    Parameters
    ----------
    chi : (6,) Martins' θ1 … θ6, or (11,) the omnidirectional model's χ.
    tau_s : (n,) joint time constants (s).
    limits : the robot's limits; gain : k (1/s) of the joint-limit clamp.

    Returns
    -------
    (x, v_ref, xdot): the state variables (num_q + num_v), the input variables (num_v)
    and the num_q + num_v expressions of ẋ (units of the state per second).
    """
    n = len(tau_s)
    p = 3 if len(chi) == 11 else 2
    nq, nv = 3 + n, p + n
    x = MakeVectorVariable(nq + nv, "x")
    v_ref = MakeVectorVariable(nv, "v_ref")
    speed, lower, upper = limits.no_load_speed, limits.joint_lower_rad, limits.joint_upper_rad
    r = [_clip(v_ref[i], -speed[i], speed[i]) for i in range(nv)]
    theta, rates = x[3:nq], x[nq + p :]
    for j in range(n):
        r[p + j] = _clip(r[p + j], gain * (lower[j] - theta[j]), gain * (upper[j] - theta[j]))
    xdot = _symbolic_platform_pose_rates(x, nq, p) + [Expression(d) for d in rates]
    xdot += _symbolic_platform_accel(chi, x[nq : nq + p], r[:p])
    xdot += [(r[p + j] - rates[j]) / float(tau_s[j]) for j in range(n)]
    for i in range(nv):
        v = x[nq + i]
        outward = logical_and(sym_abs(v) >= speed[i], xdot[nq + i] * v > 0)
        xdot[nq + i] = if_then_else(outward, 0.0, xdot[nq + i])
    for j in range(n):
        past = logical_or(
            logical_and(theta[j] >= upper[j], xdot[3 + j] > 0),
            logical_and(theta[j] <= lower[j], xdot[3 + j] < 0),
        )
        xdot[3 + j] = if_then_else(past, 0.0, xdot[3 + j])
    return x, v_ref, xdot


class SymbolicReducedRobot(_ReducedRobotParameters, Diagram):
    """The reduced mobile-manipulator plant (continuous, num_q + num_v states), sized
    for ``robot``; ``params`` are complete.

    Ports
    -----
    input ``v_ref`` (num_v): servo references ``[u_ref, ω_ref, θ̇1_ref … θ̇n_ref]``
    (m/s, rad/s; ``[u_ref, v_y_ref, ω_ref, …]`` omnidirectional).
    output ``q`` (num_q): ``[x, y, ψ, θ1 … θn]`` (pose of P in W; joint angles).
    output ``v`` (num_v): ``[u, ω, θ̇1 … θ̇n]`` (``[u, v_y, ω, …]`` omnidirectional).
    output ``state`` (num_q + num_v): ``[q, v]``.
    output ``overloaded`` (1): always 0.0 (a velocity-input model has no efforts
    to saturate; the multibody drive's port of the same name is the real one).

    The robot's limits hold (module docstring); no output depends on the input. A
    ``SymbolicVectorSystem`` of :func:`symbolic_reduced_dynamics`, a ``Demultiplexer``
    into ``q`` and ``v`` and a constant ``overloaded``. A non-finite ``v_ref`` is not
    refused here (the compensator that drives it refuses non-finite inputs, clips its
    output).
    """

    def __init__(self, params: ReducedPlantParams, robot: Robot):
        super().__init__()
        self._take_params(params, robot)
        x, v_ref, xdot = symbolic_reduced_dynamics(
            self._chi,
            self._tau_s,
            robot_limits(self._robot),
            float(self._params.joint_limit_gain),
        )
        builder = DiagramBuilder()
        self._dynamics = builder.AddNamedSystem(
            "dynamics", SymbolicVectorSystem(state=x, input=v_ref, dynamics=xdot, output=x)
        )
        split = builder.AddNamedSystem(
            "split", Demultiplexer([self._robot.num_q, self._robot.num_v])
        )
        builder.Connect(self._dynamics.get_output_port(), split.get_input_port())
        overloaded = builder.AddNamedSystem("overloaded", ConstantVectorSource([0.0]))
        builder.ExportInput(self._dynamics.get_input_port(), "v_ref")
        builder.ExportOutput(split.get_output_port(0), "q")
        builder.ExportOutput(split.get_output_port(1), "v")
        builder.ExportOutput(self._dynamics.get_output_port(), "state")
        builder.ExportOutput(overloaded.get_output_port(), "overloaded")
        builder.BuildInto(self)

    def set_state(self, context: Context, q: np.ndarray, v: np.ndarray) -> None:
        """Set ``q`` (num_q) and ``v`` (num_v) in this system's context or a root context."""
        _set_reduced_state(self._dynamics, self._robot, "SymbolicReducedRobot", context, q, v)
