"""Tests of the obstacle avoidance, eqs. (11)–(12), and of the range sensor.

α convention (module docstring): bearing of the nearest obstacle point,
clockwise from the platform's +x, so an obstacle on the left has α < 0 and
must give ω_obs < 0 (turn right, away from it).
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest
from paper_robot import PIONEER, kinematic_params
from pydrake.geometry import HalfSpace, Sphere
from pydrake.math import RigidTransform
from pydrake.multibody.plant import AddMultibodyPlantSceneGraph, CoulombFriction
from pydrake.systems.analysis import Simulator
from pydrake.systems.framework import DiagramBuilder

from mmvs_drake.control.obstacle_avoidance import (
    ObstacleAvoidance,
    ObstacleAvoidanceParams,
    impedance_zoh,
    repulsion_forces,
    sign_zero_positive,
)
from mmvs_drake.control.visual_servo import PaperController
from mmvs_drake.robot.description import LaserDescription
from mmvs_drake.robot.models import add_mobile_manipulator, add_obstacle, add_target
from mmvs_drake.robot.range_sensor import RangeSensor, RangeSensorParams, cylinder_range_reading
from mmvs_drake.scenarios.scenario import load_scenario
from mmvs_drake.scenarios.station import make_station

PARAMS = ObstacleAvoidanceParams()
SENSOR = RangeSensorParams()
LASER = PIONEER.description.laser  # the paper robot's laser
RADIUS, HEIGHT = 0.2, 0.5


# --------------------------------------------------------------------------------------------
# Repulsion, eqs. (11)–(12)
# --------------------------------------------------------------------------------------------


def test_repulsion_is_zero_beyond_d_o():
    for d in (PARAMS.d_o_m, PARAMS.d_o_m + 1e-9, 2.0, 50.0, np.inf, np.nan):
        for alpha in (-1.2, 0.0, 0.4):
            assert repulsion_forces(d, alpha, PARAMS.d_o_m, 1.0, 2.0) == (0.0, 0.0)


def test_repulsion_matches_the_equations_and_grows_as_d_shrinks():
    d_o, k_u, k_w = 1.2, 0.8, 1.7
    for alpha in (-1.3, -0.4, 0.0, 0.25, 1.0):
        distances = np.linspace(0.0, d_o - 1e-3, 25)
        forces = np.array([repulsion_forces(d, alpha, d_o, k_u, k_w) for d in distances])
        sign = 1.0 if alpha >= 0 else -1.0
        np.testing.assert_allclose(
            forces[:, 0], k_u * (d_o - distances) * (np.pi / 2 - abs(alpha)), rtol=1e-14
        )
        np.testing.assert_allclose(
            forces[:, 1], k_w * (d_o - distances) * sign * (np.pi / 2 - abs(alpha)), rtol=1e-14
        )
        assert np.all(np.diff(forces[:, 0]) < 0)  # closer → stronger slowing
        assert np.all(np.diff(np.abs(forces[:, 1])) < 0)  # closer → stronger turning
    # Strongest dead ahead, vanishing at the edge of the field of view.
    assert (
        repulsion_forces(0.5, 0.0, d_o, k_u, k_w)[0] > repulsion_forces(0.5, 0.7, d_o, k_u, k_w)[0]
    )
    np.testing.assert_allclose(repulsion_forces(0.5, np.pi / 2, d_o, k_u, k_w), 0.0, atol=1e-15)


def test_sign_of_zero_is_one():
    assert sign_zero_positive(0.0) == 1.0
    assert sign_zero_positive(-0.0) == 1.0
    assert sign_zero_positive(-1e-12) == -1.0
    F_u, F_w = repulsion_forces(0.4, 0.0, 1.0, 1.0, 2.0)
    assert F_w == pytest.approx(2.0 * 0.6 * np.pi / 2, rel=1e-14)  # positive: sign(0) = 1
    assert F_u == pytest.approx(0.6 * np.pi / 2, rel=1e-14)


# --------------------------------------------------------------------------------------------
# Impedance Z = I s² + B s + K
# --------------------------------------------------------------------------------------------


def _closed_form_step(I, B, K, F, t):
    """Step response of 1/(I s² + B s + K) to F from rest, by the damping case."""
    wn = np.sqrt(K / I)
    zeta = B / (2 * np.sqrt(K * I))
    y_inf = F / K
    if zeta > 1 + 1e-9:
        s1 = -wn * (zeta - np.sqrt(zeta**2 - 1))
        s2 = -wn * (zeta + np.sqrt(zeta**2 - 1))
        return y_inf * (1 + (s2 * np.exp(s1 * t) - s1 * np.exp(s2 * t)) / (s1 - s2))
    if zeta < 1 - 1e-9:
        wd = wn * np.sqrt(1 - zeta**2)
        decay = np.exp(-zeta * wn * t)
        return y_inf * (1 - decay * (np.cos(wd * t) + zeta * wn / wd * np.sin(wd * t)))
    return y_inf * (1 - np.exp(-wn * t) * (1 + wn * t))


@pytest.mark.parametrize(
    ("I", "B", "K"),
    [(0.05, 0.5, 1.0), (0.2, 0.3, 2.0), (0.25, 1.0, 1.0)],  # over-, under-, critically damped
)
def test_zoh_step_response_equals_the_closed_form(I, B, K):
    dt, F = 1 / 30, 0.7
    A_d, b_d = impedance_zoh(I, B, K, dt)
    x, ys = np.zeros(2), []
    for _ in range(120):
        x = A_d @ x + b_d * F
        ys.append(x[0])
    t = dt * np.arange(1, 121)
    np.testing.assert_allclose(ys, _closed_form_step(I, B, K, F, t), rtol=1e-10, atol=1e-13)


def test_obstacle_avoidance_system_step_response():
    """The LeafSystem driven by a constant reading gives the closed-form response of Z⁻¹."""
    params = ObstacleAvoidanceParams(I=0.2, B=0.3, K=2.0)  # underdamped: a sharp check
    system = ObstacleAvoidance(params)
    context = system.CreateDefaultContext()
    d, alpha = 0.4, -0.3  # obstacle ahead-left
    system.GetInputPort("distance_m").FixValue(context, [d])
    system.GetInputPort("incidence_rad").FixValue(context, [alpha])
    F_u, F_w = repulsion_forces(d, alpha, params.d_o_m, params.k_u_obs, params.k_w_obs)
    simulator = Simulator(system, context)
    T = 1.0 / params.rate_hz
    for k in range(0, 60, 7):
        simulator.AdvanceTo((k + 0.5) * T)  # after the update at t_k: y(t_k + T)
        u_obs, w_obs = system.GetOutputPort("obstacle_v").Eval(context)
        t_next = (k + 1) * T
        assert u_obs == pytest.approx(
            _closed_form_step(params.I, params.B, params.K, F_u, t_next), rel=1e-9
        )
        assert w_obs == pytest.approx(
            _closed_form_step(params.I, params.B, params.K, F_w, t_next), rel=1e-9
        )
    np.testing.assert_allclose(system.GetOutputPort("repulsion").Eval(context), [F_u, F_w])
    assert w_obs < 0 < u_obs


# --------------------------------------------------------------------------------------------
# Range sensor against the analytic cylinder
# --------------------------------------------------------------------------------------------


def _build_scene(obstacles, q, sensor_params=SENSOR, explicit_ids=False):
    """Plant with the robot (at q), the target, a floor half-space, and cylinders.

    The robot's chassis (2.3 cm below the laser), the floor (0.3 m below it) and
    a collision sphere on the target (placed nearer than any obstacle) are
    proximity geometries the sensor must ignore.
    """
    builder = DiagramBuilder()
    plant, scene_graph = AddMultibodyPlantSceneGraph(builder, 0.0)
    robot = add_mobile_manipulator(plant, PIONEER)
    target = add_target(plant)
    plant.RegisterCollisionGeometry(
        plant.world_body(), RigidTransform(), HalfSpace(), "floor_collision", CoulombFriction()
    )
    plant.RegisterCollisionGeometry(
        plant.GetBodyByName("target_base", target),
        RigidTransform([0, 0, 0.3]),
        Sphere(0.1),
        "target_collision",
        CoulombFriction(),
    )
    instances = [
        add_obstacle(plant, center, RADIUS, HEIGHT, name=f"obstacle_{i}")
        for i, center in enumerate(obstacles)
    ]
    plant.Finalize()
    ids = None
    if explicit_ids:
        ids = [
            gid
            for gid in plant.GetCollisionGeometriesForBody(
                plant.GetBodyByName("obstacle", instances[-1])
            )
        ]
    sensor = builder.AddSystem(RangeSensor(sensor_params, PIONEER, obstacle_geometry_ids=ids))
    builder.Connect(scene_graph.get_query_output_port(), sensor.GetInputPort("geometry_query"))
    avoidance = builder.AddSystem(ObstacleAvoidance(PARAMS))
    builder.Connect(sensor.GetOutputPort("distance_m"), avoidance.GetInputPort("distance_m"))
    builder.Connect(sensor.GetOutputPort("incidence_rad"), avoidance.GetInputPort("incidence_rad"))
    diagram = builder.Build()
    context = diagram.CreateDefaultContext()
    plant_context = plant.GetMyContextFromRoot(context)
    plant.SetPositions(plant_context, robot, q)
    # The target sits 0.6 m ahead of the laser (nearer than the obstacles).
    p_WL = _laser_xy(q)
    ahead = p_WL + 0.6 * np.array([np.cos(q[2]), np.sin(q[2])])
    plant.SetPositions(plant_context, target, [ahead[0], ahead[1], 0.0, 0.5])
    sensor_context = sensor.GetMyContextFromRoot(context)
    sensor.GetInputPort("q").FixValue(sensor_context, q)
    return diagram, context, sensor, avoidance


def _laser_xy(q):
    return np.array(q[:2]) + LASER.offset_x_m * np.array([np.cos(q[2]), np.sin(q[2])])


def _read(sensor, context):
    sensor_context = sensor.GetMyContextFromRoot(context)
    sensor_context.SetDiscreteState(sensor.EvalUniquePeriodicDiscreteUpdate(sensor_context))
    d = sensor.GetOutputPort("distance_m").Eval(sensor_context)[0]
    alpha = sensor.GetOutputPort("incidence_rad").Eval(sensor_context)[0]
    return d, alpha


def _analytic_reading(q, center):
    """Independent closed form for a cylinder taller than the laser height."""
    rel = np.asarray(center) - _laser_xy(q)
    bearing = np.arctan2(rel[1], rel[0]) - q[2]
    bearing = (bearing + np.pi) % (2 * np.pi) - np.pi  # wrap to (−π, π]
    return np.linalg.norm(rel) - RADIUS, -bearing


def test_range_sensor_matches_the_analytic_cylinder_distance():
    rng = np.random.default_rng(20)
    for _ in range(6):
        q = np.concatenate([rng.uniform(-2, 2, 2), rng.uniform(-np.pi, np.pi, 1), np.zeros(3)])
        rng_bearing = rng.uniform(-1.3, 1.3)  # in front of the laser
        rng_range = rng.uniform(0.9, 3.0)
        psi = q[2] + rng_bearing
        center = _laser_xy(q) + rng_range * np.array([np.cos(psi), np.sin(psi)])
        _diagram, context, sensor, _ = _build_scene([center], q)
        d, alpha = _read(sensor, context)
        d_expected, alpha_expected = _analytic_reading(q, center)
        assert d == pytest.approx(d_expected, abs=1e-9)
        assert alpha == pytest.approx(alpha_expected, abs=1e-9)
        assert alpha == pytest.approx(-rng_bearing, abs=1e-9)
        # The plain-geometry function agrees.
        d_plain, alpha_plain = cylinder_range_reading(
            q, SENSOR, [(center, RADIUS, HEIGHT)], PIONEER
        )
        assert d_plain == pytest.approx(d_expected, abs=1e-12)
        assert alpha_plain == pytest.approx(alpha_expected, abs=1e-12)


def test_range_sensor_picks_the_nearest_obstacle_and_ignores_those_behind():
    q = np.array([0.5, -0.2, 0.3, 0.0, 0.0, 0.0])
    heading = np.array([np.cos(q[2]), np.sin(q[2])])
    left = np.array([-heading[1], heading[0]])
    L = _laser_xy(q)
    near_behind = L - 0.8 * heading  # nearest of all, but behind the laser
    front_far = L + 2.5 * heading + 0.3 * left
    front_near = L + 1.6 * heading - 0.5 * left
    _diagram, context, sensor, _ = _build_scene([near_behind, front_far, front_near], q)
    d, alpha = _read(sensor, context)
    d_expected, alpha_expected = _analytic_reading(q, front_near)
    assert d == pytest.approx(d_expected, abs=1e-9)
    assert alpha == pytest.approx(alpha_expected, abs=1e-9)
    assert alpha > 0  # on the right
    # Only an obstacle behind: nothing is read (max range, α = 0).
    _diagram, context, sensor, _ = _build_scene([near_behind], q)
    assert _read(sensor, context) == (SENSOR.max_range_m, 0.0)
    # Beyond the maximum range: nothing either.
    params = RangeSensorParams(max_range_m=2.0)
    _diagram, context, sensor, _ = _build_scene([L + 2.5 * heading], q, sensor_params=params)
    assert _read(sensor, context) == (2.0, 0.0)


def test_range_sensor_with_explicit_geometry_ids():
    q = np.zeros(6)
    L = _laser_xy(q)
    first, second = L + np.array([1.0, 0.0]), L + np.array([2.0, 0.5])
    _diagram, context, sensor, _ = _build_scene([first, second], q, explicit_ids=True)
    d, alpha = _read(sensor, context)  # only the last obstacle's id was given
    d_expected, alpha_expected = _analytic_reading(q, second)
    assert d == pytest.approx(d_expected, abs=1e-9)
    assert alpha == pytest.approx(alpha_expected, abs=1e-9)


@pytest.mark.parametrize("psi", [0.0, 2.0])
def test_platform_turns_away_from_the_obstacle_side(psi):
    """RangeSensor → ObstacleAvoidance: left obstacle → ω_obs < 0, right → > 0, ahead → > 0."""
    q = np.array([0.3, 0.1, psi, 0.0, 0.0, 0.0])
    heading = np.array([np.cos(psi), np.sin(psi)])
    left = np.array([-heading[1], heading[0]])
    L = _laser_xy(q)
    cases = {"left": 0.35, "right": -0.35, "ahead": 0.0}
    for side, lateral in cases.items():
        center = L + 0.8 * heading + lateral * left
        diagram, context, sensor, avoidance = _build_scene([center], q)
        simulator = Simulator(diagram, context)
        simulator.AdvanceTo(1.0)
        d, alpha = _read(sensor, context)
        assert d < PARAMS.d_o_m
        u_obs, w_obs = avoidance.GetOutputPort("obstacle_v").Eval(
            avoidance.GetMyContextFromRoot(context)
        )
        assert u_obs > 0.05  # slows down (v0 gets −u_obs)
        if side == "left":
            assert alpha < 0 and w_obs < -0.05  # clockwise: turn right
        elif side == "right":
            assert alpha > 0 and w_obs > 0.05  # counter-clockwise: turn left
        else:
            assert alpha == pytest.approx(0.0, abs=1e-9) and w_obs > 0.05  # sign(0) = 1
    # Far away (beyond d_o): nothing.
    diagram, context, sensor, avoidance = _build_scene([L + 3.0 * heading], q)
    Simulator(diagram, context).AdvanceTo(0.5)
    np.testing.assert_array_equal(
        avoidance.GetOutputPort("obstacle_v").Eval(avoidance.GetMyContextFromRoot(context)),
        [0.0, 0.0],
    )


# --------------------------------------------------------------------------------------------
# Parameters
# --------------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("d_o_m", 0.0, r"obstacle\.d_o_m must be > 0"),
        ("k_u_obs", -1.0, r"obstacle\.k_u_obs must be > 0"),
        ("k_w_obs", 0.0, r"obstacle\.k_w_obs must be > 0"),
        ("I", 0.0, r"obstacle\.I must be > 0"),
        ("B", -0.5, r"obstacle\.B must be > 0"),
        ("K", float("nan"), r"obstacle\.K must be > 0"),
        ("rate_hz", 0.0, r"obstacle\.rate_hz must be > 0"),
    ],
)
def test_bad_parameters_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        ObstacleAvoidanceParams(**{field: value})
    params = ObstacleAvoidanceParams()
    setattr(params, field, value)
    with pytest.raises(ValueError, match=message):
        params.validate()
    with pytest.raises(ValueError, match=message):
        ObstacleAvoidance(params)


@pytest.mark.parametrize(
    ("field", "value", "message"),
    [
        ("fov_rad", 4.0, r"range_sensor\.fov_rad must be <= π"),
        ("fov_rad", 0.0, r"range_sensor\.fov_rad must be > 0"),
        ("max_range_m", -1.0, r"range_sensor\.max_range_m must be > 0"),
        ("obstacle_prefix", "", r"range_sensor\.obstacle_prefix must be a non-empty string"),
    ],
)
def test_bad_range_sensor_parameters_name_the_field(field, value, message):
    with pytest.raises(ValueError, match=message):
        RangeSensorParams(**{field: value})
    params = RangeSensorParams()
    setattr(params, field, value)
    with pytest.raises(ValueError, match=message):
        params.validate()
    with pytest.raises(ValueError, match=message):
        RangeSensor(params, PIONEER)


@pytest.mark.parametrize(
    "laser", [LaserDescription(float("inf"), LASER.height_m), LaserDescription(0.1, -0.1)]
)
def test_a_bad_laser_pose_of_the_robot_is_refused(laser):
    """The laser's pose is the robot description's: a bad one is named with its file."""
    description = dataclasses.replace(PIONEER.description, laser=laser)
    with pytest.raises(ValueError, match=r"robot\.yaml: laser must give a finite offset_x_m"):
        description.validate("robot.yaml")


def test_an_avoidance_distance_beyond_the_laser_range_is_refused():
    """d_o (controller.avoidance) must be less than the laser's range (range_sensor), which
    the controller learns from the station."""
    scenario = load_scenario([], ["controller.avoidance.d_o_m=9.0", "robot.plant=reduced"])
    station = make_station(scenario)
    controller = PaperController(station.scenario.controller.config, station.info)
    with pytest.raises(
        ValueError,
        match=r"controller\.avoidance\.d_o_m \(9 m\) must be less than the laser's "
        r"range_sensor\.max_range_m \(8 m\)",
    ):
        controller.block_params()


# --------------------------------------------------------------------------------------------
# With the kinematic controller: the platform goes round, the image stays put
# --------------------------------------------------------------------------------------------


def _footprint_clearance(q, center, radius):
    """Distance (m) from the platform's 0.508 × 0.497 m footprint to a cylinder."""
    c, s = np.cos(q[2]), np.sin(q[2])
    r = np.asarray(center) - q[:2]
    x_P, y_P = c * r[0] + s * r[1], -s * r[0] + c * r[1]
    return np.hypot(max(abs(x_P) - 0.254, 0.0), max(abs(y_P) - 0.2485, 0.0)) - radius


