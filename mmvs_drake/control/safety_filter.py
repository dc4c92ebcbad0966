"""The safety filter: the guarantee beneath every controller, on the station's ``v_ref``.

Whatever drives the station, its ``v_ref`` goes through this block before the robot's
servos (:mod:`mmvs_drake.scenarios.station`). The block changes a reference only where a
constraint would otherwise be violated (docs/paper.md#safety-filter):

- **velocity**: ``|v| ≤`` the robot's limits;
- **acceleration**: v moves by at most ``a·T`` from one sample of the filter to the next
  (T its period);
- **joint limits**: θ̇ toward a limit at most ``sqrt(2 a (θ_lim − θ − θ̇_max T))``, so that
  a joint braking at its acceleration limit stops before its limit;
- **clearance**: a control barrier function on the base's velocity. The laser's reading
  (d, α) of a convex obstacle gives the supporting half-plane through its nearest point,
  which holds the obstacle; h = (distance of the footprint to that half-plane) − d_safe
  is a lower bound of the clearance. ``ḣ + γ h ≥ 0`` is one linear constraint on
  ``[u, (v_y,) ω]``, solved with the boxes above in closed form (a projection). The
  half-plane and the last ``memory_readings`` points the laser read are kept in the
  odometry's world frame: between readings h follows the odometry, and an obstacle that
  has left the laser's field of view (beside or behind it) still bounds the base by its
  remembered points (the constraint is the one of least h);
- **stale inputs** (a watchdog on the sensor ports themselves): a camera whose
  ``frame_index`` has not advanced for ``stale_frames`` frames, an odometry with a
  non-finite q or v, a laser whose reading is non-finite or has not changed over
  ``stale_frames`` frames while the odometry moved, and a non-finite ``v_ref``: the
  reference becomes 0, reached at the acceleration limit, until the input is fresh.

It reads only the station's sensors (q, v from the odometry, the laser's reading, the
camera's frame index), never the truth. The maths are the functions below (plain numpy);
:class:`SafetyFilter` is the thin Drake adapter.
"""

# No `from __future__ import annotations`: yaml_load_typed reads field types at run time.
import math
from dataclasses import dataclass
from typing import Optional

import numpy as np
from pydrake.systems.framework import BasicVector, Context, EventStatus, LeafSystem

from mmvs_drake.checks import require_nonnegative, require_offset, require_positive
from mmvs_drake.robot.description import Robot
from mmvs_drake.robot.limits import RobotLimits

#: Bits of the ``active`` output: which constraint changed the reference.
VELOCITY, ACCELERATION, JOINT_LIMIT, CLEARANCE, STOP = 1, 2, 4, 8, 16
#: Bits of the ``stale`` output: which input is stale.
STALE_CAMERA, STALE_ODOMETRY, STALE_LASER, STALE_COMMAND = 1, 2, 4, 8
#: The base's lag behind a ramp of its reference, in time constants of its χ: 2 for the
#: servos' double pole (a first-order lag: 1).
LAG_FACTOR = 2.0
#: How much dearer a change of the yaw rate is than one of a translation (relative to
#: their limits) in the filter's projection.
TURN_COST = 100.0
#: Relative slack of the boxes, so that a reference already within a limit (up to
#: rounding) passes bit for bit.
_SLACK = 1e-9


