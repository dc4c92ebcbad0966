"""The kinematic laws of the controller registry: the closed loops they give, their safety
layers, the registry's names, and a list's entry by index in ``--set``.

With perfect velocity tracking (v = v_c) and no damping, eq. (7) with the command of each
law gives a closed loop in normalized image coordinates that the law promises:

- ``paper``: ξ̃̇_n = −L_K tanh(L_K⁻¹ K ξ̃_n) (eq. 13), whatever the target does;
- ``no_feedforward``: ξ̃̇_n = −L_K tanh(L_K⁻¹ K ξ̃_n) + J_o,n ʷṗ (the target's motion
  is left in the error dynamics);
- ``ibvs``: ξ̃̇_n = −K ξ̃_n + J_o,n ʷṗ (linear, unsaturated).
"""

import dataclasses

import numpy as np
import pytest
from paper_robot import PIONEER, kinematic_params
from scenes import F_PX, random_scene

from mmvs_drake.control.kinematic_controller import (
    LAWS,
    compute_kinematic_command,
    normalized_visual_jacobians,
)
from mmvs_drake.control.registry import (
    ALIASES,
    BUILTIN,
    choice_names,
    controller_class,
    split_choice,
    variant_layer,
)
from mmvs_drake.control.visual_servo import VisualServoController
from mmvs_drake.experiments.cli import make_parser
from mmvs_drake.experiments.run import spec_from_args
from mmvs_drake.robot.kinematics import RobotKinematics
from mmvs_drake.robot.limits import robot_limits
from mmvs_drake.scenarios.scenario import load_scenario

LIMITS = robot_limits(PIONEER).velocity


@pytest.fixture(scope="module")
def kinematics() -> RobotKinematics:
    return RobotKinematics(PIONEER)


def _expected_error_rate_n(law, params, xi_tilde_n, J_o_n, p_dot):
    K, L_K = np.asarray(params.K), np.asarray(params.L_K)
    if law == "ibvs":
        return -K * xi_tilde_n + J_o_n @ p_dot
    rate = -L_K * np.tanh(K * xi_tilde_n / L_K)
    return rate if law == "paper" else rate + J_o_n @ p_dot


@pytest.mark.parametrize("law", LAWS)
def test_each_law_gives_its_closed_loop(kinematics, law):
    rng = np.random.default_rng(31)
    base = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()), law=law)
    checked = 0
    while checked < 5:
        q, _, _, features, depths = random_scene(kinematics, rng)
        p_dot = rng.uniform(-0.3, 0.3, 3) * np.array([1, 1, 0.2])
        obstacle_v = rng.uniform(-0.5, 0.5, 2)
        cmd = compute_kinematic_command(
            base, kinematics, q, features, np.ones(2), depths, p_dot, obstacle_v
        )
        if cmd.damping_squared > 0:
            continue
        checked += 1
        J_n, J_o_n = normalized_visual_jacobians(
            features,
            depths,
            kinematics.X_WC(q).rotation().inverse().matrix(),
            kinematics.camera_jacobian(q),
            F_PX,
        )
        # ξ̃̇ = −ξ̇ = −(J v_c − J_o ṗ), normalized.
        error_rate_n = -(J_n @ cmd.v_c - J_o_n @ p_dot)
        expected = _expected_error_rate_n(law, base, cmd.xi_tilde_px / F_PX, J_o_n, p_dot)
        np.testing.assert_allclose(error_rate_n, expected, rtol=1e-9, atol=1e-12)
        # The null-space objectives are the same for every law (they move no feature).
        np.testing.assert_allclose(J_n @ cmd.secondary, np.zeros(3), atol=1e-12)
        assert np.linalg.norm(cmd.secondary) > 1e-6


def test_ibvs_differs_from_the_paper_only_by_its_primary_term(kinematics):
    """Far off (tanh saturated), IBVS asks for more than the paper's law; same secondary."""
    rng = np.random.default_rng(32)
    q, _, _, features, depths = random_scene(kinematics, rng)
    paper = kinematic_params(theta_d=list(kinematics.optimal_arm_angles()))
    ibvs = dataclasses.replace(paper, law="ibvs")
    args = (kinematics, q, features, np.ones(2), depths, np.zeros(3), np.zeros(2))
    a, b = compute_kinematic_command(paper, *args), compute_kinematic_command(ibvs, *args)
    np.testing.assert_allclose(a.secondary, b.secondary, atol=1e-12)
    J_n, _ = normalized_visual_jacobians(
        features,
        depths,
        kinematics.X_WC(q).rotation().inverse().matrix(),
        kinematics.camera_jacobian(q),
        F_PX,
    )
    K, L_K, e = np.asarray(paper.K), np.asarray(paper.L_K), a.xi_tilde_px / F_PX
    np.testing.assert_allclose(J_n @ a.primary, L_K * np.tanh(K * e / L_K), atol=1e-12)
    np.testing.assert_allclose(J_n @ b.primary, K * e, atol=1e-12)