def _kinematic_run(kin, use_obstacle_avoidance, center, radius, T=30.0):
    """Eq. (9) with v = v_c at 30 Hz; target 2 m ahead driving along +x at 0.3 m/s.

    The target is only its two marker points here (it drives through the cylinder).
    """
    from mmvs_drake.control.kinematic_controller import compute_kinematic_command
    from mmvs_drake.robot.kinematics import q_dot
    from mmvs_drake.vision.projection import project

    f, dt = 550.0, 1.0 / 30.0
    params = ObstacleAvoidanceParams(rate_hz=1 / dt)
    A_d, b_d = impedance_zoh(params.I, params.B, params.K, dt)
    q = np.array([0.0, 0.0, 0.0, 0.0, 0.62, -1.23])
    p_T, v_T = np.array([2.0, 0.0]), np.array([0.3, 0.0, 0.0])

    def features(q, p_T):
        X_CW = kin.X_WC(q).inverse()
        p_C = np.vstack([X_CW @ [p_T[0], p_T[1], z] for z in (0.95, 0.65)])
        return project(p_C, f).reshape(-1), p_C[:, 2]

    xi0, _ = features(q, p_T)
    kc = kinematic_params(
        theta_d=list(kin.optimal_arm_angles()),
        xi_d=list(xi0[[0, 1, 3]]),
        rate_hz=1 / dt,
        use_obstacle_avoidance=use_obstacle_avoidance,
    )
    x = np.zeros(4)
    clearance, error_px = np.inf, 0.0
    for _ in range(round(T / dt)):
        xi, depths = features(q, p_T)
        d, alpha = cylinder_range_reading(q, SENSOR, [(center, radius, 0.35)], PIONEER)
        F_u, F_w = repulsion_forces(d, alpha, params.d_o_m, params.k_u_obs, params.k_w_obs)
        x = np.concatenate([A_d @ x[:2] + b_d * F_u, A_d @ x[2:] + b_d * F_w])
        cmd = compute_kinematic_command(
            kc, kin, q, xi, np.ones(2), depths, v_T, np.array([x[0], x[2]])
        )
        q = q + dt * q_dot(q, cmd.v_c, PIONEER)
        p_T = p_T + dt * v_T[:2]
        clearance = min(clearance, _footprint_clearance(q, center, radius))
        error_px = max(error_px, float(np.max(np.abs(cmd.xi_tilde_px))))
    return clearance, error_px, q


def test_default_gains_take_the_platform_round_an_obstacle_on_its_path():
    from mmvs_drake.robot.kinematics import RobotKinematics

    kin = RobotKinematics(PIONEER)
    center, radius = np.array([2.25, 0.2]), 0.3  # on the path, a little to the left
    clearance_off, _, _ = _kinematic_run(kin, False, center, radius)
    assert clearance_off < 0  # without avoidance the platform drives into it
    clearance, error_px, q_end = _kinematic_run(kin, True, center, radius)
    assert clearance > 0.1
    assert error_px < 1.0  # the avoidance lives in the null space: the image barely moves
    assert q_end[1] < 0  # went round on the right, away from the obstacle's side


def test_params_load_with_yaml_load_typed():
    from pydrake.common.yaml import yaml_load_typed

    params = yaml_load_typed(schema=ObstacleAvoidanceParams, data="d_o_m: 1.2\nI: 0.1\n")
    params.validate()
    assert params.d_o_m == 1.2 and params.I == 0.1 and params.k_w_obs == 4.0
    bad = yaml_load_typed(schema=ObstacleAvoidanceParams, data="B: -1.0\n")
    with pytest.raises(ValueError, match=r"obstacle\.B must be > 0"):
        bad.validate()