@dataclass
class SafetyFilterParams:
    """The safety filter's settings (the scenario's ``safety_filter``); the robot-sized
    values are derived from the robot when left ``null`` (:func:`derived_gains`).

    Attributes
    ----------
    enabled : whether it acts (false: ``v_ref`` passes unchanged; an ablation).
    clearance : whether the clearance constraint (the barrier function) acts.
    joint_limits : whether the joints' braking rule acts.
    watchdog : whether stale inputs stop the robot.
    rate_hz : its sample rate (Hz); its samples fall on the command stage of the loop.
    gamma_per_s : γ of ``ḣ + γ h ≥ 0`` (1/s); null: ``1/(4 τ_lag)`` with ``τ_lag = 2 τ``,
        τ the slowest time constant of the base's translational velocity response (its
        reference χ; the servos' double pole lags a ramp by twice a first-order lag's
        τ), so that the base, lagging its reference, does not overshoot h = 0 (the lag and
        the barrier make an overdamped pair); and at most ``0.5 min a_i / v_i`` (a brake
        from top speed within half the acceleration limit).
    d_safe_m : the clearance kept (m); null: the distance the base needs to stop from
        its top speed at its acceleration limit (``max v_i² / (2 a_i)``, translation).
    memory_readings : how many of the laser's last readings (points of an obstacle) it
        keeps in the odometry's frame.
    stale_frames : frames (the camera's period) without a new frame, or without a new
        laser reading while the odometry moved, after which the input is stale.
    startup_s : the time (s) the camera has for its first frame.
    """

    enabled: bool = True
    clearance: bool = True
    joint_limits: bool = True
    watchdog: bool = True
    rate_hz: float = 100.0
    gamma_per_s: Optional[float] = None
    d_safe_m: Optional[float] = None
    memory_readings: int = 50
    stale_frames: int = 3
    startup_s: float = 1.0

    def __post_init__(self) -> None:
        self.validate()

    def validate(self, prefix: str = "safety_filter") -> None:
        """Raise ``ValueError`` naming the first invalid field."""
        for name in ("enabled", "clearance", "joint_limits", "watchdog"):
            if not isinstance(getattr(self, name), bool):
                raise ValueError(f"{prefix}.{name} must be true or false")
        require_positive(f"{prefix}.rate_hz", self.rate_hz)
        if self.gamma_per_s is not None:
            require_positive(f"{prefix}.gamma_per_s", self.gamma_per_s)
        if self.d_safe_m is not None:
            require_nonnegative(f"{prefix}.d_safe_m", self.d_safe_m)
        for name in ("stale_frames", "memory_readings"):
            value = getattr(self, name)
            if isinstance(value, bool) or not isinstance(value, int) or value < 1:
                raise ValueError(f"{prefix}.{name} must be an integer >= 1, got {value!r}")
        require_positive(f"{prefix}.startup_s", self.startup_s)


@dataclass(frozen=True)
class FilterGains:
    """The filter's values for one robot (:func:`derived_gains`)."""

    gamma_per_s: float
    d_safe_m: float


def translation_channels(robot: Robot) -> list[int]:
    """Indices of the base's translational velocities in v: [u] or [u, v_y]."""
    return [0, 1] if robot.holonomic else [0]


def platform_time_constants(robot: Robot) -> np.ndarray:
    """Time constants (s) of the base's velocity channels in the robot's reference χ:
    θ1/θ4 (u), θ2/θ6 (ω) of the Martins model; χ1/χ9, χ2/χ10, χ3/χ11 (u, v_y, ω) of the
    omnidirectional one (the inertia over the static gain of each channel)."""
    chi = robot.reference_chi()
    if robot.holonomic:
        return chi[[0, 1, 2]] / chi[[8, 9, 10]]
    return chi[[0, 1]] / chi[[3, 5]]


def derived_gains(params: SafetyFilterParams, robot: Robot, limits: RobotLimits) -> FilterGains:
    """γ and d_safe: the params' where given, else the robot's (:class:`SafetyFilterParams`)."""
    k = translation_channels(robot)
    v, a = np.asarray(limits.velocity)[k], np.asarray(limits.acceleration)[k]
    tau = float(np.max(platform_time_constants(robot)[k]))
    gamma = params.gamma_per_s
    if gamma is None:
        gamma = min(1.0 / (4.0 * LAG_FACTOR * tau), 0.5 * float(np.min(a / v)))
    d_safe = params.d_safe_m if params.d_safe_m is not None else float(np.max(v**2 / (2 * a)))
    return FilterGains(gamma, d_safe)


# --------------------------------------------------------------------------------------------
# Functional core (plain numpy)
# --------------------------------------------------------------------------------------------

#: Smoothing (in the normal's components) of the footprint's support function at its
#: corners: the support of a rectangle has kinks, ``sqrt(n² + ε²)`` rounds them (and
#: overestimates the support by at most ``(a + b) ε``: conservative).
SUPPORT_EPS = 0.05


def footprint_support(n_P: np.ndarray, half_extents: np.ndarray) -> tuple[float, float]:
    """Support of the footprint rectangle about P in the direction ``n_P`` (unit, in P),
    smoothed at its corners, and its derivative with respect to the angle of ``n_P``.

    ``s = a sqrt(n_x² + ε²) + b sqrt(n_y² + ε²)`` (≥ ``max_p n_P·p`` over the footprint).
    """
    a, b = float(half_extents[0]), float(half_extents[1])
    nx, ny = float(n_P[0]), float(n_P[1])
    rx, ry = math.hypot(nx, SUPPORT_EPS), math.hypot(ny, SUPPORT_EPS)
    return a * rx + b * ry, nx * ny * (b / ry - a / rx)


