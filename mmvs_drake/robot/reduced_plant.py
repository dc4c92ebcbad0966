"""Reduced (velocity-input) model of the mobile manipulator as a Drake LeafSystem.

The fast plant of the toolkit: the paper's model (1)-(2) with the platform's
servo dynamics of Martins et al. (2008) and first-order velocity servos on the
arm joints, no geometry, no contact. State and orders follow
``docs/architecture.md``::

    q = [x, y, ψ, θ1, θ2, θ3]      (m, m, rad, rad, rad, rad)
    v = [u, ω, θ̇1, θ̇2, θ̇3]        (m/s, rad/s, rad/s, rad/s, rad/s)

    ẋ = u cos ψ,  ẏ = u sin ψ,  ψ̇ = ω,  θ̇_i = v[2 + i]        (unicycle, P in W)
    [u̇, ω̇] = martins_accel(χ, [u, ω], [u_ref, ω_ref])           (platform servos)
    τ_i θ̈_i + θ̇_i = θ̇_ref,i                                       (joint servos)

``(x, y, ψ)`` is the pose of the platform frame P in the world W (its origin on
the floor, ψ the yaw about +z). Written as eq. (2), ``M̄ v̇ + C̄(v) v = v_ref``
with ``M̄ = diag(θ1, θ2, τ1, τ2, τ3)`` and ``C̄(v) = blkdiag([[θ4, −θ3 ω],
[θ5 ω, θ6]], I₃)``; Ḡ = 0 (planar platform, servoed joints).

The robot's limits (:func:`~mmvs_drake.robot.limits.robot_limits`) hold as on
the multibody robot (:func:`bounded_references`, :func:`bounded_derivatives`):
the references are saturated at the channels' no-load speeds (1.05 × the
velocity limits) and the joint rates clamped towards the position limits
(:func:`~mmvs_drake.robot.limits.joint_rate_clamp`); a velocity state at its
no-load speed does not grow further (the Martins platform's steady speed is
``u_ref/θ4``, above u_ref when θ4 < 1), and a joint at a position limit does not
move past it.

Two implementations of the same equations: :class:`ReducedRobot`, a Python
``LeafSystem`` over the numpy functions (the reference, which also refuses a
non-finite ``v_ref``), and :class:`SymbolicReducedRobot`, the Diagram the
experiments use, whose derivatives are the same equations as symbolic
expressions (:func:`symbolic_reduced_dynamics`) evaluated in C++ by
``SymbolicVectorSystem``: the error-controlled integrator calls them ~40,000
times per minute of simulation, about 4 µs each instead of 29 µs.

The geometry (camera pose, collision) is added around this system by
``mmvs_drake.robot.plants``.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time.

from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
import yaml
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
    BasicVector,
    Context,
    ContinuousStateIndex,
    Diagram,
    DiagramBuilder,
    LeafSystem,
)
from pydrake.systems.primitives import ConstantVectorSource, Demultiplexer, SymbolicVectorSystem

from mmvs_drake.checks import require_positive, require_size
from mmvs_drake.robot.dimensions import NUM_Q, NUM_V
from mmvs_drake.robot.limits import RobotLimits, joint_rate_clamp, robot_limits
from mmvs_drake.robot.martins import CHI_P3DX_WITHOUT_LASER, martins_accel, validate_chi
from mmvs_drake.robot.models import resolve_url

NUM_STATES = NUM_Q + NUM_V


@dataclass
class ReducedPlantParams:
    """Parameters of :class:`ReducedRobot`.

    Attributes
    ----------
    chi : list[float]
        Martins parameters θ1 … θ6 of the platform (see
        ``mmvs_drake.robot.martins``). Default: the published Pioneer 3DX
        without laser set, the heaviest published Pioneer (largest θ1), used as
        a stand-in for the paper's Pioneer 3AT carrying the arm, for which no
        set is published. Ignored when ``chi_file`` is set.
    joint_time_constants_s : list[float]
        Time constants τ_i (s) of the first-order joint velocity servos
        ``τ_i θ̈_i + θ̇_i = θ̇_ref,i``, joints θ1, θ2, θ3. Default 0.1 s each
        (chosen, not published: a servo several times faster than the
        platform's θ1/θ4 ≈ 0.56 s and than the 30 Hz control period's effect).
    chi_file : str
        Optional YAML file holding χ: a ``package://mmvs_drake_models/<file>``
        URL, e.g. the identification result
        ``package://mmvs_drake_models/mobile_manipulator_chi.yaml`` (found
        wherever the package is installed), or a path, absolute or relative to
        the current directory. Format: a mapping with key ``chi: [θ1, …, θ6]``
        and any other (metadata) keys. Empty string: not set.
    joint_limit_gain : float
        k (1/s) of :func:`~mmvs_drake.robot.limits.joint_rate_clamp`. Default
        2.5 = 1/(4τ) at τ = 0.1 s: the approach to a position limit is
        critically damped, and at |θ̇_ref| ≤ 1 rad/s the clamp acts within 0.4 rad.
    """

    chi: list[float] = field(default_factory=lambda: [float(c) for c in CHI_P3DX_WITHOUT_LASER])
    joint_time_constants_s: list[float] = field(default_factory=lambda: [0.1, 0.1, 0.1])
    chi_file: str = ""
    joint_limit_gain: float = 2.5

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "reduced_plant") -> None:
        """Raise ``ValueError`` (or ``FileNotFoundError`` for ``chi_file``) naming the field."""
        tau = require_size(f"{prefix}.joint_time_constants_s", self.joint_time_constants_s, 3)
        if np.any(tau <= 0):
            raise ValueError(
                f"{prefix}.joint_time_constants_s must all be > 0 (s), got {list(tau)}"
            )
        require_positive(f"{prefix}.joint_limit_gain", self.joint_limit_gain)
        if self.chi_file:
            self.chi_vector(prefix)
        else:
            validate_chi(f"{prefix}.chi", self.chi)

    def chi_vector(self, prefix: str = "reduced_plant") -> np.ndarray:
        """The effective χ (6,): read from ``chi_file`` when set, else ``chi``."""
        if not self.chi_file:
            return validate_chi(f"{prefix}.chi", self.chi)
        return load_chi_file(self.chi_file, name=f"{prefix}.chi_file")


def load_chi_file(path: str | Path, name: str = "chi_file") -> np.ndarray:
    """Read χ (6,) from a YAML file holding a mapping with key ``chi``.

    ``path`` is a ``package://mmvs_drake_models/<file>`` URL (resolved with
    :func:`mmvs_drake.robot.models.package_map`, as Drake's parser resolves the
    models) or a path, absolute or relative to the current directory.

    Raises
    ------
    FileNotFoundError
        If the file does not exist (the message names ``name`` and the path).
    ValueError
        If the file is not a mapping with a valid ``chi`` entry, or a
        ``package://`` URL names another package.
    """
    if str(path).startswith("package://"):
        try:
            p = resolve_url(str(path))
        except (FileNotFoundError, ValueError) as error:
            raise type(error)(f"{name}: {error}") from None
    else:
        p = Path(path).expanduser()
        if not p.is_file():
            raise FileNotFoundError(
                f"{name}: no such file {str(path)!r} (resolved to {p.resolve()})"
            )
    with p.open(encoding="utf-8") as stream:
        data = yaml.safe_load(stream)
    if not isinstance(data, dict) or "chi" not in data:
        raise ValueError(f"{name}: {str(path)!r} must be a YAML mapping with a key 'chi'")
    return validate_chi(f"{name} {str(path)!r}: chi", data["chi"])


def reduced_plant_derivatives(
    chi: np.ndarray, tau_s: np.ndarray, x: np.ndarray, v_ref: np.ndarray
) -> np.ndarray:
    """Time derivative of the state ``x = [q (6), v (5)]`` of the reduced model.

    Parameters
    ----------
    chi : (6,) Martins parameters θ1 … θ6.
    tau_s : (3,) joint servo time constants (s).
    x : (11,) state ``[x, y, ψ, θ1, θ2, θ3, u, ω, θ̇1, θ̇2, θ̇3]``.
    v_ref : (5,) servo references ``[u_ref, ω_ref, θ̇1_ref, θ̇2_ref, θ̇3_ref]``.

    Returns
    -------
    (11,) ``[q̇ (6), v̇ (5)]``.
    """
    psi = x[2]
    u = x[6]
    xdot = np.empty(NUM_STATES)
    xdot[0] = u * np.cos(psi)
    xdot[1] = u * np.sin(psi)
    xdot[2:6] = x[7:11]
    xdot[6:8] = martins_accel(chi, x[6:8], v_ref[0:2])
    xdot[8:11] = (v_ref[2:5] - x[8:11]) / tau_s
    return xdot


def bounded_references(
    x: np.ndarray, v_ref: np.ndarray, limits: RobotLimits, gain: float
) -> np.ndarray:
    """The references (5) the reduced robot's servos follow.

    ``v_ref`` saturated at ``±limits.no_load_speed`` (m/s, rad/s), then the
    joint rates clamped towards the position limits by
    :func:`~mmvs_drake.robot.limits.joint_rate_clamp` with ``gain`` (1/s), at
    the joint angles ``x[3:6]`` (rad) of the state ``x`` (11).
    """
    r = np.clip(v_ref, -limits.no_load_speed, limits.no_load_speed)
    r[2:] = joint_rate_clamp(x[3:6], r[2:], limits.joint_lower_rad, limits.joint_upper_rad, gain)
    return r


def bounded_derivatives(x: np.ndarray, xdot: np.ndarray, limits: RobotLimits) -> np.ndarray:
    """``xdot`` (11) with the robot's state limits held.

    A velocity at or beyond its no-load speed (``|v_i| ≥ limits.no_load_speed``)
    does not grow further (``v̇_i = 0`` if ``v̇_i v_i > 0``), and a joint at or
    past a position limit does not move further out (``θ̇_i`` of ``q̇`` set to 0
    if it points out).
    """
    out = np.array(xdot, dtype=float)
    v = x[NUM_Q:]
    outward = (np.abs(v) >= limits.no_load_speed) & (out[NUM_Q:] * v > 0)
    out[NUM_Q:][outward] = 0.0
    theta = x[3:6]
    past = ((theta >= limits.joint_upper_rad) & (out[3:6] > 0)) | (
        (theta <= limits.joint_lower_rad) & (out[3:6] < 0)
    )
    out[3:6][past] = 0.0
    return out


class _ReducedRobotParameters:
    """The true parameters of a reduced robot (``self._chi``, ``self._tau_s``), as copies."""

    _params: ReducedPlantParams
    _chi: np.ndarray
    _tau_s: np.ndarray

    def _take_params(self, params: ReducedPlantParams | None) -> None:
        """Validate ``params`` (default: :class:`ReducedPlantParams`) and keep χ and τ."""
        self._params = params if params is not None else ReducedPlantParams()
        self._params.validate()
        self._chi = self._params.chi_vector()
        self._tau_s = np.asarray(self._params.joint_time_constants_s, dtype=float)

    @property
    def chi(self) -> np.ndarray:
        """The plant's true Martins parameters χ (6,) (a copy)."""
        return self._chi.copy()

    @property
    def joint_time_constants_s(self) -> np.ndarray:
        """The joint servo time constants τ (3,), s (a copy)."""
        return self._tau_s.copy()