@pytest.mark.parametrize("law", LAWS)
def test_every_law_keeps_the_bound_and_the_search(kinematics, law):
    rng = np.random.default_rng(33)
    # Stiff gains, so that every law (the saturated ones too) asks for more than the limits.
    params = kinematic_params(
        theta_d=list(kinematics.optimal_arm_angles()), law=law, K=[3.0] * 3, L_K=[3.0] * 3
    )
    q, _, _, features, depths = random_scene(kinematics, rng)
    far = features.copy()
    far[[0, 2]] += 230.0  # the target far to the side: a large command
    still = np.zeros(3)
    cmd = compute_kinematic_command(
        params, kinematics, q, far, np.ones(2), depths, still, np.zeros(2), LIMITS
    )
    free = compute_kinematic_command(
        params, kinematics, q, far, np.ones(2), depths, still, np.zeros(2)
    )
    s = min(1.0, float(np.min(LIMITS / np.abs(free.v_c))))
    assert s < 1.0
    assert cmd.scale == pytest.approx(s, rel=1e-12)
    np.testing.assert_allclose(cmd.v_c, s * free.v_c, rtol=1e-12)
    # Lost features with an estimate: the law searches; past search_time_s it stops.
    lost = (np.full(4, np.nan), np.zeros(2), np.full(2, np.nan), np.zeros(3), np.zeros(2))
    p_hat = kinematics.X_WC(q) @ np.array([0.0, 0.0, 2.0])
    search = compute_kinematic_command(params, kinematics, q, *lost, LIMITS, p_hat, 1.0)
    assert search.searching and np.linalg.norm(search.v_c) > 0
    stop = compute_kinematic_command(
        params, kinematics, q, *lost, LIMITS, p_hat, params.search_time_s + 0.04
    )
    assert stop.stopped
    np.testing.assert_array_equal(stop.v_c, np.zeros(5))


def test_an_unknown_law_is_refused_by_name():
    # The law is the controller's: an unknown controller is refused by name, and the
    # derived field kinematic.law cannot be set in a layer, naming where it comes from.
    with pytest.raises(ValueError, match=r"unknown controller 'visual_magic'"):
        load_scenario("experiment2", controller="visual_magic")
    with pytest.raises(ValueError, match=r"controller\.kinematic\.law cannot be set"):
        load_scenario("experiment2", ["controller.kinematic.law=visual_magic"])
    with pytest.raises(ValueError, match=r"kinematic\.law must be one of"):
        kinematic_params(law="visual_magic")


def test_registry_names_every_law_with_every_mode_and_keeps_the_old_names():
    # The paper's controller and its baselines (pbvs, a controller of its own, has its
    # own variants: its disambiguation).
    laws = {name: cls for name, cls in BUILTIN.items() if issubclass(cls, VisualServoController)}
    assert [cls.law for cls in laws.values()] == list(LAWS)
    assert set(BUILTIN) - set(laws) == {"pbvs"}
    variants = [split_choice(name) for name in choice_names() if "+" in name]
    variants = [(name, variant) for name, variant in variants if name in laws]
    assert len(variants) == 9
    assert {
        (controller_class(name).law, variant_layer(name, variant)["adaptive"]["mode"])
        for name, variant in variants
    } == {(law, mode) for law in LAWS for mode in ("adaptive", "fixed", "none")}
    assert ALIASES == {"adaptive": "paper+adaptive", "fixed": "paper+fixed", "none": "paper+none"}
    assert split_choice("none") == ("paper", "none")
    with pytest.raises(ValueError, match="unknown controller 'pid'; known: paper, no_feedforward"):
        controller_class("pid")


@pytest.mark.parametrize(
    "name, law, mode",
    [
        ("ibvs+none", "ibvs", "none"),
        ("fixed", "paper", "fixed"),
        ("no_feedforward+adaptive", "no_feedforward", "adaptive"),
    ],
)
def test_run_controller_selects_the_law_and_the_compensator(name, law, mode):
    args = make_parser().parse_args(["run", "experiment2", "--controller", name])
    scenario = spec_from_args(args).load()
    choice = scenario.controller
    assert (choice.cls.law, choice.config.adaptive.mode) == (law, mode)


def test_set_takes_a_list_entry_by_its_index():
    base = load_scenario("experiment2")
    changed = load_scenario(
        "experiment2", ["q0[2]=0.25", "controller.kinematic.K[1]=0.2", "q0[5]=-0.1"]
    )
    expected_q0 = list(base.q0)
    expected_q0[2], expected_q0[5] = 0.25, -0.1
    assert changed.q0 == expected_q0
    K = base.controller.config.kinematic.K
    assert changed.controller.config.kinematic.K == [K[0], 0.2, K[2]]
    # An index over an earlier layer's list: the layers apply in order.
    assert load_scenario("experiment2", ["q0=[1, 2, 3, 4, 5, 6]", "q0[0]=9"]).q0 == [
        9.0,
        2.0,
        3.0,
        4.0,
        5.0,
        6.0,
    ]


@pytest.mark.parametrize(
    "text, message",
    [
        ("q0[6]=1", r"--set q0\[6\]=1: index 6 is out of range: q0 has 6 entries"),
        ("duration_s[0]=1", r"duration_s is not a list \(it is float\)"),
        ("q0[-1]=1", r"--set expects KEY=VALUE with a dotted KEY"),
        ("q0[1][2]=1", r"--set expects KEY=VALUE with a dotted KEY"),
        ("target[0].speed_mps=1", r"--set expects KEY=VALUE with a dotted KEY"),
        ("nope[1]=2", r"nope is not a field of the scenario"),
        ("q0[2]=abc", r"--set q0\[2\]=abc"),
    ],
)
def test_a_bad_index_is_refused_with_the_override_named(text, message):
    with pytest.raises(ValueError, match=message):
        load_scenario("experiment2", [text])