@dataclass(frozen=True)
class HalfPlane:
    """The supporting half-plane of the obstacle last seen, in the odometry's world frame W:
    the obstacle lies in ``{x : n_W·x ≥ c}``; ``point_W`` is the laser's nearest point."""

    n_W: tuple[float, float]
    c: float
    point_W: tuple[float, float]


def laser_point(q: np.ndarray, d: float, alpha: float, laser_x_m: float) -> np.ndarray:
    """The point (x, y in W, m) a laser at ``laser_x_m`` ahead of P reads at (d, α), α
    clockwise from the platform's +x (the range sensor's convention)."""
    x, y, psi = (float(c) for c in q[:3])
    bearing = psi - alpha
    return np.array(
        [
            x + laser_x_m * math.cos(psi) + d * math.cos(bearing),
            y + laser_x_m * math.sin(psi) + d * math.sin(bearing),
        ]
    )


def half_plane_of_reading(q: np.ndarray, d: float, alpha: float, laser_x_m: float) -> HalfPlane:
    """The half-plane through the nearest point N of a reading, normal from the laser to N
    (a convex obstacle lies beyond it)."""
    psi = float(q[2])
    bearing = psi - alpha
    n = (math.cos(bearing), math.sin(bearing))
    point = laser_point(q, d, alpha, laser_x_m)
    return HalfPlane(
        n, float(n[0] * point[0] + n[1] * point[1]), (float(point[0]), float(point[1]))
    )


def barrier(q: np.ndarray, plane: HalfPlane, half_extents: np.ndarray, d_safe: float):
    """h (m) and the gradient g of ḣ with respect to the base velocity ``[u, v_y, ω]``
    (in P): ``ḣ = g·v``.

    h = c − n_W·p_WP − s(n_P) − d_safe, the distance of the footprint to the half-plane
    less d_safe; ``ḣ = −(n_x u + n_y v_y) + ω ds/dβ`` (the half-plane fixed in W, n_P
    turning at −ω). ``ḣ + γ h ≥ 0`` is then ``−g·v ≤ γ h``.
    """
    x, y, psi = (float(c) for c in q[:3])
    cp, sp = math.cos(psi), math.sin(psi)
    nWx, nWy = plane.n_W
    nx, ny = cp * nWx + sp * nWy, -sp * nWx + cp * nWy
    s, ds = footprint_support(np.array([nx, ny]), half_extents)
    h = plane.c - (nWx * x + nWy * y) - s - d_safe
    return h, np.array([-nx, -ny, ds])


def point_barrier(q: np.ndarray, points_W: np.ndarray, half_extents: np.ndarray, d_safe: float):
    """h (m) and the gradient g of ``ḣ = g·[u, v_y, ω]`` for the remembered point nearest
    to the footprint: h = its distance to the footprint rectangle less d_safe.

    With p the point in P, c its nearest point of the footprint and n = (p − c)/|p − c|,
    ``ḣ = −n·(v_P + ω ẑ × c)`` (the point fixed in W). None without points.
    """
    if points_W.shape[0] == 0:
        return None
    x, y, psi = (float(c) for c in q[:3])
    cp, sp = math.cos(psi), math.sin(psi)
    dx, dy = points_W[:, 0] - x, points_W[:, 1] - y
    px, py = cp * dx + sp * dy, -sp * dx + cp * dy
    cx = np.clip(px, -half_extents[0], half_extents[0])
    cy = np.clip(py, -half_extents[1], half_extents[1])
    dist = np.hypot(px - cx, py - cy)
    k = int(np.argmin(dist))
    if dist[k] > 1e-9:
        nx, ny = (px[k] - cx[k]) / dist[k], (py[k] - cy[k]) / dist[k]
    else:  # a point inside the footprint: away from its centre
        r = max(math.hypot(px[k], py[k]), 1e-9)
        nx, ny = px[k] / r, py[k] / r
    g = np.array([-nx, -ny, nx * cy[k] - ny * cx[k]])
    return float(dist[k]) - d_safe, g


