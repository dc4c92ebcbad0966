"""Obstacle avoidance by the platform, eqs. (11)–(12), with its range sensor.

The paper (§3.1.2) turns a fictitious repulsion from the nearest obstacle
into the platform entries of the secondary velocity ``v0 = [−u_obs, ω_obs, …]``::

    u_obs = Z⁻¹( k_u (d_o − d) (π/2 − |α|) )                        (11)
    ω_obs = Z⁻¹( k_ω (d_o − d) sign(α) (π/2 − |α|) ),  sign(0) = 1   (12)
    Z = I s² + B s + K

for d < d_o (zero beyond), where d is the distance to the obstacle and α the
incidence angle, measured by the laser rangefinder of the Pioneer.

Convention for α (Fig. 4 of the paper is not readable)
-------------------------------------------------------
α is the bearing of the nearest obstacle point N seen from the laser origin L,
measured **clockwise** from the platform's forward axis +x_P (z up), i.e.
positive to the platform's right::

    α = −atan2(ʸp_LN, ˣp_LN)      (p_LN expressed in the platform frame P)

so that α ∈ [−π/2, π/2] in the 180° field of view. An obstacle on the left
(α < 0) gives ω_obs < 0 (clockwise): the platform turns right, away from it;
an obstacle on the right turns it left; for an obstacle dead ahead (α = 0,
sign(0) = 1) the platform turns left and passes it on its right-hand side.
The factor π/2 − |α| is largest dead ahead and vanishes at the edge of the
field of view, and ``−u_obs`` slows the platform down (cautious behaviour).

Range sensor
------------
:class:`RangeSensor` plays the role of the laser. It queries SceneGraph with
``QueryObject.ComputeSignedDistanceToPoint`` from the laser origin (exact,
closed-form for cylinders, boxes, spheres, capsules, half-spaces), keeps only
the obstacle geometries, and reports the nearest of their witness points
that lies in the field of view. d is the Euclidean distance |p_LN| (clipped
at 0 when L is inside an obstacle); α comes from the horizontal projection of
p_LN. For the vertical cylinders of ``models.add_obstacle`` taller than the
laser height this equals the reading of a planar scanning laser. An obstacle
whose nearest point is outside the field of view (behind the laser) is not
seen; with the 180° field of view the reading it would give at the edge has
|α| = π/2, where the repulsion (π/2 − |α|) is zero anyway, so ignoring it does
not make the force jump. (Ray casting is not available in pydrake's
QueryObject, and sphere tracing a full scan costs thousands of queries per
sample; the witness-point method is exact for the convex obstacles used here.)

Impedance filter
----------------
Z⁻¹ = 1/(I s² + B s + K) is implemented by its exact zero-order-hold
discretization at the control rate (``scipy.linalg.expm`` of the augmented
state matrix). The forces come from a sampled sensor and feed a discrete
controller, so holding them over a period is exactly what happens; the ZOH
solution equals the continuous response at every sample, is stable for any
rate (it is a matrix exponential), and keeps the block discrete and
deterministic, independent of the integrator.
"""

# No `from __future__ import annotations`: pydrake.common.yaml.yaml_load_typed
# reads the dataclass field types at run time and fails on string annotations.

import dataclasses
import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Optional

import numpy as np
import scipy.linalg
from pydrake.common.value import Value
from pydrake.geometry import GeometryId, QueryObject
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import require_nonnegative, require_offset, require_positive
from mmvs_drake.robot.description import Robot, as_robot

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


def laser_origin(q: np.ndarray, offset_x_m: float, height_m: float) -> tuple[np.ndarray, float]:
    """Laser origin p_WL (3, m) and platform yaw ψ (rad) from q = [x, y, ψ, …]."""
    x, y, psi = np.asarray(q, dtype=float).reshape(-1)[:3]
    return np.array([x + offset_x_m * np.cos(psi), y + offset_x_m * np.sin(psi), height_m]), psi


def distance_and_incidence(p_WL: np.ndarray, psi: float, p_WN: np.ndarray) -> tuple[float, float]:
    """d = |p_LN| (m) and α (rad, clockwise from the platform's +x) of a point N."""
    p_LN_W = np.asarray(p_WN, dtype=float) - np.asarray(p_WL, dtype=float)
    c, s = np.cos(psi), np.sin(psi)
    x_P = c * p_LN_W[0] + s * p_LN_W[1]
    y_P = -s * p_LN_W[0] + c * p_LN_W[1]
    return float(np.linalg.norm(p_LN_W)), float(-np.arctan2(y_P, x_P))


