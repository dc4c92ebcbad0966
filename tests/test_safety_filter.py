"""The safety filter: its maths against independent computations, its block, its watchdog."""

import math

import numpy as np
import pytest
from paper_robot import PIONEER
from pydrake.solvers import MathematicalProgram, OsqpSolver

from mmvs_drake.control.safety_filter import (
    ACCELERATION,
    CLEARANCE,
    STALE_CAMERA,
    STALE_LASER,
    STALE_ODOMETRY,
    STOP,
    VELOCITY,
    Constraints,
    HalfPlane,
    ObstacleMemory,
    SafetyFilter,
    SafetyFilterParams,
    Watch,
    barrier,
    braking_bounds,
    clearance_barrier,
    derived_gains,
    filtered_command,
    footprint_support,
    platform_time_constants,
    point_barrier,
    project_box_halfspace,
    stale_bits,
)
from mmvs_drake.robot.description import load_robot
from mmvs_drake.robot.limits import robot_limits

HALF = np.array([0.254, 0.2485])  # the Pioneer's footprint


def _qp(v_ref, lo, hi, a, b, w):
    """The same projection by Drake's MathematicalProgram and OSQP (the oracle)."""
    prog = MathematicalProgram()
    x = prog.NewContinuousVariables(len(v_ref))
    prog.AddQuadraticCost(2 * np.diag(w), -2 * w * v_ref, x)
    prog.AddBoundingBoxConstraint(lo, hi, x)
    prog.AddLinearConstraint(a.reshape(1, -1), [-np.inf], [b], x)
    result = OsqpSolver().Solve(prog, None, None)
    assert result.is_success()
    return result.GetSolution(x)


def test_the_projection_equals_a_qp_solvers():
    rng = np.random.default_rng(3)
    for _ in range(200):
        n = int(rng.integers(2, 4))
        v_ref = rng.normal(0, 1, n)
        lo, hi = -rng.uniform(0.3, 1.5, n), rng.uniform(0.3, 1.5, n)
        a = rng.normal(0, 1, n)
        b = float(rng.normal(0, 0.3))
        w = rng.uniform(0.2, 5, n)
        corner = np.where(a > 0, lo, hi)
        if a @ corner > b:  # the box holds no point of the half-space: not this test's
            continue
        v, active = project_box_halfspace(v_ref, lo, hi, a, b, w)
        expected = _qp(v_ref, lo, hi, a, b, w)
        np.testing.assert_allclose(v, expected, atol=2e-4)
        assert active == (a @ np.clip(v_ref, lo, hi) > b)


def test_the_projection_changes_nothing_that_meets_the_constraints():
    v_ref = np.array([0.3, -0.1, 0.2])
    v, active = project_box_halfspace(v_ref, -np.ones(3), np.ones(3), np.ones(3), 1.0)
    assert not active and v.tolist() == v_ref.tolist()
    # No point of the half-space in the box: the box's point of least a·v.
    v, active = project_box_halfspace(v_ref, -np.ones(3), np.ones(3), np.ones(3), -5.0)
    assert active and v.tolist() == [-1.0, -1.0, -1.0]


def _corners(q, half):
    x, y, psi = q[:3]
    R = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    local = np.array([[sx * half[0], sy * half[1]] for sx in (-1, 1) for sy in (-1, 1)])
    return local @ R.T + [x, y]


def _move(q, v, dt, holonomic):
    """q after a short motion at the base velocity v = [u, v_y, ω] (v_y = 0: a unicycle)."""
    x, y, psi = q[:3]
    u, vy, w = v
    c, s = np.cos(psi), np.sin(psi)
    return np.array([x + (c * u - s * vy) * dt, y + (s * u + c * vy) * dt, psi + w * dt])