class ObstacleMemory:
    """What the filter keeps of the laser's readings, in the odometry's world frame: the
    half-plane of the current reading (None when nothing is read) and the points of its
    last ``size`` readings (a ring). As a flat vector (:meth:`vector`) it is discrete state.
    """

    HEADER = 9  # plane (n_W 2, c, point 2), last (d, α), next slot, count

    def __init__(self, size: int, x: np.ndarray | None = None):
        self.size = size
        if x is None:
            x = np.full(self.HEADER + 2 * size, np.nan)
            x[7:9] = 0.0
        self.plane = None if not np.isfinite(x[0]) else HalfPlane(
            (float(x[0]), float(x[1])), float(x[2]), (float(x[3]), float(x[4]))
        )  # fmt: skip
        self.last = (float(x[5]), float(x[6]))
        self.next, self.count = int(x[7]), int(x[8])
        self.points = x[self.HEADER :].reshape(size, 2).copy()

    def vector(self) -> np.ndarray:
        plane = self.plane
        head = [math.nan] * 5 if plane is None else [*plane.n_W, plane.c, *plane.point_W]
        return np.concatenate([head, [*self.last, self.next, self.count], self.points.ravel()])

    def seen(self) -> np.ndarray:
        """The remembered points (count × 2)."""
        return self.points[: self.count]

    def read(self, q: np.ndarray, d: float, alpha: float, range_m: float, laser_x_m: float):
        """Take a reading in: a new one (d, α) of an obstacle (d < range) gives the half-plane
        and a remembered point; one that sees nothing drops the half-plane (the points stay);
        a non-finite one changes nothing (the watchdog stops the robot)."""
        if not (math.isfinite(d) and math.isfinite(alpha)) or (d, alpha) == self.last:
            return
        self.last = (d, alpha)
        if d >= range_m:
            self.plane = None
            return
        self.plane = half_plane_of_reading(q, d, alpha, laser_x_m)
        self.points[self.next] = self.plane.point_W
        self.next = (self.next + 1) % self.size
        self.count = min(self.count + 1, self.size)


def clearance_barrier(
    q: np.ndarray, memory: ObstacleMemory, half_extents: np.ndarray, d_safe: float
):
    """(h, g) of the least h among the current half-plane and the remembered points
    (:func:`barrier`, :func:`point_barrier`), or None when nothing was seen."""
    candidates = []
    if memory.plane is not None:
        candidates.append(barrier(q, memory.plane, half_extents, d_safe))
    nearest = point_barrier(q, memory.seen(), half_extents, d_safe)
    if nearest is not None:
        candidates.append(nearest)
    return min(candidates, key=lambda c: c[0]) if candidates else None


def barrier_bound(h: float, approach_mps: float, gains: FilterGains) -> float:
    """The bound b of the constraint ``a·v ≤ b`` on the commanded approach speed a·v:
    ``γ h``, less the excess of the measured approach speed over it (a base that lags its
    reference, or creeps at low speed, is asked to brake harder by as much)."""
    allowed = gains.gamma_per_s * h
    return allowed - max(0.0, approach_mps - allowed)


def braking_bounds(
    theta: np.ndarray,
    lower: np.ndarray,
    upper: np.ndarray,
    acceleration: np.ndarray,
    rate_limit: np.ndarray,
    period_s: float,
) -> tuple[np.ndarray, np.ndarray]:
    """Joint rate bounds (n, rad/s) that let each joint stop before its limits.

    A joint at distance D from a limit that brakes at a stops within it from
    ``sqrt(2 a D)``; D is reduced by one period's travel at the rate limit (the joint
    moves for up to a period before the next sample).
    """
    travel = np.asarray(rate_limit) * period_s
    a = np.asarray(acceleration)
    hi = np.sqrt(2.0 * a * np.maximum(np.asarray(upper) - theta - travel, 0.0))
    lo = -np.sqrt(2.0 * a * np.maximum(theta - np.asarray(lower) - travel, 0.0))
    return lo, hi