def nearest_reading(
    p_WL: np.ndarray,
    psi: float,
    points_W: Sequence[np.ndarray],
    fov_rad: float,
    max_range_m: float,
) -> tuple[float, float]:
    """Reading (d, α) of the nearest candidate point in the field of view.

    Parameters
    ----------
    p_WL : (3,) laser origin in W (m); psi : platform yaw (rad).
    points_W : nearest points N_i (3,) of the obstacles, in W (m).
    fov_rad : field of view, centred on the platform's +x (|α| ≤ fov/2).
    max_range_m : readings beyond it are dropped.

    Returns
    -------
    (d, α); ``(max_range_m, 0.0)`` when nothing is in range and view.
    """
    best = (float(max_range_m), 0.0)
    for p_WN in points_W:
        d, alpha = distance_and_incidence(p_WL, psi, p_WN)
        if abs(alpha) <= 0.5 * fov_rad + 1e-12 and d < best[0]:
            best = (d, alpha)
    return best


def nearest_point_on_cylinder(
    p_WQ: np.ndarray, center_xy: np.ndarray, radius: float, height: float
) -> np.ndarray:
    """Nearest point (W, m) of a solid vertical cylinder on the floor to a point Q outside it.

    The cylinder has its base centre at ``(center_xy, 0)`` and spans z ∈ [0, height].
    For Q inside it, Q itself is returned (distance 0).
    """
    p = np.asarray(p_WQ, dtype=float)
    c = np.asarray(center_xy, dtype=float).reshape(2)
    r_vec = p[:2] - c
    r = np.linalg.norm(r_vec)
    xy = c + r_vec * (radius / r) if r > radius else p[:2]
    return np.array([xy[0], xy[1], np.clip(p[2], 0.0, height)])


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@dataclass
class ObstacleAvoidanceParams:
    """Gains of eqs. (11)–(12), the impedance Z and the laser's geometry.

    Defaults are for a Pioneer 3AT (0.508 × 0.497 m) passing a cylinder of
    0.15–0.3 m radius at up to 0.3 m/s:

    - ``I, B, K = 0.05, 0.5, 1.0``: unit static gain (in the steady state
      u_obs, ω_obs equal F_u, F_ω), poles at −2.76 and −7.24 rad/s (ζ = 1.12,
      no overshoot, dominant time constant 0.36 s): smooth, yet settled within
      about 1.5 s.
    - ``d_o_m = 1.5``: avoidance starts 1.5 m from the laser to the obstacle's
      surface, 5 s of warning at 0.3 m/s, many impedance time constants.
    - ``k_u_obs = 1.0``, ``k_w_obs = 4.0``: an obstacle dead ahead at 0.5 m
      gives u_obs ≈ 1.57 m/s and ω_obs ≈ 6.3 rad/s, which the paper's D, L_D
      (0.14, 0.7 and 0.2, 1 for the platform) turn into 0.21 m/s of slowing
      and 0.85 rad/s of turning in v0, before the null-space projection.

    These were chosen in a kinematic closed loop (eq. 9 with v = v_c and the
    real RobotKinematics, 30 Hz, a target 2 m ahead driving straight at
    0.15 or 0.3 m/s, a cylinder of radius 0.15 or 0.3 m on the platform's
    path, centred or 0.2–0.3 m to one side; 12 cases): the clearance between
    the platform's footprint and the cylinder was ≥ 0.109 m in every case
    (≥ 0.32 m at 0.15 m/s), with |ξ̃| < 0.5 px throughout, whereas
    d_o = 1 m, k_ω = 2 collided in 9 of the 12. ``tests/test_obstacle_avoidance.py``
    repeats the 0.3 m/s, 0.3 m case.

    Attributes
    ----------
    d_o_m : distance (m) at which avoidance starts.
    k_u_obs, k_w_obs : gains of eqs. (11) and (12).
    I, B, K : virtual inertia, damping and stiffness of Z = I s² + B s + K.
    rate_hz : sample rate of the laser and of the discrete filter (Hz).
    offset_s : time of their first periodic update (s), 0 <= offset_s < 1/rate_hz.
    laser_offset_x_m, laser_height_m : laser origin in the platform frame P, forward
        of the reference point and above the floor (m); None (default): the robot's,
        its description's ``laser`` (:meth:`for_robot`).
    fov_rad : field of view centred forward (rad), ≤ π.
    max_range_m : maximum range (m); the reading when nothing is seen.
    obstacle_prefix : geometries whose model instance (scoped name) starts
        with it are obstacles.
    range_noise_std_m : standard deviation (m) of the Gaussian noise of the
        laser's distance d (a fault; 0: off), seeded by the scenario's seed.
    """

    d_o_m: float = 1.5
    k_u_obs: float = 1.0
    k_w_obs: float = 4.0
    I: float = 0.05
    B: float = 0.5
    K: float = 1.0
    rate_hz: float = 30.0
    offset_s: float = 0.0
    laser_offset_x_m: Optional[float] = None
    laser_height_m: Optional[float] = None
    fov_rad: float = float(np.pi)
    max_range_m: float = 8.0
    obstacle_prefix: str = "obstacle"
    range_noise_std_m: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def for_robot(self, robot: Robot | str | None = None) -> "ObstacleAvoidanceParams":
        """A copy with the laser's pose the robot's (its description's ``laser``) where
        these parameters leave it out (None); itself when both are given."""
        if self.laser_offset_x_m is not None and self.laser_height_m is not None:
            return self
        laser = as_robot(robot).description.laser
        return dataclasses.replace(
            self,
            laser_offset_x_m=(
                laser.offset_x_m if self.laser_offset_x_m is None else self.laser_offset_x_m
            ),
            laser_height_m=laser.height_m if self.laser_height_m is None else self.laser_height_m,
        )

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
        if self.laser_offset_x_m is not None and not np.isfinite(self.laser_offset_x_m):
            raise ValueError(
                f"{prefix}.laser_offset_x_m must be finite, got {self.laser_offset_x_m!r}"
            )
        if self.laser_height_m is not None:
            require_nonnegative(f"{prefix}.laser_height_m", self.laser_height_m)
        require_positive(f"{prefix}.fov_rad", self.fov_rad)
        if self.fov_rad > np.pi + 1e-12:
            raise ValueError(f"{prefix}.fov_rad must be <= π, got {self.fov_rad!r}")
        require_positive(f"{prefix}.max_range_m", self.max_range_m)
        if self.d_o_m >= self.max_range_m:
            raise ValueError(
                f"{prefix}.d_o_m must be < {prefix}.max_range_m ({self.max_range_m!r}), "
                f"got {self.d_o_m!r}"
            )
        if not isinstance(self.obstacle_prefix, str) or not self.obstacle_prefix:
            raise ValueError(
                f"{prefix}.obstacle_prefix must be a non-empty string, "
                f"got {self.obstacle_prefix!r}"
            )
        require_nonnegative(f"{prefix}.range_noise_std_m", self.range_noise_std_m)