def test_the_half_plane_barrier_bounds_the_corners_and_its_rate_is_the_derivative():
    rng = np.random.default_rng(5)
    for _ in range(100):
        q = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)])
        beta = rng.uniform(-np.pi, np.pi)
        n = np.array([np.cos(beta), np.sin(beta)])
        c = float(n @ q[:2]) + rng.uniform(0.4, 2.0)
        plane = HalfPlane(tuple(n), c, (0.0, 0.0))
        h, g = barrier(q, plane, HALF, 0.0)
        # h is at most the footprint's true distance to the half-plane (its corners), and
        # overestimates the support by at most (a + b) ε.
        true = min(c - n @ corner for corner in _corners(q, HALF))
        assert true - (HALF.sum()) * 0.05 - 1e-12 <= h <= true + 1e-12
        # ḣ = g·v: a finite difference along a random base velocity.
        v = rng.normal(0, 0.5, 3)
        dt = 1e-6
        h2, _ = barrier(_move(q, v, dt, True), plane, HALF, 0.0)
        assert (h2 - h) / dt == pytest.approx(g @ v, abs=1e-4)


def test_the_point_barrier_is_the_footprints_distance_and_its_derivative():
    rng = np.random.default_rng(6)
    for _ in range(100):
        q = np.array([*rng.uniform(-1, 1, 2), rng.uniform(-np.pi, np.pi)])
        points = q[:2] + rng.uniform(-1.5, 1.5, (5, 2))
        h, g = point_barrier(q, points, HALF, 0.1)
        # Independent: the distance of each point to the rectangle, densely sampled.
        edge = np.linspace(-1, 1, 2001)
        border = (
            np.concatenate(
                [np.stack([HALF[0] * edge, np.full_like(edge, s * HALF[1])], 1) for s in (-1, 1)]
                + [np.stack([np.full_like(edge, s * HALF[0]), HALF[1] * edge], 1) for s in (-1, 1)]
            )
            @ _rot(q[2]).T
            + q[:2]
        )
        dist = [
            0.0 if _inside(p, q) else np.min(np.linalg.norm(border - p, axis=1)) for p in points
        ]
        assert h + 0.1 == pytest.approx(min(dist), abs=2e-3)
        if min(dist) > 0.05:
            v = rng.normal(0, 0.5, 3)
            dt = 1e-6
            h2, _ = point_barrier(_move(q, v, dt, True), points, HALF, 0.1)
            assert (h2 - h) / dt == pytest.approx(g @ v, abs=1e-4)


def _rot(psi):
    return np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])


def _inside(p, q):
    local = _rot(q[2]).T @ (p - q[:2])
    return bool(np.all(np.abs(local) <= HALF))


def test_the_support_function_bounds_the_rectangle_within_its_rounding():
    for beta in np.linspace(-np.pi, np.pi, 73):
        n = np.array([np.cos(beta), np.sin(beta)])
        s, ds = footprint_support(n, HALF)
        exact = HALF[0] * abs(n[0]) + HALF[1] * abs(n[1])
        assert exact <= s <= exact + HALF.sum() * 0.05
        n2 = np.array([np.cos(beta + 1e-7), np.sin(beta + 1e-7)])
        assert (footprint_support(n2, HALF)[0] - s) / 1e-7 == pytest.approx(ds, abs=1e-5)


def test_a_joint_braking_at_its_limit_stops_before_its_position_limit():
    """From the bound's speed, braking at a (one sample of travel first) stays inside."""
    a, v_max, T, upper = 10.0, 1.0, 0.01, 1.8
    for theta0 in np.linspace(1.0, 1.79, 40):
        _, hi = braking_bounds(np.array([theta0]), np.array([-1.5]), np.array([upper]),
                               np.array([a]), np.array([v_max]), T)  # fmt: skip
        speed = min(float(hi[0]), v_max)
        theta = theta0 + speed * T  # one sample at that speed, then braking at a
        theta += speed**2 / (2 * a)
        assert theta <= upper + 1e-12


