"""The platform's laser rangefinder: the nearest obstacle's distance and incidence.

:class:`RangeSensor` plays the role of the Pioneer's laser. It queries only the scene's
obstacle geometries, never the robot's own (whose meshes may not support a distance
query): from SceneGraph their poses and shapes, and the nearest point of each shape to
the laser origin in closed form (:func:`nearest_point_on_shape`: cylinders, boxes,
spheres). It reports the nearest of these witness points that lies in the field of
view: d is the Euclidean distance |p_LN| (0 when L is inside an obstacle) and α the
bearing of N from L, clockwise from the platform's forward axis (positive to its right;
:mod:`mmvs_drake.control.obstacle_avoidance` states the convention). For the vertical
cylinders of ``models.add_obstacle`` taller than the laser this equals the reading of a
planar scanning laser; docs/paper.md#the-range-sensor says why witness points, not rays.
The laser's pose on the platform is the robot's (its description's ``laser``).
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from pydrake.common.value import Value
from pydrake.geometry import Box, Cylinder, GeometryId, QueryObject, Role, Sphere
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import require_nonnegative, require_offset, require_positive
from mmvs_drake.robot.description import Robot


@dataclass
class RangeSensorParams:
    """The laser's field of view, range, rate and noise (its pose is the robot's).

    Attributes
    ----------
    fov_rad : field of view centred forward (rad), ≤ π.
    max_range_m : maximum range (m); the reading when nothing is seen.
    obstacle_prefix : geometries whose model instance (scoped name) starts with it are
        obstacles.
    range_noise_std_m : standard deviation (m) of the Gaussian noise of the distance d
        (a fault; 0: off), seeded by the scenario's seed.
    rate_hz : sample rate (Hz).
    offset_s : time of the first periodic update (s), 0 <= offset_s < 1/rate_hz.
    """

    fov_rad: float = float(np.pi)
    max_range_m: float = 8.0
    obstacle_prefix: str = "obstacle"
    range_noise_std_m: float = 0.0
    rate_hz: float = 30.0
    offset_s: float = 0.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "range_sensor") -> None:
        """Raise ``ValueError`` naming the field (``"<prefix>.fov_rad …"``) on bad values."""
        require_positive(f"{prefix}.fov_rad", self.fov_rad)
        if self.fov_rad > np.pi + 1e-12:
            raise ValueError(f"{prefix}.fov_rad must be <= π, got {self.fov_rad!r}")
        require_positive(f"{prefix}.max_range_m", self.max_range_m)
        if not isinstance(self.obstacle_prefix, str) or not self.obstacle_prefix:
            raise ValueError(
                f"{prefix}.obstacle_prefix must be a non-empty string, "
                f"got {self.obstacle_prefix!r}"
            )
        require_nonnegative(f"{prefix}.range_noise_std_m", self.range_noise_std_m)
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        require_offset(f"{prefix}.offset_s", self.offset_s, self.rate_hz)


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


def nearest_point_on_shape(shape, p_GQ: np.ndarray) -> np.ndarray:
    """Nearest point (in the geometry's frame G, m) of a solid shape to a point Q (in G).

    Drake's shapes in their own frames: a ``Cylinder`` about +z centred on G's origin, a
    ``Box`` centred on it, a ``Sphere``. For Q inside the shape, Q itself (distance 0).

    Raises
    ------
    ValueError
        For another shape (the obstacles are cylinders, boxes or spheres).
    """
    p = np.asarray(p_GQ, dtype=float)
    if isinstance(shape, Cylinder):
        r, half = shape.radius(), 0.5 * shape.length()
        radial = np.linalg.norm(p[:2])
        xy = p[:2] * (r / radial) if radial > r else p[:2]
        return np.array([xy[0], xy[1], np.clip(p[2], -half, half)])
    if isinstance(shape, Box):
        half = 0.5 * np.array([shape.width(), shape.depth(), shape.height()])
        return np.clip(p, -half, half)
    if isinstance(shape, Sphere):
        d = np.linalg.norm(p)
        return p * (shape.radius() / d) if d > shape.radius() else p
    raise ValueError(
        f"range sensor: an obstacle's shape must be a Cylinder, Box or Sphere, got "
        f"{type(shape).__name__}"
    )


#: Third entry of the seed of the range noise.
RANGE_STREAM = 2


def noisy_range_m(d: float, params: RangeSensorParams, seed: int, sample: int) -> float:
    """The distance d (m) plus the laser's noise of reading ``sample`` (>= 0), in [0, max range].

    The noise is ``range_noise_std_m · N(0, 1)`` from
    ``np.random.default_rng([seed, sample, RANGE_STREAM])``.
    """
    noise = np.random.default_rng([int(seed), int(sample), RANGE_STREAM]).normal()
    return float(np.clip(d + params.range_noise_std_m * noise, 0.0, params.max_range_m))


def cylinder_range_reading(
    q: np.ndarray,
    params: RangeSensorParams,
    cylinders: Sequence[tuple[Sequence[float], float, float]],
    robot: Robot,
) -> tuple[float, float]:
    """(d, α) the laser of ``robot`` reads from q for vertical cylinders
    ``(center_xy, radius, height)``.

    The plain-geometry counterpart of :class:`RangeSensor` (no SceneGraph).
    """
    laser = robot.description.laser
    p_WL, psi = laser_origin(q, laser.offset_x_m, laser.height_m)
    points = [nearest_point_on_cylinder(p_WL, c, r, h) for c, r, h in cylinders]
    return nearest_reading(p_WL, psi, points, params.fov_rad, params.max_range_m)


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
    params : RangeSensorParams (field of view, range, rate, noise).
    obstacle_geometry_ids : the obstacles' proximity geometries; if None,
        every proximity geometry whose scoped name (or frame name) begins with
        ``params.obstacle_prefix`` (e.g. ``obstacle::obstacle_collision``). The
        robot's own geometry, the floor and the target are thereby ignored.
    seed : seed of the range noise (``params.range_noise_std_m``):
        :func:`noisy_range_m`.
    robot : the robot whose ``q`` the sensor reads; the laser sits at its description's
        ``laser`` pose.
    """

    def __init__(
        self,
        params: RangeSensorParams,
        robot: Robot,
        obstacle_geometry_ids: Sequence[GeometryId] | None = None,
        seed: int = 0,
    ):
        super().__init__()
        params.validate()
        self._params = params
        self._laser = robot.description.laser
        self._seed = int(seed)
        self._ids = None if obstacle_geometry_ids is None else set(obstacle_geometry_ids)
        # The obstacles' geometries found by name: a memo of is_obstacle_geometry (the
        # scene's geometries do not change), not state.
        self._found: list[GeometryId] | None = None
        self._query = self.DeclareAbstractInputPort("geometry_query", Value(QueryObject()))
        self._q = self.DeclareVectorInputPort("q", robot.num_q)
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
        inspector = query.inspector()
        for gid in self._obstacle_ids(query):
            X_WG = query.GetPoseInWorld(gid)
            p_GL = X_WG.inverse().multiply(p_WL)
            p_WN = X_WG.multiply(nearest_point_on_shape(inspector.GetShape(gid), p_GL))
            if np.linalg.norm(p_WN - p_WL) <= self._params.max_range_m:
                points.append(p_WN)
        return points

    def _obstacle_ids(self, query: QueryObject) -> list[GeometryId]:
        """The obstacles' proximity geometries (given, or found by name once: the scene's
        geometries do not change)."""
        if self._ids is not None:
            return sorted(self._ids, key=lambda gid: gid.get_value())
        if self._found is None:
            inspector = query.inspector()
            self._found = [
                gid
                for gid in inspector.GetAllGeometryIds(Role.kProximity)
                if is_obstacle_geometry(inspector, gid, self._params.obstacle_prefix)
            ]
        return self._found

    def _update(self, context: Context, discrete_state) -> EventStatus:
        p = self._params
        query = self._query.Eval(context)
        laser = self._laser
        p_WL, psi = laser_origin(self._q.Eval(context), laser.offset_x_m, laser.height_m)
        d, alpha = nearest_reading(
            p_WL, psi, self._obstacle_points(query, p_WL), p.fov_rad, p.max_range_m
        )
        if p.range_noise_std_m > 0 and d < p.max_range_m:
            sample = round((context.get_time() - p.offset_s) * p.rate_hz) + 1
            d = noisy_range_m(d, p, self._seed, max(sample, 0))
        discrete_state.set_value(self._d, np.array([d]))
        discrete_state.set_value(self._alpha, np.array([alpha]))
        return EventStatus.Succeeded()