#: Third entry of the seed of the range noise.
RANGE_STREAM = 2


def noisy_range_m(d: float, params: ObstacleAvoidanceParams, seed: int, sample: int) -> float:
    """The distance d (m) plus the laser's noise of reading ``sample`` (>= 0), in [0, max range].

    The noise is ``range_noise_std_m · N(0, 1)`` from
    ``np.random.default_rng([seed, sample, RANGE_STREAM])``.
    """
    noise = np.random.default_rng([int(seed), int(sample), RANGE_STREAM]).normal()
    return float(np.clip(d + params.range_noise_std_m * noise, 0.0, params.max_range_m))


def cylinder_range_reading(
    q: np.ndarray,
    params: ObstacleAvoidanceParams,
    cylinders: Sequence[tuple[Sequence[float], float, float]],
    robot: Robot | str | None = None,
) -> tuple[float, float]:
    """(d, α) the laser reads from q for vertical cylinders ``(center_xy, radius, height)``;
    the laser where ``params`` put it, else where ``robot``'s description does.

    The plain-geometry counterpart of :class:`RangeSensor` (no SceneGraph).
    """
    params = params.for_robot(robot)
    p_WL, psi = laser_origin(q, params.laser_offset_x_m, params.laser_height_m)
    points = [nearest_point_on_cylinder(p_WL, c, r, h) for c, r, h in cylinders]
    return nearest_reading(p_WL, psi, points, params.fov_rad, params.max_range_m)


# --------------------------------------------------------------------------------------------
# Drake shell
# --------------------------------------------------------------------------------------------