def test_robot_derived_gains():
    """γ = 1/(4·2τ) with τ the slowest translational time constant of the χ; d_safe the
    stopping distance from top speed at the acceleration limit."""
    expected = {"pioneer_cyton": (0.1835 / 1.0217, 0.7, 4.0),
                "husky_ur5e": (0.2778 / 1.0498, 1.0, 3.0),
                "mecanum_cyton": (0.16922 / 1.0, 0.8, 3.0)}  # fmt: skip
    for name, (tau, v, a) in expected.items():
        robot = load_robot(name)
        gains = derived_gains(SafetyFilterParams(), robot, robot_limits(robot))
        assert gains.gamma_per_s == pytest.approx(1 / (8 * tau), rel=2e-3), name
        assert gains.d_safe_m == pytest.approx(v**2 / (2 * a)), name
    assert platform_time_constants(PIONEER) == pytest.approx([0.1796, 0.1232], abs=1e-4)
    given = SafetyFilterParams(gamma_per_s=2.0, d_safe_m=0.3)
    gains = derived_gains(given, PIONEER, robot_limits(PIONEER))
    assert (gains.gamma_per_s, gains.d_safe_m) == (2.0, 0.3)


def _constraints(nv=5, p=2, **changes):
    vel = np.asarray(robot_limits(PIONEER).velocity, dtype=float)
    c = Constraints(vel, -np.full(nv, 0.05), np.full(nv, 0.05), -np.full(nv - p, np.inf),
                    np.full(nv - p, np.inf), np.zeros(3), math.inf, False)  # fmt: skip
    for key, value in changes.items():
        setattr(c, key, value)
    return c


def test_the_command_passes_bit_for_bit_and_clips_what_it_must():
    w = np.ones(5)
    v_ref = np.array([0.03, -0.04, 0.01, 0.0, 0.049])
    out, bits, amount = filtered_command(v_ref, _constraints(), 2, False, w)
    assert out.tolist() == v_ref.tolist() and bits == 0 and amount == 0.0
    # Beyond the acceleration box: clipped to it.
    out, bits, _ = filtered_command(np.array([0.2, 0, 0, 0, 0]), _constraints(), 2, False, w)
    assert out[0] == pytest.approx(0.05) and bits == ACCELERATION
    # Beyond the velocity limit (0.7 m/s) too.
    wide = _constraints(accel_lo=-np.full(5, 5.0), accel_hi=np.full(5, 5.0))
    out, bits, amount = filtered_command(np.array([0.9, 0, 0, 0, 0]), wide, 2, False, w)
    assert out[0] == pytest.approx(0.7) and bits == VELOCITY and amount == pytest.approx(0.2 / 0.7)
    # A stop: towards 0 within the acceleration box; a NaN request is a stop too.
    stop = _constraints(accel_lo=np.full(5, 0.25), accel_hi=np.full(5, 0.35), stop=True)
    out, bits, _ = filtered_command(np.full(5, 0.3), stop, 2, False, w)
    assert out.tolist() == [0.25] * 5 and bits & STOP
    out, bits, _ = filtered_command(np.full(5, np.nan), _constraints(), 2, False, w)
    assert np.all(np.isfinite(out)) and bits & STOP
    # The clearance: a·[u, ω] ≤ b (a = [1, 0, 0]: slow down).
    cbf = _constraints(accel_lo=-np.full(5, 5.0), accel_hi=np.full(5, 5.0),
                       cbf_a=np.array([1.0, 0.0, 0.0]), cbf_b=0.1)  # fmt: skip
    out, bits, _ = filtered_command(np.array([0.3, 0.2, 0, 0, 0]), cbf, 2, False, w)
    assert out[:2] == pytest.approx([0.1, 0.2]) and bits == CLEARANCE


