"""Obstacle avoidance by the platform, eqs. (11)–(12), from the range sensor's reading.

The paper (§3.1.2) turns a fictitious repulsion from the nearest obstacle
into the platform entries of the secondary velocity ``v0 = [−u_obs, ω_obs, …]``::

    u_obs = Z⁻¹( k_u (d_o − d) (π/2 − |α|) )                        (11)
    ω_obs = Z⁻¹( k_ω (d_o − d) sign(α) (π/2 − |α|) ),  sign(0) = 1   (12)
    Z = I s² + B s + K

for d < d_o (zero beyond), where d is the distance to the obstacle and α the
incidence angle, measured by the laser rangefinder of the Pioneer
(:mod:`mmvs_drake.robot.range_sensor`).

Convention for α (Fig. 4 of the paper is not readable): the bearing of the nearest
obstacle point N seen from the laser origin L, **clockwise** from the platform's
forward axis +x_P (z up), i.e. positive to the platform's right::

    α = −atan2(ʸp_LN, ˣp_LN)      (p_LN expressed in the platform frame P)

α ∈ [−π/2, π/2] in the 180° field of view. An obstacle on the left (α < 0) gives
ω_obs < 0: the platform turns right, away from it; one dead ahead (α = 0) turns it left.

Z⁻¹ = 1/(I s² + B s + K) is applied by its exact zero-order-hold discretization at the
control rate (:func:`impedance_zoh`): the forces come from a sampled sensor, and the
block stays discrete and deterministic. Why the defaults: docs/paper.md#avoidance-design.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.

import math
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import require_offset, require_positive

# --------------------------------------------------------------------------------------------
# Functional core (plain numpy)
# --------------------------------------------------------------------------------------------


def sign_zero_positive(x: float) -> float:
    """sign(x) with sign(0) = 1, as eq. (12) requires."""
    return 1.0 if x >= 0 else -1.0


def repulsion_forces(
    d: float, alpha: float, d_o: float, k_u: float, k_w: float
) -> tuple[float, float]:
    """The repulsions of eqs. (11)–(12) before the impedance filter.

    ``F_u = k_u (d_o − d)(π/2 − |α|)`` and
    ``F_ω = k_ω (d_o − d) sign(α)(π/2 − |α|)`` for d < d_o, zero for d ≥ d_o
    (or a non-finite reading: nothing measured).

    Parameters
    ----------
    d : distance to the nearest obstacle point (m).
    alpha : incidence angle (rad), positive to the platform's right (module
        docstring), in [−π/2, π/2].
    d_o : distance (m) at which the obstacle starts to be avoided.
    k_u, k_w : positive gains.

    Returns
    -------
    (F_u, F_ω); through Z⁻¹ with unit stiffness they become m/s and rad/s.
    """
    if not (math.isfinite(d) and math.isfinite(alpha)) or d >= d_o:
        return 0.0, 0.0
    weight = (d_o - d) * (0.5 * math.pi - abs(alpha))
    return float(k_u * weight), float(k_w * weight * sign_zero_positive(alpha))


def impedance_matrices(I: float, B: float, K: float) -> tuple[np.ndarray, np.ndarray]:
    """Continuous state space of 1/(I s² + B s + K): ``ẋ = A x + b F``, ``y = x[0]``."""
    A = np.array([[0.0, 1.0], [-K / I, -B / I]])
    b = np.array([0.0, 1.0 / I])
    return A, b


def impedance_zoh(I: float, B: float, K: float, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """Exact zero-order-hold discretization of Z⁻¹ = 1/(I s² + B s + K).

    ``x[k+1] = A_d x[k] + b_d F[k]`` with F held over [k dt, (k+1) dt), where
    ``x = [y, ẏ]`` and ``[[A_d, b_d], [0, 1]] = expm([[A, b], [0, 0]] dt)``.
    """
    A, b = impedance_matrices(I, B, K)
    M = np.zeros((3, 3))
    M[:2, :2] = A
    M[:2, 2] = b
    E = scipy.linalg.expm(M * dt)
    return E[:2, :2], E[:2, 2]


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass
class ObstacleAvoidanceParams:
    """Gains of eqs. (11)–(12) and the impedance Z (defaults: Experiment II's, for a
    Pioneer 3AT passing a cylinder; docs/paper.md#avoidance-design).

    Attributes
    ----------
    d_o_m : distance d_o (m) from the laser to the obstacle's surface at which
        avoidance starts.
    k_u_obs, k_w_obs : gains k_u, k_ω of eqs. (11) and (12) (> 0).
    I, B, K : virtual inertia, damping and stiffness of Z = I s² + B s + K (> 0); with
        K = 1 the static gain is 1, so u_obs, ω_obs settle at F_u, F_ω (m/s, rad/s).
    rate_hz : sample rate of the discrete filter (Hz).
    offset_s : time of its first periodic update (s), 0 <= offset_s < 1/rate_hz.
    """

    d_o_m: float = 1.5
    k_u_obs: float = 1.0
    k_w_obs: float = 4.0
    I: float = 0.05
    B: float = 0.5
    K: float = 1.0
    rate_hz: float = 30.0
    offset_s: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "obstacle") -> None:
        """Raise ``ValueError`` naming the field (``"<prefix>.d_o_m …"``) on bad values."""
        require_positive(f"{prefix}.d_o_m", self.d_o_m)
        require_positive(f"{prefix}.k_u_obs", self.k_u_obs)
        require_positive(f"{prefix}.k_w_obs", self.k_w_obs)
        require_positive(f"{prefix}.I", self.I)
        require_positive(f"{prefix}.B", self.B)
        require_positive(f"{prefix}.K", self.K)
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_offset(f"{prefix}.offset_s", self.offset_s, self.rate_hz)


class ObstacleAvoidance(LeafSystem):
    """Eqs. (11)–(12): repulsion filtered by Z⁻¹, exact ZOH at ``params.rate_hz``.

    Input ports
    -----------
    distance_m : (1) d (m) of the nearest obstacle.
    incidence_rad : (1) α (rad), positive to the platform's right.

    Output ports
    ------------
    obstacle_v : (2) ``[u_obs, ω_obs]`` (m/s, rad/s): the filter's outputs,
        for the kinematic controller's ``v0 = [−u_obs, ω_obs, …]``.
    repulsion : (2) ``[F_u, F_ω]`` held over the current period (diagnostic).

    The discrete state is ``[u_obs, u̇_obs, ω_obs, ω̇_obs]`` and the held forces;
    at each sample t_k = k T the update ``x ← A_d x + b_d F(d(t_k), α(t_k))``
    (:func:`impedance_zoh`) is made and the output is the state (Drake's
    discrete convention, as in its ``LinearSystem``): the value held after
    t_k is the continuous response of Z⁻¹, at t_k + T, to the forces held
    constant over each period since they were sampled.
    """

    def __init__(self, params: ObstacleAvoidanceParams):
        super().__init__()
        params.validate()
        self._params = params
        self._A_d, self._b_d = impedance_zoh(params.I, params.B, params.K, 1.0 / params.rate_hz)
        self._d = self.DeclareVectorInputPort("distance_m", 1)
        self._alpha = self.DeclareVectorInputPort("incidence_rad", 1)
        self._x = self.DeclareDiscreteState(4)
        self._forces = self.DeclareDiscreteState(2)
        self.DeclareVectorOutputPort("obstacle_v", 2, self._calc_obstacle_v, {self.xd_ticket()})
        self.DeclareStateOutputPort("repulsion", self._forces)
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / params.rate_hz, params.offset_s, self._update
        )

    def _calc_obstacle_v(self, context: Context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._x).get_value()
        output.SetFromVector(x[::2])  # [u_obs, ω_obs]

    def _update(self, context: Context, discrete_state) -> EventStatus:
        p = self._params
        d = float(self._d.Eval(context)[0])
        alpha = float(self._alpha.Eval(context)[0])
        forces = repulsion_forces(d, alpha, p.d_o_m, p.k_u_obs, p.k_w_obs)
        x = context.get_discrete_state(self._x).get_value()
        x_next = np.concatenate(
            [self._A_d @ x[:2] + self._b_d * forces[0], self._A_d @ x[2:] + self._b_d * forces[1]]
        )
        discrete_state.set_value(self._x, x_next)
        discrete_state.set_value(self._forces, np.array(forces))
        return EventStatus.Succeeded()