def is_obstacle_geometry(inspector, geometry_id: GeometryId, prefix: str) -> bool:
    """True if the geometry's (or its frame's) model-instance scope starts with ``prefix``."""
    names = (inspector.GetName(geometry_id), inspector.GetName(inspector.GetFrameId(geometry_id)))
    return any(name.split("::")[0].startswith(prefix) for name in names)


class RangeSensor(LeafSystem):
    """The platform's laser rangefinder: nearest obstacle distance and incidence.

    Input ports
    -----------
    geometry_query : abstract ``QueryObject`` (SceneGraph's query output).
    q : (num_q) ``[x, y, ψ, θ1 … θn]``; only the platform pose is used.

    Output ports (discrete state, sampled at ``params.rate_hz``)
    -----------------------------------------------------------
    distance_m : (1) d (m); ``max_range_m`` when nothing is in range and view.
    incidence_rad : (1) α (rad), positive to the platform's right (module
        docstring); 0 when nothing is seen.

    Parameters
    ----------
    params : ObstacleAvoidanceParams (laser geometry, rate, range).
    obstacle_geometry_ids : the obstacles' proximity geometries; if None,
        every proximity geometry whose scoped name (or frame name) begins with
        ``params.obstacle_prefix`` (e.g. ``obstacle::obstacle_collision``). The
        robot's own geometry, the floor and the target are thereby ignored.
    seed : seed of the range noise (``params.range_noise_std_m``):
        :func:`range_noise_m`.
    robot : the robot whose ``q`` the sensor reads (None: the default robot).
    """

    def __init__(
        self,
        params: ObstacleAvoidanceParams,
        obstacle_geometry_ids: Sequence[GeometryId] | None = None,
        seed: int = 0,
        robot: Robot | str | None = None,
    ):
        super().__init__()
        params = params.for_robot(robot)
        params.validate()
        self._params = params
        self._seed = int(seed)
        self._ids = None if obstacle_geometry_ids is None else set(obstacle_geometry_ids)
        # Whether a geometry is an obstacle, by id: a memo of is_obstacle_geometry (the
        # names of the scene's geometries do not change), not state.
        self._is_obstacle: dict[GeometryId, bool] = {}
        self._query = self.DeclareAbstractInputPort("geometry_query", Value(QueryObject()))
        self._q = self.DeclareVectorInputPort("q", as_robot(robot).num_q)
        self._d = self.DeclareDiscreteState(BasicVector([params.max_range_m]))
        self._alpha = self.DeclareDiscreteState(BasicVector([0.0]))
        self.DeclareStateOutputPort("distance_m", self._d)
        self.DeclareStateOutputPort("incidence_rad", self._alpha)
        self.DeclarePeriodicDiscreteUpdateEvent(
            1.0 / params.rate_hz, params.offset_s, self._update
        )
        self.DeclareInitializationDiscreteUpdateEvent(self._update)

    def _obstacle_points(self, query: QueryObject, p_WL: np.ndarray) -> list[np.ndarray]:
        """Nearest points (W) of the obstacle geometries within the maximum range."""
        points = []
        for result in query.ComputeSignedDistanceToPoint(p_WL, self._params.max_range_m):
            gid = result.id_G
            if self._ids is not None:
                if gid not in self._ids:
                    continue
            elif not self._obstacle(query, gid):
                continue
            if result.distance <= 0:
                points.append(p_WL.copy())  # laser inside the obstacle: d = 0
            else:
                points.append(query.GetPoseInWorld(gid).multiply(result.p_GN))
        return points

    def _obstacle(self, query: QueryObject, gid: GeometryId) -> bool:
        known = self._is_obstacle.get(gid)
        if known is None:
            known = is_obstacle_geometry(query.inspector(), gid, self._params.obstacle_prefix)
            self._is_obstacle[gid] = known
        return known

    def _update(self, context: Context, discrete_state) -> EventStatus:
        p = self._params
        query = self._query.Eval(context)
        p_WL, psi = laser_origin(self._q.Eval(context), p.laser_offset_x_m, p.laser_height_m)
        d, alpha = nearest_reading(
            p_WL, psi, self._obstacle_points(query, p_WL), p.fov_rad, p.max_range_m
        )
        if p.range_noise_std_m > 0 and d < p.max_range_m:
            sample = round((context.get_time() - p.offset_s) * p.rate_hz) + 1
            d = noisy_range_m(d, p, self._seed, max(sample, 0))
        discrete_state.set_value(self._d, np.array([d]))
        discrete_state.set_value(self._alpha, np.array([alpha]))
        return EventStatus.Succeeded()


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