def project_box_halfspace(
    v_ref: np.ndarray,
    lo: np.ndarray,
    hi: np.ndarray,
    a: np.ndarray | None = None,
    b: float = math.inf,
    weights: np.ndarray | None = None,
) -> tuple[np.ndarray, bool]:
    """The point of ``{lo ≤ v ≤ hi, a·v ≤ b}`` nearest to ``v_ref`` (weighted norm
    ``Σ w_i (v_i − v_ref,i)²``), and whether the half-space was active.

    KKT: ``v(λ) = clip(v_ref − λ a / w, lo, hi)`` with λ ≥ 0, and ``a·v(λ)`` is
    non-increasing in λ: λ = 0 if ``a·v(0) ≤ b``, else the root of ``a·v(λ) = b``
    (piecewise linear, found exactly between its breakpoints). When the box holds no
    point of the half-space the box's point of least ``a·v`` nearest to v_ref is
    returned (``λ → ∞``). An empty box (lo > hi) is ``hi`` where it is crossed.
    """
    lo = np.minimum(lo, hi)
    v0 = np.clip(v_ref, lo, hi)
    if a is None or not math.isfinite(b) or float(a @ v0) <= b:
        return v0, False
    w = np.ones_like(v_ref) if weights is None else np.asarray(weights, dtype=float)
    step = a / w
    moving = step != 0.0
    # The λ at which a component leaves one bound and reaches the other (it moves towards
    # lo where step > 0): g is linear between them.
    with np.errstate(divide="ignore", invalid="ignore"):
        kinks = np.concatenate([((v_ref - lo) / step)[moving], ((v_ref - hi) / step)[moving]])
    breaks = np.unique(np.concatenate([[0.0], np.maximum(kinks, 0.0)]))
    values = [float(a @ np.clip(v_ref - lam * step, lo, hi)) for lam in breaks]
    if values[-1] > b:
        return np.clip(v_ref - (breaks[-1] + 1.0) * step, lo, hi), True
    k = int(np.argmax(np.asarray(values) <= b))
    lam0, lam1, g0, g1 = breaks[k - 1], breaks[k], values[k - 1], values[k]
    lam = lam1 if g0 == g1 else lam0 + (g0 - b) * (lam1 - lam0) / (g0 - g1)
    return np.clip(v_ref - lam * step, lo, hi), True


@dataclass
class Constraints:
    """What a sample of the filter holds until the next: the boxes, the half-space on the
    base, and the stop."""

    velocity: np.ndarray
    accel_lo: np.ndarray
    accel_hi: np.ndarray
    joint_lo: np.ndarray
    joint_hi: np.ndarray
    cbf_a: np.ndarray
    cbf_b: float
    stop: bool


def filtered_command(
    v_ref: np.ndarray, c: Constraints, num_platform_v: int, holonomic: bool, weights
) -> tuple[np.ndarray, int, float]:
    """The servo command of a request under the held constraints, the bits of the
    constraints that changed it, and the change (max over channels of |Δv|/limit)."""
    request = np.where(np.isfinite(v_ref), v_ref, 0.0)
    if c.stop:
        request = np.zeros_like(request)
    p = num_platform_v
    lo = np.maximum(-c.velocity, c.accel_lo)
    hi = np.minimum(c.velocity, c.accel_hi)
    lo[p:], hi[p:] = np.maximum(lo[p:], c.joint_lo), np.minimum(hi[p:], c.joint_hi)
    base = [0, 1, 2] if holonomic else [0, 2]
    a_base = c.cbf_a[base]
    out = np.clip(request, lo, hi)
    active = False
    if math.isfinite(c.cbf_b):
        out[:p], active = project_box_halfspace(
            request[:p], lo[:p], hi[:p], a_base, c.cbf_b, weights[:p]
        )
    bits = STOP if c.stop or not np.all(np.isfinite(v_ref)) else 0
    slack = _SLACK * c.velocity
    if np.any(np.abs(request) > c.velocity + slack):
        bits |= VELOCITY
    if np.any(request < c.accel_lo - slack) or np.any(request > c.accel_hi + slack):
        bits |= ACCELERATION
    joints = request[p:]
    if np.any(joints < c.joint_lo - slack[p:]) or np.any(joints > c.joint_hi + slack[p:]):
        bits |= JOINT_LIMIT
    if active:
        bits |= CLEARANCE
    if bits == 0:
        return np.array(v_ref, dtype=float), 0, 0.0
    return out, bits, float(np.max(np.abs(out - request) / c.velocity))


# --------------------------------------------------------------------------------------------
# The watchdog's state and one sample of the filter
# --------------------------------------------------------------------------------------------


@dataclass
class Watch:
    """The watchdog's memory: when each input last changed."""

    frame_index: float = -1.0
    frame_time_s: float = 0.0
    seen_frame: bool = False
    laser: tuple[float, float] = (math.nan, math.nan)
    laser_pose: tuple[float, float, float] = (0.0, 0.0, 0.0)
    laser_time_s: float = 0.0
    laser_stuck: bool = False