def test_the_watchdog_finds_each_stale_input():
    params = SafetyFilterParams(stale_frames=3)
    T, q, v = 0.04, np.zeros(6), np.zeros(5)
    watch = Watch()
    t = 0.0
    for k in range(10):  # fresh frames, the robot moving: nothing stale
        t = k * T
        q = np.array([0.1 * t, 0, 0, 0, 0, 0])
        bits = stale_bits(t, q, v, 1.0 - 0.1 * t, 0.1, float(k), watch, T, params, 8.0)
        assert bits == 0
    for j in range(1, 6):  # the frame index frozen: stale after 3 frames
        bits = stale_bits(t + j * T, q, v, 0.5, 0.1 + j, 9.0, watch, T, params, 8.0)
        assert bool(bits & STALE_CAMERA) == (j > 3)
    assert (
        stale_bits(t, q, np.full(5, np.nan), 0.5, 0.0, 9.0, Watch(), T, params, 8.0)
        & STALE_ODOMETRY
    )
    assert stale_bits(t, q, v, math.nan, 0.0, 9.0, Watch(), T, params, 8.0) & STALE_LASER
    # A laser stuck on a reading while the odometry moves: stale after 3 frames; one at its
    # range (nothing seen) is open space, never stuck; a robot at rest cannot tell.
    for d, moving, expected in ((1.0, True, True), (8.0, True, False), (1.0, False, False)):
        watch = Watch(seen_frame=True)
        found = False
        for k in range(10):
            x = 0.05 * k if moving else 0.0
            bits = stale_bits(
                k * T, np.array([x, 0, 0, 0, 0, 0]), v, d, 0.2, float(k), watch, T, params, 8.0
            )
            found = found or bool(bits & STALE_LASER)
        assert found == expected, (d, moving)
    # A camera that never gives a frame: stale after startup_s.
    watch = Watch()
    assert not stale_bits(0.5, q, v, 1.0, 0.0, -1.0, watch, T, params, 8.0) & STALE_CAMERA
    assert stale_bits(1.5, q, v, 1.0, 0.0, -1.0, watch, T, params, 8.0) & STALE_CAMERA


def test_the_memory_keeps_a_seen_obstacle_after_it_leaves_the_laser_view():
    memory = ObstacleMemory(4)
    q = np.array([0.0, 0.0, 0.0])
    memory.read(q, 1.0, 0.0, 8.0, 0.2)  # dead ahead, 1 m from the laser at x = 0.2
    assert memory.plane is not None and memory.seen().tolist() == [[1.2, 0.0]]
    memory.read(q, 1.0, 0.0, 8.0, 0.2)  # the same reading again: nothing new
    assert len(memory.seen()) == 1
    memory.read(q, 8.0, 0.0, 8.0, 0.2)  # nothing seen: no half-plane, the point stays
    assert memory.plane is None and len(memory.seen()) == 1
    for k in range(6):
        memory.read(q, 2.0 + k, 0.1, 8.0, 0.2)
    assert len(memory.seen()) == 4  # a ring of the last 4
    again = ObstacleMemory(4, memory.vector())
    assert again.seen().tolist() == memory.seen().tolist()


def _drive_at_a_cylinder(robot, holonomic: bool, filtered: bool) -> float:
    """The least true clearance (m) of a base that follows its command with a first-order
    lag (2τ of its χ) while it is driven at full speed at a cylinder: dead ahead
    (differential), or sideways with the cylinder beside the platform, out of the laser's
    view once passed (holonomic; its side was seen before: the remembered points)."""
    limits = robot_limits(robot)
    gains = derived_gains(SafetyFilterParams(), robot, limits)
    half = np.asarray(robot.description.footprint_half_extents_m)
    laser_x = robot.description.laser.offset_x_m
    center, radius = np.array([1.5, 0.0]), 0.15
    T, tau = 0.01, 2 * float(np.max(platform_time_constants(robot)))
    memory = ObstacleMemory(50)
    q, v = np.zeros(3), np.zeros(3)  # [x, y, ψ], [u, v_y, ω]
    request = np.array([limits.velocity[0], 0.0, 0.0])
    if holonomic:
        q, request = np.array([1.5 + half[0] + 0.05, -0.6, 0.0]), np.array([0.0, 0.8, 0.0])
        for k in range(20):
            angle = -np.pi / 2 + 0.05 * (k - 10)
            memory.points[k] = center + radius * np.array([np.cos(angle), np.sin(angle)])
        memory.count = 20
    rows = [0, 1, 2] if holonomic else [0, 2]
    lim = np.asarray(limits.velocity[: robot.num_platform_v])
    least = np.inf
    for _ in range(800):
        p_L = q[:2] + laser_x * np.array([np.cos(q[2]), np.sin(q[2])])
        to = center - p_L
        d = float(np.linalg.norm(to) - radius)
        bearing = math.atan2(to[1], to[0]) - q[2]
        alpha = -math.atan2(math.sin(bearing), math.cos(bearing))
        if abs(alpha) > np.pi / 2:
            d, alpha = 8.0, 0.0
        memory.read(q, d, alpha, 8.0, laser_x)
        cmd = np.zeros(3)
        cmd[rows] = request[rows]
        if filtered:
            h, g = clearance_barrier(q, memory, half, gains.d_safe_m)
            a = -g[rows]
            b = gains.gamma_per_s * h - max(0.0, float(a @ v[rows]) - gains.gamma_per_s * h)
            cmd[rows], _ = project_box_halfspace(request[rows], -lim, lim, a, b)
        v = v + (cmd - v) * T / tau
        q = _move(q, v, T, holonomic)
        local = _rot(q[2]).T @ (center - q[:2])
        least = min(least, float(np.linalg.norm(np.maximum(np.abs(local) - half, 0.0)) - radius))
    return least


