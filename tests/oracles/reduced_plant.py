"""The reduced plant in numpy: the oracle of ``reduced_plant.SymbolicReducedRobot``.

:func:`reduced_plant_derivatives`, :func:`bounded_references` and
:func:`bounded_derivatives` write the equations of ``reduced_plant``'s module docstring
with numpy; :class:`ReducedRobot` is a Python ``LeafSystem`` over them with the
symbolic plant's ports, which also refuses a non-finite ``v_ref``.
"""

import numpy as np
from pydrake.systems.framework import BasicVector, Context, ContinuousStateIndex, LeafSystem

from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import RobotLimits, joint_rate_clamp, robot_limits
from mmvs_drake.robot.martins import martins_accel
from mmvs_drake.robot.plant_params import ReducedPlantParams
from mmvs_drake.robot.reduced_plant import _ReducedRobotParameters, _set_reduced_state


def reduced_plant_derivatives(
    chi: np.ndarray, tau_s: np.ndarray, x: np.ndarray, v_ref: np.ndarray
) -> np.ndarray:
    """Time derivative of the state ``x = [q (3 + n), v (p + n)]`` of the reduced model.

    The platform is told by the size of χ: 6 Martins parameters, a differential
    platform (p = 2, v = [u, ω, θ̇…]); 11, the omnidirectional model of
    :mod:`mmvs_drake.robot.omni` (p = 3, v = [u, v_y, ω, θ̇…], u and v_y in P).

    Parameters
    ----------
    chi : (6,) Martins parameters θ1 … θ6, or (11,) the omnidirectional model's.
    tau_s : (n,) joint servo time constants (s).
    x : (3 + n + p + n,) state ``[x, y, ψ, θ1 … θn, v_platform, θ̇1 … θ̇n]``.
    v_ref : (p + n,) servo references ``[v_platform_ref, θ̇1_ref … θ̇n_ref]``.

    Returns
    -------
    ``[q̇, v̇]``, the size of ``x``.
    """
    n = len(tau_s)
    nq = 3 + n
    p = 3 if len(chi) == 11 else 2
    c, s = np.cos(x[2]), np.sin(x[2])
    u = x[nq]
    lateral = x[nq + 1] if p == 3 else 0.0
    xdot = np.empty(nq + p + n)
    xdot[0] = u * c - lateral * s
    xdot[1] = u * s + lateral * c
    xdot[2] = x[nq + p - 1]  # ω
    xdot[3:nq] = x[nq + p :]
    if p == 3:
        from mmvs_drake.robot.omni import omni_accel

        xdot[nq : nq + 3] = omni_accel(chi, x[nq : nq + 3], v_ref[0:3])
    else:
        xdot[nq : nq + 2] = martins_accel(chi, x[nq : nq + 2], v_ref[0:2])
    xdot[nq + p :] = (v_ref[p:] - x[nq + p :]) / tau_s
    return xdot


def bounded_references(
    x: np.ndarray, v_ref: np.ndarray, limits: RobotLimits, gain: float
) -> np.ndarray:
    """The references (2 + n) the reduced robot's servos follow.

    ``v_ref`` saturated at ``±limits.no_load_speed`` (m/s, rad/s), then the
    joint rates clamped towards the position limits by
    :func:`~mmvs_drake.robot.limits.joint_rate_clamp` with ``gain`` (1/s), at
    the joint angles ``θ`` (rad) of the state ``x`` (5 + 2n).
    """
    n = len(limits.joint_lower_rad)
    p = len(limits.platform_effort)
    r = np.clip(v_ref, -limits.no_load_speed, limits.no_load_speed)
    r[p:] = joint_rate_clamp(
        x[3 : 3 + n], r[p:], limits.joint_lower_rad, limits.joint_upper_rad, gain
    )
    return r


def bounded_derivatives(x: np.ndarray, xdot: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """``xdot`` (5 + 2n) with the robot's state limits held.

    A velocity at or beyond its no-load speed (``|v_i| ≥ limits.no_load_speed``)
    does not grow further (``v̇_i = 0`` if ``v̇_i v_i > 0``), and a joint at or
    past a position limit does not move further out (``θ̇_i`` of ``q̇`` set to 0
    if it points out).
    """
    n = len(limits.joint_lower_rad)
    nq = 3 + n
    out = np.array(xdot, dtype=float)
    v = x[nq:]
    outward = (np.abs(v) >= limits.no_load_speed) & (out[nq:] * v > 0)
    out[nq:][outward] = 0.0
    theta = x[3:nq]
    past = ((theta >= limits.joint_upper_rad) & (out[3:nq] > 0)) | (
        (theta <= limits.joint_lower_rad) & (out[3:nq] < 0)
    )
    out[3:nq][past] = 0.0
    return out


class ReducedRobot(_ReducedRobotParameters, LeafSystem):
    """The reduced mobile-manipulator plant (continuous, num_q + num_v = 5 + 2n states).

    Sized for ``robot`` (default: the default robot; a differential one).

    Ports
    -----
    input ``v_ref`` (2 + n): servo references ``[u_ref, ω_ref, θ̇1_ref … θ̇n_ref]``
    (m/s, rad/s).
    output ``q`` (3 + n): ``[x, y, ψ, θ1 … θn]`` (pose of P in W; joint angles).
    output ``v`` (2 + n): ``[u, ω, θ̇1 … θ̇n]``.
    output ``state`` (5 + 2n): ``[q, v]``.
    output ``overloaded`` (1): always 0.0 (a velocity-input model has no efforts
    to saturate; the multibody drive's port of the same name is the real one).

    The robot's limits hold (:func:`bounded_references`,
    :func:`bounded_derivatives`). No output depends on the input (no direct
    feedthrough).
    """

    def __init__(self, params: ReducedPlantParams, robot: Robot):
        super().__init__()
        self._take_params(params, robot)
        self._limits = robot_limits(self._robot)
        self._gain = float(self._params.joint_limit_gain)
        nq, nv = self._robot.num_q, self._robot.num_v
        self._nq = nq

        self._v_ref_port = self.DeclareVectorInputPort("v_ref", nv)
        self.DeclareContinuousState(nq + nv)
        xc = {self.xc_ticket()}
        self.DeclareVectorOutputPort("q", nq, self._calc_q, prerequisites_of_calc=xc)
        self.DeclareVectorOutputPort("v", nv, self._calc_v, prerequisites_of_calc=xc)
        self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
        self.DeclareVectorOutputPort(
            "overloaded", 1, self._calc_overloaded, prerequisites_of_calc={self.nothing_ticket()}
        )

    def set_state(self, context: Context, q: np.ndarray, v: np.ndarray) -> None:
        """Set ``q`` (num_q) and ``v`` (num_v) in this system's context or a root context."""
        _set_reduced_state(self, self._robot, "ReducedRobot", context, q, v)

    def DoCalcTimeDerivatives(self, context: Context, derivatives) -> None:
        v_ref = self._v_ref_port.Eval(context)
        if not np.all(np.isfinite(v_ref)):
            raise ValueError(f"ReducedRobot: input v_ref must be finite, got {list(v_ref)}")
        x = context.get_continuous_state_vector().CopyToVector()
        r = bounded_references(x, v_ref, self._limits, self._gain)
        xdot = reduced_plant_derivatives(self._chi, self._tau_s, x, r)
        derivatives.get_mutable_vector().SetFromVector(bounded_derivatives(x, xdot, self._limits))

    def _calc_overloaded(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, 0.0)

    def _calc_q(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[: self._nq])

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[self._nq :])