def stale_bits(
    t: float,
    q: np.ndarray,
    v: np.ndarray,
    d: float,
    alpha: float,
    frame_index: float,
    watch: Watch,
    frame_period_s: float,
    params: SafetyFilterParams,
    max_range_m: float,
) -> int:
    """The bits of the stale inputs at time t, updating ``watch`` (see the module docstring).

    A laser reading is stuck when it has not changed for ``stale_frames`` frames while the
    odometry moved the base by 1 cm or 0.01 rad; it stays stuck until it changes. A reading
    at the laser's range (nothing seen) is never stuck: it does not change in open space.
    """
    bits = 0
    window = params.stale_frames * frame_period_s
    if not math.isfinite(frame_index):
        bits |= STALE_CAMERA
    elif frame_index != watch.frame_index:
        watch.frame_index, watch.frame_time_s = frame_index, t
        watch.seen_frame = watch.seen_frame or frame_index >= 0
    if watch.seen_frame and t - watch.frame_time_s > window + 1e-9:
        bits |= STALE_CAMERA
    if not watch.seen_frame and t > params.startup_s:
        bits |= STALE_CAMERA
    if not (np.all(np.isfinite(q)) and np.all(np.isfinite(v))):
        bits |= STALE_ODOMETRY
    if not (math.isfinite(d) and math.isfinite(alpha)):
        bits |= STALE_LASER
    elif (d, alpha) != watch.laser:
        watch.laser, watch.laser_time_s, watch.laser_stuck = (d, alpha), t, False
        if np.all(np.isfinite(q[:3])):
            watch.laser_pose = tuple(float(c) for c in q[:3])
    elif d < max_range_m and not watch.laser_stuck and np.all(np.isfinite(q[:3])):
        x0, y0, psi0 = watch.laser_pose
        moved = math.hypot(q[0] - x0, q[1] - y0) > 0.01 or abs(q[2] - psi0) > 0.01
        watch.laser_stuck = moved and t - watch.laser_time_s > window + 1e-9
    if watch.laser_stuck:
        bits |= STALE_LASER
    return bits