def _set_reduced_state(system, name: str, context: Context, q: np.ndarray, v: np.ndarray) -> None:
    """Set the continuous state ``[q (6), v (5)]`` of ``system`` in its own or a root context."""
    q = require_size(f"{name}.set_state q", q, NUM_Q)
    v = require_size(f"{name}.set_state v", v, NUM_V)
    system.GetMyMutableContextFromRoot(context).SetContinuousState(np.concatenate([q, v]))


class ReducedRobot(_ReducedRobotParameters, LeafSystem):
    """The reduced mobile-manipulator plant (continuous, 11 states).

    Ports
    -----
    input ``v_ref`` (5): servo references ``[u_ref, ω_ref, θ̇1_ref, θ̇2_ref,
    θ̇3_ref]`` (m/s, rad/s).
    output ``q`` (6): ``[x, y, ψ, θ1, θ2, θ3]`` (pose of P in W; joint angles).
    output ``v`` (5): ``[u, ω, θ̇1, θ̇2, θ̇3]``.
    output ``state`` (11): ``[q, v]``.
    output ``overloaded`` (1): always 0.0 (a velocity-input model has no efforts
    to saturate; the multibody drive's port of the same name is the real one).

    The robot's limits hold (:func:`bounded_references`,
    :func:`bounded_derivatives`). No output depends on the input (no direct
    feedthrough).
    """

    def __init__(self, params: ReducedPlantParams | None = None):
        super().__init__()
        self._take_params(params)
        self._limits = robot_limits()
        self._gain = float(self._params.joint_limit_gain)

        self._v_ref_port = self.DeclareVectorInputPort("v_ref", NUM_V)
        self.DeclareContinuousState(NUM_STATES)
        xc = {self.xc_ticket()}
        self.DeclareVectorOutputPort("q", NUM_Q, self._calc_q, prerequisites_of_calc=xc)
        self.DeclareVectorOutputPort("v", NUM_V, self._calc_v, prerequisites_of_calc=xc)
        self.DeclareStateOutputPort("state", ContinuousStateIndex(0))
        self.DeclareVectorOutputPort(
            "overloaded", 1, self._calc_overloaded, prerequisites_of_calc={self.nothing_ticket()}
        )

    def set_state(self, context: Context, q: np.ndarray, v: np.ndarray) -> None:
        """Set ``q`` (6) and ``v`` (5) in this system's context or in a root (diagram) context."""
        _set_reduced_state(self, "ReducedRobot", context, q, v)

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
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[:NUM_Q])

    def _calc_v(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(context.get_continuous_state_vector().CopyToVector()[NUM_Q:])


# --------------------------------------------------------------------------------------------
# The same equations, evaluated in C++
# --------------------------------------------------------------------------------------------


def _clip(value, lower, upper):
    """``np.clip`` of a symbolic value: ``min(max(value, lower), upper)``."""
    return sym_min(sym_max(value, lower), upper)


def symbolic_reduced_dynamics(
    chi: np.ndarray, tau_s: np.ndarray, limits: RobotLimits, gain: float
) -> tuple[np.ndarray, np.ndarray, list[Expression]]:
    """The bounded dynamics of :class:`ReducedRobot` as symbolic expressions.

    The same equations as :func:`bounded_references`,
    :func:`reduced_plant_derivatives` and :func:`bounded_derivatives`
    (``np.clip(a, lo, hi)`` is ``min(max(a, lo), hi)``, the "does not grow
    further" rules are ``if_then_else``).

    Parameters
    ----------
    chi : (6,) Martins parameters θ1 … θ6; tau_s : (3,) joint time constants (s).
    limits : the robot's limits; gain : k (1/s) of the joint-limit clamp.

    Returns
    -------
    (x, v_ref, xdot): the state variables (11), the input variables (5) and
    the 11 expressions of ẋ (units of the state per second).
    """
    x = MakeVectorVariable(NUM_STATES, "x")
    v_ref = MakeVectorVariable(NUM_V, "v_ref")
    speed, lower, upper = limits.no_load_speed, limits.joint_lower_rad, limits.joint_upper_rad
    r = [_clip(v_ref[i], -speed[i], speed[i]) for i in range(NUM_V)]
    theta, rates = x[3:6], x[8:11]
    for j in range(3):
        r[2 + j] = _clip(r[2 + j], gain * (lower[j] - theta[j]), gain * (upper[j] - theta[j]))
    t1, t2, t3, t4, t5, t6 = (float(c) for c in chi)
    u, w = x[6], x[7]
    xdot = [u * cos(x[2]), u * sin(x[2]), Expression(w), *(Expression(d) for d in rates)]
    xdot += [
        (t3 / t1) * w**2 - (t4 / t1) * u + r[0] / t1,
        -(t5 / t2) * u * w - (t6 / t2) * w + r[1] / t2,
    ]
    xdot += [(r[2 + j] - rates[j]) / float(tau_s[j]) for j in range(3)]
    for i in range(NUM_V):
        v = x[NUM_Q + i]
        outward = logical_and(sym_abs(v) >= speed[i], xdot[NUM_Q + i] * v > 0)
        xdot[NUM_Q + i] = if_then_else(outward, 0.0, xdot[NUM_Q + i])
    for j in range(3):
        past = logical_or(
            logical_and(theta[j] >= upper[j], xdot[3 + j] > 0),
            logical_and(theta[j] <= lower[j], xdot[3 + j] < 0),
        )
        xdot[3 + j] = if_then_else(past, 0.0, xdot[3 + j])
    return x, v_ref, xdot


class SymbolicReducedRobot(_ReducedRobotParameters, Diagram):
    """:class:`ReducedRobot` with its derivatives evaluated in C++ (same ports and methods).

    A ``SymbolicVectorSystem`` of :func:`symbolic_reduced_dynamics` (output:
    the state), a ``Demultiplexer`` into ``q`` and ``v`` and a constant
    ``overloaded`` = 0.0. A non-finite ``v_ref`` is not refused here (the
    compensator that drives it refuses non-finite inputs and clips its output).
    """

    def __init__(self, params: ReducedPlantParams | None = None):
        super().__init__()
        self._take_params(params)
        x, v_ref, xdot = symbolic_reduced_dynamics(
            self._chi, self._tau_s, robot_limits(), float(self._params.joint_limit_gain)
        )
        builder = DiagramBuilder()
        self._dynamics = builder.AddNamedSystem(
            "dynamics", SymbolicVectorSystem(state=x, input=v_ref, dynamics=xdot, output=x)
        )
        split = builder.AddNamedSystem("split", Demultiplexer([NUM_Q, NUM_V]))
        builder.Connect(self._dynamics.get_output_port(), split.get_input_port())
        overloaded = builder.AddNamedSystem("overloaded", ConstantVectorSource([0.0]))
        builder.ExportInput(self._dynamics.get_input_port(), "v_ref")
        builder.ExportOutput(split.get_output_port(0), "q")
        builder.ExportOutput(split.get_output_port(1), "v")
        builder.ExportOutput(self._dynamics.get_output_port(), "state")
        builder.ExportOutput(overloaded.get_output_port(), "overloaded")
        builder.BuildInto(self)

    def set_state(self, context: Context, q: np.ndarray, v: np.ndarray) -> None:
        """Set ``q`` (6) and ``v`` (5) in this system's context or in a root (diagram) context."""
        _set_reduced_state(self._dynamics, "SymbolicReducedRobot", context, q, v)
