"""Adaptive dynamic compensation, eqs. (16)-(18) and (24) of the paper.

The compensator takes the kinematic controller's command ``v_c`` and the measured
velocity ``v`` (num_v each: ``[u, ω, θ̇1 … θ̇n]``, or ``[u, v_y, ω, θ̇1 … θ̇n]`` on an
omnidirectional base; m/s, rad/s) and sends the servo references::

    ṽ     = v_c − v                                             (velocity error)
    σ     = v̇_c + L_v tanh(L_v⁻¹ K_v ṽ)                         (17)
    v_ref = M̂ σ + Ĉ(v) v_c = Φ(v, σ, v_c) χ̂                     (16), (18)
    dχ̂/dt = γ⁻¹ Φᵀ H ṽ − γ⁻¹ Γ χ̂                              (24)

with the Lyapunov function V = ½ ṽᵀ H M̄ ṽ + ½ χ̃ᵀ γ χ̃ of eq. (22)
(docs/paper.md#compensator-lyapunov). Φ depends on v, σ and v_c only: no ``q`` input.

``adaptation``: ``"platform"`` (the paper's experiments) compensates the platform's
channels, ``[u, ω]`` with Martins' regressor (:mod:`mmvs_drake.robot.martins`,
χ = [θ1 … θ6], l = 6) or ``[u, v_y, ω]`` with the omnidirectional model's
(:mod:`mmvs_drake.robot.omni`, l = 11), and passes ``v_c`` to the arm unchanged;
``"full"`` adds each arm joint as the servo ``a_i θ̈_i + b_i θ̇_i = θ̇_ref,i``
(χ = [χ_platform, a_1, b_1, …, a_n, b_n]). H, K_v, L_v have one entry per compensated
channel; γ⁻¹, Γ, χ̂(0) and the box one per parameter. ``mode``: ``"adaptive"`` (the law
above), ``"fixed"`` (``v_ref = Φ χ̂(0)``, no update), ``"none"`` (``v_ref = v_c``).

At each sample t_k, T = 1/rate_hz (docs/paper.md#compensator-discretization):

1. the law's signals: ``discretization="zoh"`` takes ``v_c,k``, ``v_k`` and
   ``v̇_c ≈ D_k = (v_c,k − v_c,k−1)/T`` (``D_0 = 0``); ``"midpoint"`` takes them at
   t_k + T/2: ``v̇_c ≈ 2 D_k − D_{k−1}``, ``v_c,k + ½ T D_k``, ``v_k + ½ T σ_k``;
2. ``ṽ``, ``σ`` (17) and ``Φ`` (18) from those signals;
3. ``χ̂_{k+1} = χ̂_k + T (γ⁻¹ Φᵀ H ṽ − γ⁻¹ Γ χ̂_k)``, clipped to ``[chi_min, chi_max]``
   (ṽ through the dead zone, when given);
4. ``v_ref,k = Φ χ̂_{k+1}`` (the updated estimate), held until t_{k+1}.

With ``reference_filter_s = τ_f > 0`` the block tracks the filtered command v_f, computed
exactly at each sample, with its derivative v̇_f in place of ``D_k``
(docs/paper.md#compensator-reference-filter, :func:`reference_filter_step`):
``reference_filter_order`` 1, ``v_f = v_c/(τ_f s + 1)`` with ``v̇_f = (v_c − v_f)/τ_f``;
2, ``v_f = v_c/(τ_f s + 1)²``, whose v̇_f is a state of the filter (it does not carry
v_c's steps, docs/paper.md#compensator-smooth-derivative).

With ``dead_zone_width`` δ (one per compensated channel) the update (24) takes
``ṽ − clip(ṽ, −δ, δ)`` in place of ṽ (:func:`dead_zone`): an error the camera's noise can
explain teaches χ̂ nothing (docs/paper.md#compensator-dead-zone). σ and v_ref keep ṽ.

Safety (docs/paper.md#compensator-safety): v_ref stays within ``±velocity_limits`` and
moves by at most ``acceleration_limits·T`` per sample; a compensated channel whose
unclipped ``Φ χ̂_{k+1}`` is beyond its limit keeps its parameters at χ̂_k
(:func:`parameter_channels`); while the input ``hold`` is 1, χ̂ and the filter freeze
and v_ref ramps to 0 at ``hold_deceleration``; after it the filter restarts from v and
``D`` from 0.

The scenarios' configuration (``platform``, ``zoh``, a reference filter, mode ``adaptive``
or ``fixed``, a differential platform) runs in floats, :func:`filtered_platform_step`,
tested equal to the general path (``fast=False``) to 1e-12. Every output is discrete
state: runs are deterministic and there is no algebraic loop with the plant.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time.

import math
from dataclasses import dataclass, field

import numpy as np
from pydrake.systems.framework import Context, DiscreteValues, LeafSystem

from mmvs_drake.checks import (
    require_in,
    require_nonnegative,
    require_nonnegative_diagonal,
    require_offset,
    require_positive,
    require_positive_diagonal,
)
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.robot.martins import martins_control_regressor

#: The compensator's modes (see the module docstring), listed once for the CLI and ablations.
MODES = ("adaptive", "fixed", "none")
ADAPTATIONS = ("platform", "full")
DISCRETIZATIONS = ("zoh", "midpoint")


def num_channels(adaptation: str, robot: Robot) -> int:
    """Number of compensated velocity channels: the platform's (2 for a differential
    drive, 3 omnidirectional; ``platform``) or all of v (``full``)."""
    require_in("adaptation", adaptation, ADAPTATIONS)
    return robot.num_platform_v if adaptation == "platform" else robot.num_v


def num_platform_parameters(robot: Robot) -> int:
    """Size of the platform's χ: 6 (Martins, differential) or the omnidirectional model's."""
    if not robot.holonomic:
        return 6
    from mmvs_drake.robot.omni import NUM_OMNI_PARAMETERS

    return NUM_OMNI_PARAMETERS


def num_parameters(adaptation: str, robot: Robot) -> int:
    """Number l of adapted parameters: the platform's (``platform``; 6 for Martins), and
    2 per arm joint more (``full``; 12 for the paper's robot)."""
    require_in("adaptation", adaptation, ADAPTATIONS)
    p = num_platform_parameters(robot)
    return p if adaptation == "platform" else p + 2 * robot.num_arm_joints


def full_chi(chi_platform, joint_time_constants_s) -> np.ndarray:
    """χ of the ``full`` adaptation for first-order joint servos.

    ``[χ_platform, a_1, b_1, …, a_n, b_n]`` with ``a_i = τ_i`` (s) and ``b_i = 1``
    (12 entries for the paper's robot).
    """
    chi_platform = np.asarray(chi_platform, dtype=float).reshape(-1)
    tau = np.asarray(joint_time_constants_s, dtype=float).reshape(-1)
    joints = np.column_stack([tau, np.ones(tau.size)]).reshape(-1)
    return np.concatenate([chi_platform, joints])


def _platform_inertias(robot: Robot) -> np.ndarray:
    """Indices in χ of the platform's inertia terms (the diagonal of its M̄)."""
    if not robot.holonomic:
        return np.array([0, 1])
    from mmvs_drake.robot.omni import OMNI_INERTIA_INDICES

    return np.asarray(OMNI_INERTIA_INDICES)


def inertia_matrix(chi: np.ndarray, adaptation: str, robot: Robot) -> np.ndarray:
    """M̄ of eq. (2) for the compensated channels, from a parameter vector χ.

    ``platform``: diag(θ1, θ2) (Martins) or the omnidirectional model's M̄; ``full``:
    followed by diag(a_1, …, a_n).
    """
    chi = np.asarray(chi, dtype=float).reshape(num_parameters(adaptation, robot))
    if robot.holonomic:  # M̄ couples v_y and ω (mmvs_drake.robot.omni.omni_mass_matrix)
        from mmvs_drake.robot.omni import omni_mass_matrix

        platform = omni_mass_matrix(chi[: num_platform_parameters(robot)])
    else:
        platform = np.diag(chi[:2])
    if adaptation == "platform":
        return platform
    joints = chi[num_platform_parameters(robot) :: 2]
    p, n = platform.shape[0], joints.size
    M = np.zeros((p + n, p + n))
    M[:p, :p], M[p:, p:] = platform, np.diag(joints)
    return M


def platform_control_regressor(robot: Robot, sigma, v, v_c) -> np.ndarray:
    """Φ of the platform's channels: Martins' (differential) or the omnidirectional
    model's (:mod:`mmvs_drake.robot.omni`)."""
    if not robot.holonomic:
        return martins_control_regressor(sigma[:2], v[:2], v_c[:2])
    from mmvs_drake.robot.omni import omni_control_regressor

    return omni_control_regressor(sigma[:3], v[:3], v_c[:3])


def control_regressor(
    sigma: np.ndarray,
    v: np.ndarray,
    v_c: np.ndarray,
    adaptation: str,
    robot: Robot,
) -> np.ndarray:
    """Regressor Φ of the control law (16)/(18): ``v_ref = Φ χ̂`` on the compensated channels.

    Parameters
    ----------
    sigma : σ of eq. (17) for the compensated channels (the platform's p = 2 or 3, or
        all of v), or all of v (only the platform's are used for ``platform``).
    v : measured velocity (≥ p entries; only the platform's are used; m/s, rad/s).
    v_c : commanded velocity, same size as ``sigma``.
    adaptation : ``"platform"`` or ``"full"``.
    robot : the robot (its platform's regressor and sizes).

    Returns
    -------
    Φ : ``platform``: the platform's (p × l_p: Martins' 2×6, the omnidirectional 3×11);
        ``full``: (num_v × (l_p + 2n)), row p+i with ``σ_{p+i}`` in column l_p+2i and
        ``θ̇_c,i`` in column l_p+1+2i.
    """
    n, p = num_channels(adaptation, robot), robot.num_platform_v
    sigma = np.asarray(sigma, dtype=float).reshape(-1)
    v = np.asarray(v, dtype=float).reshape(-1)
    v_c = np.asarray(v_c, dtype=float).reshape(-1)
    if sigma.size < n or v_c.size < n or v.size < p:
        raise ValueError(
            f"control_regressor({adaptation!r}) needs sigma and v_c with ≥ {n} entries and v "
            f"with ≥ {p}, got {sigma.size}, {v_c.size}, {v.size}"
        )
    platform = platform_control_regressor(robot, sigma, v, v_c)
    if adaptation == "platform":
        return platform
    l_p = platform.shape[1]
    phi = np.zeros((robot.num_v, num_parameters("full", robot)))
    phi[:p, :l_p] = platform
    for i in range(robot.num_arm_joints):
        phi[p + i, l_p + 2 * i] = sigma[p + i]
        phi[p + i, l_p + 1 + 2 * i] = v_c[p + i]
    return phi


def sigma_term(
    v_c_dot: np.ndarray, v_tilde: np.ndarray, K_v: np.ndarray, L_v: np.ndarray
) -> np.ndarray:
    """σ = v̇_c + L_v tanh(L_v⁻¹ K_v ṽ), eq. (17), with K_v, L_v diagonal (given as diagonals).

    Units: ``v̇_c`` in m/s², rad/s²; ``K_v`` in 1/s; ``L_v`` in the units of
    σ (the saturation of the feedback acceleration).
    """
    K_v = np.asarray(K_v, dtype=float)
    L_v = np.asarray(L_v, dtype=float)
    return np.asarray(v_c_dot, dtype=float) + L_v * np.tanh(
        K_v * np.asarray(v_tilde, dtype=float) / L_v
    )


def update_rate(
    Phi: np.ndarray,
    H: np.ndarray,
    v_tilde: np.ndarray,
    gamma_inv: np.ndarray,
    Gamma: np.ndarray,
    chi_hat: np.ndarray,
) -> np.ndarray:
    """dχ̂/dt = γ⁻¹ Φᵀ H ṽ − γ⁻¹ Γ χ̂, eq. (24); H, γ⁻¹, Γ given as diagonals."""
    gamma_inv = np.asarray(gamma_inv, dtype=float)
    return gamma_inv * (
        np.asarray(Phi, dtype=float).T @ (np.asarray(H, dtype=float) * v_tilde)
        - np.asarray(Gamma, dtype=float) * np.asarray(chi_hat, dtype=float)
    )


def dead_zone(v_tilde: np.ndarray, width: np.ndarray) -> np.ndarray:
    """The error the update (24) learns from: ``ṽ − clip(ṽ, −δ, δ)`` per channel, 0 inside
    the zone and continuous at its edges (δ ≥ 0, the units of ṽ; δ = 0: ṽ itself)."""
    v_tilde = np.asarray(v_tilde, dtype=float)
    width = np.asarray(width, dtype=float)
    return v_tilde - np.clip(v_tilde, -width, width)


REFERENCE_FILTER_ORDERS = (1, 2)


def reference_filter_step(
    v_f: np.ndarray, a_f: np.ndarray, v_c: np.ndarray, rate_hz: float, tau: float, order: int
) -> tuple[np.ndarray, np.ndarray]:
    """The reference filter's state ``(v_f, a_f)`` one sample (T = 1/rate_hz) later with
    ``v_c`` held: the exact response of ``v_c/(τ s + 1)`` (order 1; ``a_f`` is not a state
    and comes back as given) or of ``v_c/(τ s + 1)²`` (order 2; ``a_f = v̇_f``), per entry.
    With λ = 1/τ, e = v_f − v_c and d = exp(−λT), order 2 is ``e⁺ = (e + (a + λ e) T) d``,
    ``a⁺ = (a − λ (a + λ e) T) d``.
    """
    v_f, a_f, v_c = (np.asarray(x, dtype=float) for x in (v_f, a_f, v_c))
    d = math.exp(-1.0 / (rate_hz * tau))
    e = v_f - v_c
    if order == 1:
        return v_c + e * d, a_f
    lam = 1.0 / tau
    c = (a_f + lam * e) * (1.0 / rate_hz)
    return v_c + (e + c) * d, (a_f - lam * c) * d


def reference_filter_derivative(
    v_f: np.ndarray, a_f: np.ndarray, v_c: np.ndarray, tau: float, order: int
) -> np.ndarray:
    """v̇_f just after a sample at which the command became ``v_c``: ``(v_c − v_f)/τ``
    (order 1, it jumps with v_c) or the state ``a_f`` (order 2, continuous)."""
    if order == 1:
        return (np.asarray(v_c, dtype=float) - np.asarray(v_f, dtype=float)) / tau
    return np.asarray(a_f, dtype=float).copy()


def parameter_channels(adaptation: str, robot: Robot) -> np.ndarray:
    """Channel (row of Φ) of each parameter of χ: the rows of Φ use disjoint columns.

    ``platform``: Martins' ``[0, 1, 0, 0, 1, 1]`` (u: θ1, θ3, θ4; ω: θ2, θ5, θ6) or the
    omnidirectional model's; ``full``: followed by ``p, p, p+1, p+1, …`` (joint i: a_i,
    b_i on channel p+i, p the platform's channels).
    """
    if robot.holonomic:
        from mmvs_drake.robot.omni import OMNI_PARAMETER_CHANNELS

        platform = np.asarray(OMNI_PARAMETER_CHANNELS)
    else:
        platform = np.array([0, 1, 0, 0, 1, 1])
    if adaptation == "platform":
        return platform
    return np.concatenate([platform, np.repeat(np.arange(robot.num_platform_v, robot.num_v), 2)])


def inertia_indices(adaptation: str, robot: Robot) -> np.ndarray:
    """Indices in χ of the diagonal of M̄ (θ1, θ2 [, a_1 … a_n]), which must stay > 0."""
    platform = _platform_inertias(robot)
    if adaptation == "platform":
        return platform
    l_p = num_platform_parameters(robot)
    return np.concatenate([platform, l_p + 2 * np.arange(robot.num_arm_joints)])


def project_chi(chi: np.ndarray, chi_min: np.ndarray, chi_max: np.ndarray) -> np.ndarray:
    """Projection of χ onto the box ``[chi_min, chi_max]`` (elementwise clip).

    For a box this is the Euclidean projection, and the γ-weighted one for a
    diagonal γ: it never moves χ̂ away from a χ inside the box.
    """
    return np.clip(np.asarray(chi, dtype=float), chi_min, chi_max)


def ramp_to_zero(v_ref: np.ndarray, deceleration: np.ndarray, T: float) -> np.ndarray:
    """One sample of the ramp of v_ref to 0 while held: ``|Δv_ref| ≤ deceleration · T``.

    Parameters
    ----------
    v_ref : (num_v) reference held over the last sample (m/s, rad/s).
    deceleration : (num_v) the bound of the ramp's slope (m/s², rad/s²), > 0.
    T : sample period (s).
    """
    step = np.asarray(deceleration, dtype=float) * T
    v_ref = np.asarray(v_ref, dtype=float)
    return v_ref - np.clip(v_ref, -step, step)


def joint_chi_box(num_arm_joints: int) -> tuple[list[float], list[float]]:
    """The box ``(chi_min, chi_max)`` of the joints' parameters of the ``full`` adaptation,
    to follow the platform's: a_i in [0.005, 1.0] s, b_i in [0.5, 2.0] per joint."""
    return [0.005, 0.5] * num_arm_joints, [1.0, 2.0] * num_arm_joints


def lyapunov(
    v_tilde: np.ndarray,
    chi_tilde: np.ndarray,
    H: np.ndarray,
    M_bar: np.ndarray,
    gamma: np.ndarray,
) -> float:
    """V = ½ ṽᵀ H M̄ ṽ + ½ χ̃ᵀ γ χ̃, eq. (22) (the OCR's "H M~" is H M̄).

    Parameters
    ----------
    v_tilde : velocity error of the compensated channels (the platform's 2 or 3, or all of v).
    chi_tilde : χ̂ − χ (l).
    H : diagonal of H (the platform's 2 or 3, or all of v).
    M_bar : M̄ (n×n matrix) or its diagonal (n), e.g. :func:`inertia_matrix`.
    gamma : diagonal of γ (l), i.e. ``1 / gamma_inv``.
    """
    v_tilde = np.asarray(v_tilde, dtype=float)
    chi_tilde = np.asarray(chi_tilde, dtype=float)
    M_bar = np.asarray(M_bar, dtype=float)
    if M_bar.ndim == 1:
        M_bar = np.diag(M_bar)
    HM = np.asarray(H, dtype=float)[:, None] * M_bar
    return float(0.5 * v_tilde @ HM @ v_tilde + 0.5 * chi_tilde @ (np.asarray(gamma) * chi_tilde))


def _default_list(values) -> list[float]:
    return [float(x) for x in values]


@dataclass
class AdaptiveParams:
    """Parameters of :class:`AdaptiveCompensator`.

    n is the number of compensated channels (:func:`num_channels`), l the number of
    parameters (:func:`num_parameters`). The robot-sized fields (:data:`ROBOT_SIZED`) are
    empty here: the robot's layer gives all of them but chi_hat0 (docs/robots.md), and a
    block needs them complete. Why the layers' values: docs/paper.md#compensator-gains.

    Attributes
    ----------
    mode : ``"adaptive"``, ``"fixed"`` or ``"none"`` (module docstring).
    adaptation : ``"platform"`` (the platform's channels) or ``"full"`` (all of v).
    chi_hat0 : χ̂(0) (l). The paper's controller fills an empty one from the station's
        reference χ and ``initial_chi_error``.
    gamma_inv : diagonal of γ⁻¹ in (24) (l, > 0).
    Gamma : diagonal of the σ-modification Γ in (24) (l, ≥ 0; 0: no leakage).
    H : diagonal of H in (24) (n, > 0).
    K_v : diagonal of K_v in (17) (n, 1/s, > 0).
    L_v : diagonal of L_v in (17), the saturation of the feedback acceleration (n, > 0;
        m/s², rad/s²).
    rate_hz : sample rate (Hz, > 0).
    offset_s : time of the first sample (s), 0 <= offset_s < 1/rate_hz (the loop's
        stage after each new v_c, :mod:`mmvs_drake.control.timing`).
    reference_filter_s : τ_f (s, ≥ 0) of the command filter; 0: no filter, v̇_c by the
        backward difference (the paper's law).
    reference_filter_order : 1, ``v_f = v_c/(τ_f s + 1)``, or 2, ``v_c/(τ_f s + 1)²`` (its
        derivative a state; docs/paper.md#compensator-smooth-derivative).
    dead_zone_width : δ of the update's dead zone (n, ≥ 0; m/s, rad/s), empty: none. The
        paper's controller derives it from the camera's noise
        (docs/paper.md#compensator-dead-zone).
    discretization : ``"zoh"`` (the law at the sample, O(T) sampling error) or
        ``"midpoint"`` (at the middle of the hold interval, O(T²), for smooth, low-noise
        v_c).
    chi_min, chi_max : the box of χ̂ (l each; chi_min < chi_max, χ̂(0) inside, chi_min > 0
        for the inertias of :func:`inertia_indices`); the joints' part for ``full`` is
        :func:`joint_chi_box`.
    hold_deceleration : slope bound of the ramp of v_ref to 0 while ``hold`` is set
        (num_v, > 0; m/s², rad/s²).
    """

    mode: str = "adaptive"
    adaptation: str = "platform"
    chi_hat0: list[float] = field(default_factory=list)
    gamma_inv: list[float] = field(default_factory=list)
    Gamma: list[float] = field(default_factory=list)
    H: list[float] = field(default_factory=list)
    K_v: list[float] = field(default_factory=list)
    L_v: list[float] = field(default_factory=list)
    rate_hz: float = 30.0
    offset_s: float = 0.0
    reference_filter_s: float = 0.0
    reference_filter_order: int = 1
    dead_zone_width: list[float] = field(default_factory=list)
    discretization: str = "zoh"
    chi_min: list[float] = field(default_factory=list)
    chi_max: list[float] = field(default_factory=list)
    hold_deceleration: list[float] = field(default_factory=list)

    def __post_init__(self) -> None:
        self.validate()

    #: The fields sized by the robot (by its platform's channels and parameters).
    ROBOT_SIZED = ("chi_hat0", "gamma_inv", "Gamma", "H", "K_v", "L_v", "chi_min", "chi_max",
                   "hold_deceleration")  # fmt: skip

    def validate(self, prefix: str = "adaptive", robot: Robot | None = None) -> None:
        """Raise ``ValueError`` naming the field of a wrong mode, size or gain.

        With ``robot`` every robot-sized field (:data:`ROBOT_SIZED`) must be given and fit
        it; without (at construction, sizes unknown) the given ones must agree."""
        require_in(f"{prefix}.mode", self.mode, MODES)
        require_in(f"{prefix}.adaptation", self.adaptation, ADAPTATIONS)
        require_in(f"{prefix}.discretization", self.discretization, DISCRETIZATIONS)
        if robot is None:  # sizes unknown (at construction): checked against the entries
            n = l = None
        else:
            n = num_channels(self.adaptation, robot)
            l = num_parameters(self.adaptation, robot)
        sizes = f" for adaptation {self.adaptation!r}" + (
            f" on the robot {robot.name!r}" if robot is not None else ""
        )
        for name, values, size, check in (
            ("H", self.H, n, require_positive_diagonal),
            ("K_v", self.K_v, n, require_positive_diagonal),
            ("L_v", self.L_v, n, require_positive_diagonal),
            ("gamma_inv", self.gamma_inv, l, require_positive_diagonal),
            ("Gamma", self.Gamma, l, require_nonnegative_diagonal),
        ):
            given = np.asarray(values).reshape(-1).size
            if given == 0 and robot is None:
                continue  # sizes unknown: checked with the robot
            size = given if size is None else size
            if given != size:
                raise ValueError(f"{prefix}.{name} must have {size} entries{sizes}, got {given}")
            check(f"{prefix}.{name}", values, size)
        chi0 = np.asarray(self.chi_hat0, dtype=float).reshape(-1)
        if l is None:  # the parameters' sizes must agree with each other
            given = {
                name: len(getattr(self, name))
                for name in ("chi_hat0", "gamma_inv", "Gamma", "chi_min", "chi_max")
                if len(getattr(self, name))
            }
            counts = list(given.values())
            l = max(set(counts), key=counts.count) if counts else 0  # the most given size
            for name, size in given.items():
                if size != l:
                    raise ValueError(
                        f"{prefix}.{name} must have {l} entries (as the other parameter "
                        f"vectors), got {size}"
                    )
        if chi0.size not in ((0, l) if robot is None else (l,)):
            raise ValueError(f"{prefix}.chi_hat0 must have {l} entries{sizes}, got {chi0.size}")
        if not np.all(np.isfinite(chi0)):
            raise ValueError(f"{prefix}.chi_hat0 must be finite, got {list(chi0)}")
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_offset(f"{prefix}.offset_s", self.offset_s, self.rate_hz)
        self._validate_smoothing(prefix, n, sizes)
        if robot is not None or len(self.hold_deceleration):
            num_v = len(self.hold_deceleration) if robot is None else robot.num_v
            require_positive_diagonal(f"{prefix}.hold_deceleration", self.hold_deceleration, num_v)
        self._validate_box(prefix, chi0, robot, l, sizes)

    def _validate_smoothing(self, prefix: str, n: int | None, sizes: str) -> None:
        """The reference filter (τ_f ≥ 0, order 1 or 2) and the dead zone (n widths ≥ 0)."""
        require_nonnegative(f"{prefix}.reference_filter_s", self.reference_filter_s)
        require_in(
            f"{prefix}.reference_filter_order", self.reference_filter_order,
            REFERENCE_FILTER_ORDERS,
        )  # fmt: skip
        width = np.asarray(self.dead_zone_width, dtype=float).reshape(-1)
        if width.size and n is not None and width.size != n:
            raise ValueError(
                f"{prefix}.dead_zone_width must have {n} entries{sizes} (or none), "
                f"got {width.size}"
            )
        if not np.all(np.isfinite(width) & (width >= 0)):
            raise ValueError(f"{prefix}.dead_zone_width must be >= 0, got {list(width)}")

    def _validate_box(self, prefix: str, chi0: np.ndarray, robot, l: int, sizes: str) -> None:
        """chi_min, chi_max: l finite entries, chi_min < chi_max, inertias > 0, χ̂(0) inside."""
        box = {}
        for name in ("chi_min", "chi_max"):
            values = np.asarray(getattr(self, name), dtype=float).reshape(-1)
            if values.size == 0 and robot is None:
                return  # sizes unknown: checked with the robot
            if values.size != l:
                raise ValueError(
                    f"{prefix}.{name} must have {l} entries{sizes}, got {values.size}"
                )
            if not np.all(np.isfinite(values)):
                raise ValueError(f"{prefix}.{name} must be finite, got {list(values)}")
            box[name] = values
        lo, hi = box["chi_min"], box["chi_max"]
        if np.any(lo >= hi):
            raise ValueError(f"{prefix}.chi_min must be < chi_max, got {list(lo)}, {list(hi)}")
        inertia = inertia_indices(self.adaptation, robot) if robot is not None else []
        if np.any(lo[inertia] <= 0):
            raise ValueError(
                f"{prefix}.chi_min must be > 0 for the inertias (entries {list(inertia)}), "
                f"got {list(lo[inertia])}"
            )
        if chi0.size == 0:
            return
        outside = (chi0 < lo) | (chi0 > hi)
        if np.any(outside):
            bad = np.flatnonzero(outside)
            shown = ", ".join(
                f"{int(k)}: {chi0[k]:.6g} not in [{lo[k]:.6g}, {hi[k]:.6g}]" for k in bad
            )
            raise ValueError(
                f"{prefix}.chi_hat0 must lie in [chi_min, chi_max] (χ̂(0): given, or the "
                f"reference χ times 1 + controller.initial_chi_error); entries {shown}: "
                f"widen {prefix}.chi_min/chi_max or change the χ it starts from"
            )


def reference_chi(robot: Robot, platform_chi: np.ndarray, adaptation: str) -> np.ndarray:
    """The reference χ of an ``adaptation`` from the platform's ``platform_chi`` (the
    robot's identified χ, or a reduced plant's own): itself (``platform``), followed by the
    robot's reduced joint servos (``full``, :func:`full_chi`)."""
    chi = np.asarray(platform_chi, dtype=float)
    if adaptation == "full":
        joints = robot.description.plants.reduced.joint_time_constants_s
        chi = full_chi(chi, joints)
    return chi


@dataclass(frozen=True)
class CompensatorStep:
    """Result of one sample of the compensator (numpy arrays)."""

    chi_hat: np.ndarray  # χ̂_{k+1} (l)
    v_ref: np.ndarray  # (num_v), held until the next sample
    v_tilde: np.ndarray  # ṽ_k = v_c,k − v_k at the sample (num_v)
    sigma: np.ndarray  # σ used in Φ (num_v); 0 on uncompensated channels and in mode "none"
    v_c_dot: np.ndarray  # backward difference D_k = (v_c,k − v_c,k−1)/T (num_v)
    saturated: np.ndarray  # (num_v) 1.0 where v_ref was clipped to the velocity limits


def compensator_step(
    params: AdaptiveParams,
    chi_hat: np.ndarray,
    v_c: np.ndarray,
    v: np.ndarray,
    v_c_prev: np.ndarray | None = None,
    v_c_dot_prev: np.ndarray | None = None,
    v_c_dot: np.ndarray | None = None,
    velocity_limits: np.ndarray | None = None,
    v_ref_prev: np.ndarray | None = None,
    acceleration_limits: np.ndarray | None = None,
    *,
    robot: Robot,
) -> CompensatorStep:
    """One sample t_k of the discrete compensator (see the module docstring).

    Parameters
    ----------
    params : validated parameters (``rate_hz`` gives T = 1/rate_hz).
    chi_hat : χ̂_k (l).
    v_c, v : commanded and measured velocity (num_v) at t_k (m/s, rad/s).
    v_c_prev : v_c,k−1, or None at the first sample (then D_k = 0).
    v_c_dot_prev : D_k−1, or None when not available (first two samples);
        used by ``discretization="midpoint"`` only.
    v_c_dot : when given, the known derivative of v_c (num_v) used instead of the
        backward difference (the reference filter's).
    velocity_limits : (num_v) bounds of |v_ref| (m/s, rad/s), e.g.
        ``robot_limits(robot).velocity``; None: no saturation (the bare law). A
        compensated channel whose ``Φ χ̂_{k+1}`` exceeds its bound keeps its
        parameters at χ̂_k (see "Safety" in the module docstring).
    v_ref_prev, acceleration_limits : with both, v_ref also moves by at most
        ``acceleration_limits·T`` from ``v_ref_prev`` (:func:`reference_box`); that
        bound clips the output only (it does not freeze the parameters).
    robot : the robot (its platform's regressor and sizes).
    """
    v_c, v = (np.asarray(x, dtype=float).reshape(robot.num_v) for x in (v_c, v))
    chi_hat = np.asarray(chi_hat, dtype=float)
    T = 1.0 / params.rate_hz
    D = _command_derivative(v_c, v_c_prev, v_c_dot, T)
    v_tilde = v_c - v
    box = reference_box(velocity_limits, v_ref_prev, acceleration_limits, T)
    if params.mode == "none":
        v_ref, saturated = _saturate(v_c, box)
        return CompensatorStep(chi_hat.copy(), v_ref, v_tilde, np.zeros(v_c.size), D, saturated)
    n = num_channels(params.adaptation, robot)
    v_c_s, v_s, a_c = _law_signals(params, v_c, v, D, v_c_dot_prev, n)
    v_tilde_s = v_c_s - v_s
    sigma = np.zeros(v_c.size)
    sigma[:n] = sigma_term(a_c[:n], v_tilde_s[:n], params.K_v, params.L_v)
    phi = control_regressor(sigma, v_s, v_c_s, params.adaptation, robot)
    chi_next = _adapted(params, phi, v_tilde_s[:n], chi_hat, velocity_limits, robot)
    v_ref = v_c.copy()
    v_ref[:n] = phi @ chi_next
    v_ref, saturated = _saturate(v_ref, box)
    return CompensatorStep(chi_next, v_ref, v_tilde, sigma, D, saturated)


def _adapted(
    params: AdaptiveParams, phi, v_tilde_n, chi_hat, velocity_limits, robot: Robot
) -> np.ndarray:
    """χ̂_{k+1}: the update law projected onto the box, with the parameters of each
    channel whose ``Φ χ̂_{k+1}`` is beyond its velocity limit kept at χ̂_k (a brief
    acceleration bound of v_ref is no wind-up: it does not freeze them)."""
    if params.mode != "adaptive":
        return chi_hat.copy()
    T = 1.0 / params.rate_hz
    if len(params.dead_zone_width):
        v_tilde_n = dead_zone(v_tilde_n, params.dead_zone_width)
    rate = update_rate(phi, params.H, v_tilde_n, params.gamma_inv, params.Gamma, chi_hat)
    chi_next = project_chi(chi_hat + T * rate, params.chi_min, params.chi_max)
    if velocity_limits is None:
        return chi_next
    n = num_channels(params.adaptation, robot)
    beyond = np.abs(phi @ chi_next) > np.asarray(velocity_limits, dtype=float)[:n]
    frozen = beyond[parameter_channels(params.adaptation, robot)]
    return np.where(frozen, chi_hat, chi_next)


def _command_derivative(v_c, v_c_prev, v_c_dot, T: float) -> np.ndarray:
    """D_k: the known derivative ``v_c_dot``, else the backward difference (0 at first)."""
    if v_c_dot is not None:
        return np.asarray(v_c_dot, dtype=float).reshape(v_c.size)
    if v_c_prev is None:
        return np.zeros(v_c.size)
    return (v_c - np.asarray(v_c_prev, dtype=float)) / T


def _law_signals(
    params: AdaptiveParams, v_c: np.ndarray, v: np.ndarray, D: np.ndarray, v_c_dot_prev, n: int
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """v_c, v and v̇_c (num_v each) at which the law is evaluated (``discretization``)."""
    if params.discretization == "zoh":
        return v_c, v, D
    # "midpoint": the law at t_k + T/2, the middle of the hold interval.
    T = 1.0 / params.rate_hz
    a_c = D if v_c_dot_prev is None else 2.0 * D - np.asarray(v_c_dot_prev, dtype=float)
    sigma_k = np.zeros(v_c.size)
    sigma_k[:n] = sigma_term(a_c[:n], (v_c - v)[:n], params.K_v, params.L_v)
    return v_c + 0.5 * T * D, v + 0.5 * T * sigma_k, a_c


def reference_box(
    velocity_limits: np.ndarray | None,
    v_ref_prev: np.ndarray | None,
    acceleration_limits: np.ndarray | None,
    T: float,
) -> tuple[np.ndarray, np.ndarray] | None:
    """The bounds ``(lo, hi)`` (num_v each) of this sample's v_ref: ``±velocity_limits``, and
    with ``v_ref_prev`` and ``acceleration_limits`` within ``±acceleration_limits·T`` of
    the previous v_ref (the robot's acceleration limits). None: no bound."""
    if velocity_limits is None:
        return None
    limits = np.asarray(velocity_limits, dtype=float)
    lo, hi = -limits, limits.copy()
    if v_ref_prev is not None and acceleration_limits is not None:
        step = np.asarray(acceleration_limits, dtype=float) * T
        prev = np.asarray(v_ref_prev, dtype=float)
        lo, hi = np.maximum(lo, prev - step), np.minimum(hi, prev + step)
        lo = np.minimum(lo, hi)  # a previous v_ref beyond the limits comes back at once
    return lo, hi


def _saturate(
    v_ref: np.ndarray, box: tuple[np.ndarray, np.ndarray] | None
) -> tuple[np.ndarray, np.ndarray]:
    """v_ref clipped to the box ``(lo, hi)`` (a copy) and the flags (num_v) of the clipped
    channels; ``box`` None: unchanged."""
    v_ref = np.array(v_ref, dtype=float)
    if box is None:
        return v_ref, np.zeros(v_ref.size)
    lo, hi = box
    return np.clip(v_ref, lo, hi), ((v_ref < lo) | (v_ref > hi)).astype(float)


@dataclass(frozen=True)
class FilteredPlatformLaw:
    """The fast path's constants (module docstring), made once from validated parameters.

    Attributes
    ----------
    T, tau_s, decay : sample period, filter time constant (s) and ``exp(−T/τ_f)``.
    order : the reference filter's order (1 or 2).
    adaptive : χ̂ is updated (mode ``adaptive``), else held (``fixed``).
    dead_zone : (2) δ of the update's dead zone, or None.
    H, K_v, L_v : (2) gains of the platform channels; gamma_inv, Gamma, chi_min,
        chi_max : (6) of θ1 … θ6.
    limits : (num_v) velocity limits; step : (num_v) acceleration limits × T, or None.
    """

    T: float
    tau_s: float
    decay: float
    order: int
    adaptive: bool
    dead_zone: tuple[float, ...] | None
    H: tuple[float, ...]
    K_v: tuple[float, ...]
    L_v: tuple[float, ...]
    gamma_inv: tuple[float, ...]
    Gamma: tuple[float, ...]
    chi_min: tuple[float, ...]
    chi_max: tuple[float, ...]
    limits: tuple[float, ...]
    step: tuple[float, ...] | None

    @classmethod
    def of(cls, params: AdaptiveParams, limits, acceleration) -> "FilteredPlatformLaw | None":
        """The constants for ``params``, or None when the fast path does not cover them."""
        covered = (
            params.mode in ("adaptive", "fixed")
            and params.adaptation == "platform"
            and params.discretization == "zoh"
            and params.reference_filter_s > 0
        )
        if not covered:
            return None
        T, tau = 1.0 / params.rate_hz, float(params.reference_filter_s)
        floats = [
            tuple(float(x) for x in np.asarray(g, dtype=float).reshape(-1))
            for g in (params.H, params.K_v, params.L_v, params.gamma_inv, params.Gamma,
                      params.chi_min, params.chi_max)
        ]  # fmt: skip
        limits = tuple(float(x) for x in limits)
        step = None if acceleration is None else tuple(float(a) * T for a in acceleration)
        width = tuple(float(x) for x in params.dead_zone_width) or None
        return cls(
            T, tau, math.exp(-1.0 / (params.rate_hz * tau)), int(params.reference_filter_order),
            params.mode == "adaptive", width, *floats, limits, step,
        )  # fmt: skip


def _floats(x) -> list[float]:
    """The entries of a vector (array or sequence) as a list of floats."""
    return x.tolist() if isinstance(x, np.ndarray) else [float(a) for a in x]


def _saturated_floats(law: "FilteredPlatformLaw", ref: list, v_ref_prev: list) -> tuple:
    """``(v_ref, saturated)``: ``ref`` clipped to :func:`reference_box` (np.clip: hi wins
    when lo > hi) and 1.0 where it was, channel by channel in floats."""
    v_ref, saturated = [], []
    if law.step is None:
        for r, x in zip(ref, law.limits, strict=True):
            saturated.append(float(r < -x or r > x))
            v_ref.append(min(max(r, -x), x))
        return v_ref, saturated
    for r, x, p, d in zip(ref, law.limits, v_ref_prev, law.step, strict=True):
        hi = min(x, p + d)
        lo = min(max(-x, p - d), hi)
        saturated.append(float(r < lo or r > hi))
        v_ref.append(min(max(r, lo), hi))
    return v_ref, saturated


def _filter_floats(law: "FilteredPlatformLaw", vc: list, vf: list, a_f, v_c_prev) -> tuple:
    """``(v_f, v̇_f)`` of the fast path: :func:`reference_filter_step` over the last sample
    (when ``v_c_prev`` is given) and :func:`reference_filter_derivative`, in floats."""
    af = [0.0] * len(vf) if a_f is None else _floats(a_f)
    decay, tau = law.decay, law.tau_s
    if law.order == 1:
        if v_c_prev is not None:
            vf = [p + (f - p) * decay for p, f in zip(_floats(v_c_prev), vf, strict=True)]
        return vf, [(c - f) / tau for c, f in zip(vc, vf, strict=True)]
    if v_c_prev is not None:
        lam, T = 1.0 / tau, law.T
        moved = []
        for p, f, a in zip(_floats(v_c_prev), vf, af, strict=True):
            e = f - p
            c = (a + lam * e) * T
            moved.append((p + (e + c) * decay, (a - lam * c) * decay))
        vf, af = [m[0] for m in moved], [m[1] for m in moved]
    return vf, af


def filtered_platform_step(
    law: "FilteredPlatformLaw",
    chi_hat: np.ndarray,
    v_c: np.ndarray,
    v: np.ndarray,
    v_f: np.ndarray,
    v_c_prev: np.ndarray | None,
    v_ref_prev: np.ndarray,
    a_f: np.ndarray | None = None,
) -> tuple[list[float], ...]:
    """One tracking sample of the block on the fast path (module docstring), in floats.

    Parameters
    ----------
    chi_hat : χ̂_k (6). v_c, v : command and measured velocity (num_v) at t_k.
    v_f : the filter's state after the last sample (num_v), or v after a hold.
    v_c_prev : v_c,k−1 (num_v), or None when the filter does not move (first sample,
        restart after a hold). v_ref_prev : the last v_ref (num_v). a_f : the
        second-order filter's v̇_f (num_v); None: 0 (after a hold; unused by order 1).
    Each is an array or a sequence of floats.

    Returns
    -------
    (χ̂_{k+1}, v_ref, ṽ = v_f − v, σ, saturated, v_f, v̇_f) as lists (6 or num_v),
    as the block's general path.
    """
    vc, vv = _floats(v_c), _floats(v)
    vf, vf_dot = _filter_floats(law, vc, _floats(v_f), a_f, v_c_prev)
    v_tilde = [f - x for f, x in zip(vf, vv, strict=True)]
    (uc, wc), w, (eu, ew) = vf[:2], vv[1], v_tilde[:2]
    (Hu, Hw), (Ku, Kw), (Lu, Lw) = law.H, law.K_v, law.L_v
    su = vf_dot[0] + Lu * math.tanh(Ku * eu / Lu)  # eq. (17)
    sw = vf_dot[1] + Lw * math.tanh(Kw * ew / Lw)
    a3, a5 = -w * wc, w * uc  # Φ's rows: [su, a3, uc] on θ1, θ3, θ4 | [sw, a5, wc] on θ2, θ5, θ6
    new = _floats(chi_hat)
    if law.adaptive:  # the Euler step of (24), g = Φᵀ H ṽ column by column, in the box
        (zu, zw) = law.dead_zone or (0.0, 0.0)  # dead_zone(ṽ, δ): the error it learns from
        du, dw = eu - min(max(eu, -zu), zu), ew - min(max(ew, -zw), zw)
        old, T, hu, hw = new, law.T, Hu * du, Hw * dw
        g = (su * hu, sw * hw, a3 * hu, uc * hu, a5 * hw, wc * hw)
        new = [
            min(max(c + T * (gi * (gj - Gi * c)), lo), hi)
            for c, gi, gj, Gi, lo, hi in zip(
                old, law.gamma_inv, g, law.Gamma, law.chi_min, law.chi_max, strict=True
            )
        ]
        # A channel whose Φ χ̂_{k+1} is beyond its limit keeps its parameters.
        if abs(su * new[0] + a3 * new[2] + uc * new[3]) > law.limits[0]:
            new[0], new[2], new[3] = old[0], old[2], old[3]  # u saturated: θ1, θ3, θ4 kept
        if abs(sw * new[1] + a5 * new[4] + wc * new[5]) > law.limits[1]:
            new[1], new[4], new[5] = old[1], old[4], old[5]  # ω saturated: θ2, θ5, θ6 kept
    ref = [
        su * new[0] + a3 * new[2] + uc * new[3],  # eq. (16)
        sw * new[1] + a5 * new[4] + wc * new[5],
        *vc[2:],  # the arm channels: the command itself
    ]
    v_ref, saturated = _saturated_floats(law, ref, _floats(v_ref_prev))
    sigma = [su, sw] + [0.0] * (len(vc) - 2)
    return new, v_ref, v_tilde, sigma, saturated, vf, vf_dot


def _memory_layout(num_v: int) -> tuple:
    """The compensator's memory (one discrete-state group): v_c,k−1 (num_v), v̇_c,k−1
    (num_v; the second-order reference filter's state v̇_f), the number of tracking samples
    (1), the reference filter's v_f (num_v), held (1): the slices and indices, and the
    size."""
    m = num_v
    return slice(0, m), slice(m, 2 * m), 2 * m, slice(2 * m + 1, 3 * m + 1), 3 * m + 1, 3 * m + 2


class AdaptiveCompensator(LeafSystem):
    """Discrete adaptive dynamic compensator (eqs. 16-18, 24) at ``params.rate_hz``.

    Ports
    -----
    input ``v_c`` (num_v): commanded velocity from the kinematic controller
    (``[u, ω, θ̇1 … θ̇n]``, or ``[u, v_y, ω, θ̇1 … θ̇n]`` omnidirectional; m/s, rad/s).
    input ``v`` (num_v): measured robot velocity, same order.
    input ``hold`` (1): 1.0 while the command is no command (the kinematic
    controller's safe stop, its ``stopped`` output): χ̂ and the reference
    filter freeze and v_ref ramps to 0 (see "Safety" in the module
    docstring). May be left unconnected (read as 0).
    output ``v_ref`` (num_v): servo references, held between samples, within
    ``±velocity_limits`` and changing by at most ``acceleration_limits``·T per sample.
    output ``chi_hat`` (l): current estimate χ̂.
    output ``v_tilde`` (num_v): ṽ = v_c − v at the last sample.
    output ``sigma`` (num_v): σ of eq. (17) at the last sample (0 on uncompensated
    channels, in mode ``none`` and while held).
    output ``saturated`` (num_v): 1.0 on the channels clipped at the last sample.

    All outputs are discrete state (no direct feedthrough). Before the first
    sample (t = 0 in a Simulator) ``v_ref`` is 0 and ``chi_hat`` is χ̂(0).

    Parameters
    ----------
    params : the parameters, complete for ``robot``.
    velocity_limits : (num_v) bounds of |v_ref| (m/s, rad/s); default
        ``mmvs_drake.robot.limits.robot_limits(robot).velocity``.
    acceleration_limits : (num_v) bounds of the rate of change of v_ref (m/s², rad/s²),
        e.g. ``robot_limits(robot).acceleration``; None (default): none.
    fast : take the fast path where it covers ``params`` (default; module
        docstring; differential platforms); False: always the general path.
    robot : the robot: the sizes and the platform's regressor (Martins' or the
        omnidirectional model's).
    """

    def __init__(
        self,
        params: AdaptiveParams,
        velocity_limits: np.ndarray | None = None,
        acceleration_limits: np.ndarray | None = None,
        fast: bool = True,
        *,
        robot: Robot,
    ):
        super().__init__()
        self.robot = robot
        params.validate("adaptive", robot)
        self._params = params
        num_v = robot.num_v
        if velocity_limits is None:
            velocity_limits = robot_limits(robot).velocity
        self._limits = require_positive_diagonal("velocity_limits", velocity_limits, num_v)
        if acceleration_limits is not None:
            acceleration_limits = require_positive_diagonal(
                "acceleration_limits", acceleration_limits, num_v
            )
        self._acceleration = acceleration_limits
        self._fast = (
            FilteredPlatformLaw.of(self._params, self._limits, acceleration_limits)
            if fast and not robot.holonomic
            else None
        )
        (self._PREV, self._DOT, self._COUNT, self._FILTER, self._HELD,
         memory_size) = _memory_layout(num_v)  # fmt: skip
        l = num_parameters(self._params.adaptation, robot)
        self._v_c_port = self.DeclareVectorInputPort("v_c", num_v)
        self._v_port = self.DeclareVectorInputPort("v", num_v)
        self._hold_port = self.DeclareVectorInputPort("hold", 1)
        self._chi_hat = self.DeclareDiscreteState(np.asarray(self._params.chi_hat0, dtype=float))
        self._v_ref = self.DeclareDiscreteState(num_v)
        self._v_tilde = self.DeclareDiscreteState(num_v)
        self._sigma = self.DeclareDiscreteState(num_v)
        self._saturated = self.DeclareDiscreteState(num_v)
        # The block's own memory, one group (read and written once per sample):
        # _memory_layout.
        self._memory = self.DeclareDiscreteState(memory_size)
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / self._params.rate_hz, self._params.offset_s, self._update
        )
        self.DeclareStateOutputPort("v_ref", self._v_ref)
        self.DeclareStateOutputPort("chi_hat", self._chi_hat)
        self.DeclareStateOutputPort("v_tilde", self._v_tilde)
        self.DeclareStateOutputPort("sigma", self._sigma)
        self.DeclareStateOutputPort("saturated", self._saturated)
        self._num_parameters = l
        # The fast path's groups and their parts of the one array it writes (_track_fast).
        sizes = (l, num_v, num_v, num_v, num_v, memory_size)
        groups = (self._chi_hat, self._v_ref, self._v_tilde, self._sigma, self._saturated,
                  self._memory)  # fmt: skip
        ends = np.cumsum(sizes).tolist()
        self._fast_groups = [
            (g, slice(e - n, e)) for g, n, e in zip(groups, sizes, ends, strict=True)
        ]

    @property
    def params(self) -> AdaptiveParams:
        """The parameters of this block."""
        return self._params

    @property
    def velocity_limits(self) -> np.ndarray:
        """(num_v) bounds of |v_ref| (m/s, rad/s)."""
        return self._limits.copy()

    @property
    def num_parameters(self) -> int:
        """l, the size of χ̂."""
        return self._num_parameters

    def set_chi_hat(self, context: Context, chi_hat: np.ndarray) -> None:
        """Overwrite χ̂ in this block's context or in a root (diagram) context.

        χ̂ must lie in the box ``[chi_min, chi_max]`` of the parameters.
        """
        chi_hat = np.asarray(chi_hat, dtype=float).reshape(-1)
        if chi_hat.size != self._num_parameters:
            raise ValueError(
                f"AdaptiveCompensator.set_chi_hat: chi_hat must have {self._num_parameters} "
                f"entries, got {chi_hat.size}"
            )
        if np.any(project_chi(chi_hat, self._params.chi_min, self._params.chi_max) != chi_hat):
            raise ValueError(
                f"AdaptiveCompensator.set_chi_hat: chi_hat must lie in [chi_min, chi_max], "
                f"got {list(chi_hat)}"
            )
        self.GetMyMutableContextFromRoot(context).SetDiscreteState(self._chi_hat, chi_hat)

    def _update(self, context: Context, discrete_state: DiscreteValues) -> None:
        v_c = self._v_c_port.Eval(context)
        v = self._v_port.Eval(context)
        v_c_list, v_list = v_c.tolist(), v.tolist()
        # A non-finite input (a failed odometry, a NaN command) is nothing to track or learn
        # from: the sample holds (v_ref ramps to 0, χ̂ freezes) until the inputs are finite.
        failed = not all(map(math.isfinite, v_c_list + v_list))
        if failed:
            v_c, v = np.zeros_like(v_c), np.zeros_like(v)
        state = context.get_discrete_state()  # every group, each read by one call below
        memory = state.get_value(self._memory)
        held = memory[self._HELD] > 0.5
        hold = failed or (
            self._hold_port.HasValue(context) and self._hold_port.Eval(context)[0] > 0.5
        )
        if not hold and self._fast is not None:
            self._track_fast(state, discrete_state, v_c_list, v_list, memory.tolist(), held)
            return
        memory = memory.copy()  # updated in place below
        memory[self._HELD] = 1.0 if hold else 0.0
        if hold:
            self._hold(context, discrete_state, v_c, v)
        else:
            self._track(context, discrete_state, v_c, v, memory, restart=held)
        discrete_state.set_value(self._memory, memory)

    def _hold(self, context: Context, discrete_state: DiscreteValues, v_c, v) -> None:
        """A held sample: v_ref ramps to 0; χ̂, the filter and the difference freeze."""
        v_ref = context.get_discrete_state(self._v_ref).CopyToVector()
        T = 1.0 / self._params.rate_hz
        discrete_state.set_value(
            self._v_ref, ramp_to_zero(v_ref, self._params.hold_deceleration, T)
        )
        discrete_state.set_value(self._v_tilde, np.asarray(v_c) - np.asarray(v))
        discrete_state.set_value(self._sigma, np.zeros(self.robot.num_v))
        discrete_state.set_value(self._saturated, np.zeros(self.robot.num_v))

    def _track_fast(
        self, state: DiscreteValues, discrete_state: DiscreteValues, v_c: list, v: list,
        memory: list, restart: bool,
    ) -> None:  # fmt: skip
        """:meth:`_track` by :func:`filtered_platform_step`, with the memory: ``state`` is the
        context's discrete state, ``v_c``, ``v`` and ``memory`` lists (``memory`` updated in
        place by :func:`_memory_layout`'s indices); every group is written from one array."""
        count = memory[self._COUNT]
        moving = not restart and count >= 1
        chi_hat, v_ref, v_tilde, sigma, saturated, v_f, v_f_dot = filtered_platform_step(
            self._fast, state.get_value(self._chi_hat), v_c, v,
            v if restart else memory[self._FILTER], memory[self._PREV] if moving else None,
            state.get_value(self._v_ref), None if restart else memory[self._DOT],
        )  # fmt: skip
        memory[self._PREV], memory[self._DOT], memory[self._COUNT] = v_c, v_f_dot, count + 1.0
        memory[self._FILTER], memory[self._HELD] = v_f, 0.0
        values = np.array([*chi_hat, *v_ref, *v_tilde, *sigma, *saturated, *memory])
        for group, part in self._fast_groups:
            discrete_state.set_value(group, values[part])

    def _track(
        self, context: Context, discrete_state: DiscreteValues, v_c, v, memory, restart: bool
    ) -> None:
        """A sample of the law; ``restart`` (the first after a hold) starts it afresh from v.
        ``memory`` (:func:`_memory_layout`) is updated in place."""
        count = memory[self._COUNT]
        fresh = restart or count < 1
        v_c_prev = None if fresh else memory[self._PREV].copy()
        v_c_dot_prev = None if restart or count < 2 else memory[self._DOT].copy()
        tau, order = self._params.reference_filter_s, self._params.reference_filter_order
        v_c_dot = None
        v_track = v_c
        if tau > 0:
            # Exact response of the filter over the last interval, with v_c,k−1 held;
            # after a hold, it restarts from the measured velocity (and v̇_f = 0).
            v_f, a_f = memory[self._FILTER].copy(), memory[self._DOT].copy()
            if restart:
                v_f, a_f = np.array(v, dtype=float), np.zeros(v_f.size)
            elif v_c_prev is not None:
                v_f, a_f = reference_filter_step(
                    v_f, a_f, v_c_prev, self._params.rate_hz, tau, order
                )
            v_track, v_c_dot = v_f, reference_filter_derivative(v_f, a_f, v_c, tau, order)
            memory[self._FILTER] = v_f
        chi_hat = context.get_discrete_state(self._chi_hat).CopyToVector()
        v_ref_prev = context.get_discrete_state(self._v_ref).CopyToVector()
        step = compensator_step(
            self._params, chi_hat, v_track, v, None if tau > 0 else v_c_prev, v_c_dot_prev,
            v_c_dot, self._limits, v_ref_prev, self._acceleration, robot=self.robot,
        )  # fmt: skip
        v_ref, saturated = step.v_ref, step.saturated
        if tau > 0:
            # Uncompensated channels get the kinematic command itself, unfiltered.
            n = num_channels(self._params.adaptation, self.robot)
            T = 1.0 / self._params.rate_hz
            box = reference_box(self._limits, v_ref_prev, self._acceleration, T)
            arm, arm_saturated = _saturate(v_c, box)
            v_ref = np.concatenate([v_ref[:n], arm[n:]])
            saturated = np.concatenate([saturated[:n], arm_saturated[n:]])
        discrete_state.set_value(self._chi_hat, step.chi_hat)
        discrete_state.set_value(self._v_ref, v_ref)
        discrete_state.set_value(self._v_tilde, step.v_tilde)
        discrete_state.set_value(self._sigma, step.sigma)
        discrete_state.set_value(self._saturated, saturated)
        memory[self._PREV], memory[self._DOT], memory[self._COUNT] = v_c, step.v_c_dot, count + 1.0