class SafetyFilter(LeafSystem):
    """The safety filter (module docstring) as a Drake system.

    Input ports
    -----------
    v_ref : (num_v) the controller's references.
    q : (num_q), v : (num_v) the odometry's.
    range_distance_m, range_incidence_rad : (1 each) the laser's reading.
    frame_index : (1) the camera's frame index.

    Output ports
    ------------
    v_cmd : (num_v) the references the servos get: ``v_ref`` where no constraint acts.
    active : (1) the bits of the constraints that changed it (0: none; :data:`VELOCITY` …).
    amount : (1) the change, max over channels of |Δv| / the velocity limit.
    stale : (1) the bits of the stale inputs (:data:`STALE_CAMERA` …).

    ``v_cmd`` depends on ``v_ref`` and the state only: the constraints are computed at each
    sample (period T = 1/rate_hz, offset ``offset_s``) from the sensors and held until the
    next, so the servos, which read v_cmd at every plant step, do not make it recompute.
    """

    def __init__(
        self,
        params: SafetyFilterParams,
        robot: Robot,
        limits: RobotLimits,
        frame_period_s: float,
        max_range_m: float,
        offset_s: float = 0.0,
    ):
        super().__init__()
        params.validate()
        require_offset("safety_filter offset", offset_s, params.rate_hz)
        self._params, self._robot = params, robot
        self._gains = derived_gains(params, robot, limits)
        self._period = 1.0 / params.rate_hz
        self._frame_period = float(frame_period_s)
        self._range = float(max_range_m)
        self._velocity = np.asarray(limits.velocity, dtype=float)
        self._acceleration = np.asarray(limits.acceleration, dtype=float)
        self._joint_lower = np.asarray(limits.joint_lower_rad, dtype=float)
        self._joint_upper = np.asarray(limits.joint_upper_rad, dtype=float)
        # Changes are measured relative to the limits, a turn TURN_COST times dearer: the
        # filter slows or slides the base rather than swinging its corners round.
        self._weights = 1.0 / self._velocity**2
        self._weights[robot.num_platform_v - 1] *= TURN_COST
        step = self._acceleration / params.rate_hz
        self._velocity_list = (self._velocity * (1 + _SLACK)).tolist()
        self._step_list = (step * (1 + _SLACK)).tolist()
        self._half = np.asarray(robot.description.footprint_half_extents_m, dtype=float)
        self._laser_x = float(robot.description.laser.offset_x_m)
        nv, p = robot.num_v, robot.num_platform_v
        self._nv, self._p = nv, p
        self._v_ref = self.DeclareVectorInputPort("v_ref", nv)
        self._q = self.DeclareVectorInputPort("q", robot.num_q)
        self._v = self.DeclareVectorInputPort("v", nv)
        self._d = self.DeclareVectorInputPort("range_distance_m", 1)
        self._alpha = self.DeclareVectorInputPort("range_incidence_rad", 1)
        self._frame = self.DeclareVectorInputPort("frame_index", 1)
        # State: [y_last (nv), accel lo, hi (nv each), joint lo, hi (n each), cbf a (3),
        # cbf b, stop, stale]; the half-plane and the watchdog are kept in the state too.
        n = robot.num_arm_joints
        self._layout = _Layout(nv, n)
        x0 = self._layout.initial(self._velocity, self._acceleration * self._period, n)
        self._x = self.DeclareDiscreteState(x0)
        self._memory = self.DeclareDiscreteState(ObstacleMemory(params.memory_readings).vector())
        self._watch = self.DeclareDiscreteState(_watch_vector(Watch()))
        deps = {self._v_ref.ticket(), self.xd_ticket()}
        self.DeclareVectorOutputPort("v_cmd", nv, self._calc_v_cmd, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("active", 1, self._calc_active, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort("amount", 1, self._calc_amount, prerequisites_of_calc=deps)
        self.DeclareVectorOutputPort(
            "stale", 1, self._calc_stale, prerequisites_of_calc={self.xd_ticket()}
        )
        if params.enabled:
            self.DeclarePeriodicDiscreteUpdateEvent(self._period, offset_s, self._update)

    @property
    def gains(self) -> FilterGains:
        """γ and d_safe it uses."""
        return self._gains

    # ---------------------------------------------------------------------------- outputs
    def _command(self, context: Context) -> tuple[np.ndarray, int, float]:
        v_ref = self._v_ref.Eval(context)
        if not self._params.enabled:
            return np.array(v_ref, dtype=float), 0, 0.0
        x = context.get_discrete_state(self._x).get_value()
        if self._passes(v_ref.tolist(), x.tolist()):
            return np.array(v_ref, dtype=float), 0, 0.0
        return filtered_command(
            v_ref, self._layout.constraints(x, self._velocity), self._p,
            self._robot.holonomic, self._weights,
        )  # fmt: skip

    def _passes(self, v: list, x: list) -> bool:
        """Whether ``v`` meets every held constraint (the common case, in plain floats)."""
        s = self._layout.slices
        if x[s["stop"].start] > 0.5:
            return False
        y, vel, step = x[s["y"]], self._velocity_list, self._step_list
        for i, value in enumerate(v):
            if not (abs(value) <= vel[i] and abs(value - y[i]) <= step[i]):
                return False
        jlo, jhi, p = x[s["jlo"]], x[s["jhi"]], self._p
        for k, value in enumerate(v[p:]):
            if not (jlo[k] - 1e-9 <= value <= jhi[k] + 1e-9):
                return False
        b = x[s["b"].start]
        if b == math.inf:
            return True
        a = x[s["a"]]
        u, w = v[0], v[p - 1]
        lateral = v[1] if self._robot.holonomic else 0.0
        return a[0] * u + a[1] * lateral + a[2] * w <= b

    def _calc_v_cmd(self, context: Context, output: BasicVector) -> None:
        output.SetFromVector(self._command(context)[0])

    def _calc_active(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, float(self._command(context)[1]))

    def _calc_amount(self, context: Context, output: BasicVector) -> None:
        output.SetAtIndex(0, self._command(context)[2])

    def _calc_stale(self, context: Context, output: BasicVector) -> None:
        x = context.get_discrete_state(self._x).get_value()
        output.SetAtIndex(0, x[self._layout.stale])

    # ----------------------------------------------------------------------------- update
    def _update(self, context: Context, discrete_state) -> EventStatus:
        p, params, gains = self._params, self._params, self._gains
        t = context.get_time()
        q = np.asarray(self._q.Eval(context), dtype=float)
        v = np.asarray(self._v.Eval(context), dtype=float)
        d = float(self._d.Eval(context)[0])
        alpha = float(self._alpha.Eval(context)[0])
        frame = float(self._frame.Eval(context)[0])
        y_last = self._command(context)[0]
        watch = _watch_of(context.get_discrete_state(self._watch).get_value())
        stale = 0
        if params.watchdog:
            stale = stale_bits(t, q, v, d, alpha, frame, watch, self._frame_period, p, self._range)
            v_ref = self._v_ref.Eval(context)
            if not np.all(np.isfinite(v_ref)):
                stale |= STALE_COMMAND
        step = self._acceleration * self._period
        n = self._robot.num_arm_joints
        joint_lo, joint_hi = np.full(n, -np.inf), np.full(n, np.inf)
        if params.joint_limits and np.all(np.isfinite(q)):
            joint_lo, joint_hi = braking_bounds(
                q[3:], self._joint_lower, self._joint_upper,
                self._acceleration[self._p:], self._velocity[self._p:], self._period,
            )  # fmt: skip
        memory = ObstacleMemory(
            params.memory_readings, context.get_discrete_state(self._memory).get_value()
        )
        cbf_a, cbf_b = np.zeros(3), math.inf
        if params.clearance and np.all(np.isfinite(q[:3])):
            memory.read(q, d, alpha, self._range, self._laser_x)
            nearest = clearance_barrier(q, memory, self._half, gains.d_safe_m)
            if nearest is not None:
                h, grad = nearest
                cbf_a = -grad
                cbf_b = barrier_bound(h, float(cbf_a @ self._base_velocity(v)), gains)
        y_last = np.where(np.isfinite(y_last), y_last, 0.0)
        x = self._layout.vector(
            y_last, y_last - step, y_last + step, joint_lo, joint_hi, cbf_a, cbf_b,
            stale != 0, stale,
        )  # fmt: skip
        discrete_state.set_value(self._x, x)
        discrete_state.set_value(self._memory, memory.vector())
        discrete_state.set_value(self._watch, _watch_vector(watch))
        return EventStatus.Succeeded()

    def _base_velocity(self, v: np.ndarray) -> np.ndarray:
        """[u, v_y, ω] of a measured v (v_y = 0 on a differential base); 0 if not finite."""
        if not np.all(np.isfinite(v[: self._p])):
            return np.zeros(3)
        return np.array([v[0], v[1], v[2]]) if self._robot.holonomic else np.array([v[0], 0, v[1]])


class _Layout:
    """Slices of the filter's main state vector."""

    def __init__(self, nv: int, n: int):
        sizes = {"y": nv, "alo": nv, "ahi": nv, "jlo": n, "jhi": n, "a": 3, "b": 1,
                 "stop": 1, "stale": 1}  # fmt: skip
        start, self.slices = 0, {}
        for name, size in sizes.items():
            self.slices[name] = slice(start, start + size)
            start += size
        self.size = start
        self.stale = self.slices["stale"].start

    def vector(self, y, alo, ahi, jlo, jhi, a, b, stop, stale) -> np.ndarray:
        x = np.empty(self.size)
        for name, value in zip(
            self.slices, (y, alo, ahi, jlo, jhi, a, b, stop, stale), strict=True
        ):
            x[self.slices[name]] = value
        return x

    def initial(self, velocity: np.ndarray, step: np.ndarray, n: int) -> np.ndarray:
        """At rest, the references within the acceleration bound of 0, nothing seen."""
        zeros = np.zeros_like(velocity)
        inf = np.full(n, np.inf)
        return self.vector(zeros, -step, step, -inf, inf, np.zeros(3), np.inf, 0.0, 0.0)

    def constraints(self, x: np.ndarray, velocity: np.ndarray) -> Constraints:
        s = self.slices
        return Constraints(
            velocity=velocity,
            accel_lo=x[s["alo"]],
            accel_hi=x[s["ahi"]],
            joint_lo=x[s["jlo"]],
            joint_hi=x[s["jhi"]],
            cbf_a=x[s["a"]],
            cbf_b=float(x[s["b"]][0]),
            stop=bool(x[s["stop"]][0] > 0.5),
        )


def _watch_vector(w: Watch) -> np.ndarray:
    return np.array(
        [w.frame_index, w.frame_time_s, float(w.seen_frame), *w.laser, *w.laser_pose,
         w.laser_time_s, float(w.laser_stuck)]
    )  # fmt: skip


def _watch_of(x: np.ndarray) -> Watch:
    return Watch(
        frame_index=float(x[0]),
        frame_time_s=float(x[1]),
        seen_frame=bool(x[2] > 0.5),
        laser=(float(x[3]), float(x[4])),
        laser_pose=(float(x[5]), float(x[6]), float(x[7])),
        laser_time_s=float(x[8]),
        laser_stuck=bool(x[9] > 0.5),
    )