@pytest.mark.parametrize("name", ["pioneer_cyton", "husky_ur5e", "mecanum_cyton"])
def test_a_base_driven_at_an_obstacle_keeps_its_clearance(name):
    """Unfiltered the drive hits the cylinder; filtered its clearance stays > 0."""
    robot = load_robot(name)
    assert _drive_at_a_cylinder(robot, robot.holonomic, filtered=False) < 0.0
    assert _drive_at_a_cylinder(robot, robot.holonomic, filtered=True) > 0.0


def test_the_block_passes_v_ref_and_stops_on_a_stale_input():
    limits = robot_limits(PIONEER)
    block = SafetyFilter(SafetyFilterParams(), PIONEER, limits, 0.04, 8.0)
    context = block.CreateDefaultContext()
    ports = {"q": np.zeros(6), "v": np.zeros(5), "range_distance_m": [8.0],
             "range_incidence_rad": [0.0], "frame_index": [0.0]}  # fmt: skip
    for name, value in ports.items():
        block.GetInputPort(name).FixValue(context, value)
    v_ref = np.array([0.04, -0.04, 0.0, 0.04, 0.0])  # within a·T = 4 · 0.01 of rest
    block.GetInputPort("v_ref").FixValue(context, v_ref)
    assert block.GetOutputPort("v_cmd").Eval(context).tolist() == v_ref.tolist()
    assert block.GetOutputPort("active").Eval(context)[0] == 0.0
    # Samples at 100 Hz with the request held: it passes, until the odometry fails.
    for k in range(3):
        context.SetTime(0.01 * k)
        context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
    assert block.GetOutputPort("v_cmd").Eval(context).tolist() == v_ref.tolist()
    block.GetInputPort("q").FixValue(context, np.full(6, np.nan))
    for k in range(3, 6):
        context.SetTime(0.01 * k)
        context.SetDiscreteState(block.EvalUniquePeriodicDiscreteUpdate(context))
        assert block.GetOutputPort("stale").Eval(context)[0] == STALE_ODOMETRY
    # Towards 0 by at most a·T = 0.04 per sample from v_ref.
    np.testing.assert_allclose(block.GetOutputPort("v_cmd").Eval(context), 0.0)
    assert int(block.GetOutputPort("active").Eval(context)[0]) & STOP
    disabled = SafetyFilter(SafetyFilterParams(enabled=False), PIONEER, limits, 0.04, 8.0)
    context = disabled.CreateDefaultContext()
    disabled.GetInputPort("v_ref").FixValue(context, np.full(5, 9.0))
    assert disabled.GetOutputPort("v_cmd").Eval(context).tolist() == [9.0] * 5
    assert disabled.HasAnyDirectFeedthrough() is not False  # v_cmd follows v_ref directly
