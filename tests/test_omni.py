"""The omnidirectional platform: kinematics, velocity-input model, SDF and description.

The model is checked against an independent Newton–Euler simulation about the
centre of mass in the world frame (scipy), the SDF against Drake's mass matrix and
pioneer_cyton's camera pose.
"""

from pathlib import Path

import numpy as np
import pytest
import yaml
from paper_robot import PIONEER
from pydrake.multibody.plant import MultibodyPlant
from scipy.integrate import solve_ivp

from mmvs_drake.robot import models, package
from mmvs_drake.robot.martins import martins_control_regressor, martins_regressor
from mmvs_drake.robot.omni import (
    NUM_OMNI_PARAMETERS,
    body_velocity,
    holonomic_map,
    omni_accel,
    omni_chi_from_pd_servos,
    omni_chi_from_pi_servos,
    omni_control_regressor,
    omni_coriolis_matrix,
    omni_mass_matrix,
    omni_regressor,
    omni_yaw_rate_bound,
    validate_omni_chi,
)

MODELS = Path(__file__).resolve().parents[1] / "models"
SDF = MODELS / "mecanum_cyton.sdf"
DESCRIPTION = MODELS / "robots" / "mecanum_cyton.yaml"
#: Martins' θ1..θ6 are these entries of χ_omni when v_y ≡ 0 (docs/paper.md#omni-model).
MARTINS_OF_OMNI = [0, 2, 5, 8, 7, 10]


def random_chi(rng: np.random.Generator) -> np.ndarray:
    chi = rng.uniform(-0.5, 0.5, NUM_OMNI_PARAMETERS)
    chi[[0, 1, 2]] = rng.uniform(0.1, 1.0, 3)
    chi[[8, 9, 10]] = rng.uniform(0.8, 1.5, 3)
    chi[[6, 7]] = rng.uniform(-0.05, 0.05, 2)
    return chi


# --------------------------------------------------------------------------------------
# Kinematics
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("n", [0, 1, 3])
def test_holonomic_map_and_body_velocity_are_inverses(n):
    rng = np.random.default_rng(10 + n)
    for _ in range(20):
        q = rng.uniform(-4, 4, 3 + n)
        v = rng.normal(size=3 + n)
        big_n = holonomic_map(q, n)
        assert big_n.shape == (3 + n, 3 + n)
        np.testing.assert_allclose(body_velocity(q, big_n @ v), v, atol=1e-12)
        np.testing.assert_allclose(big_n.T @ big_n, np.eye(3 + n), atol=1e-12)
        v_plant = rng.normal(size=3 + n)
        np.testing.assert_allclose(big_n @ body_velocity(q, v_plant), v_plant, atol=1e-12)


def test_holonomic_map_closed_form():
    # ψ = 30°: u = 1, v_y = 2 → ẋ = cos30 − 2 sin30, ẏ = sin30 + 2 cos30.
    q = np.array([5.0, -1.0, np.pi / 6, 0.3])
    v_plant = holonomic_map(q, 1) @ np.array([1.0, 2.0, 0.7, -0.4])
    c, s = np.sqrt(3) / 2, 0.5
    np.testing.assert_allclose(v_plant, [c - 2 * s, s + 2 * c, 0.7, -0.4], atol=1e-15)
    with pytest.raises(ValueError, match="q must have 4"):
        holonomic_map(np.zeros(3), 1)


# --------------------------------------------------------------------------------------
# The model
# --------------------------------------------------------------------------------------


def test_regressor_is_mass_and_coriolis_matrices():
    rng = np.random.default_rng(1)
    for _ in range(50):
        chi, a, v, vc = random_chi(rng), rng.normal(size=3), rng.normal(size=3), rng.normal(size=3)
        expected = omni_mass_matrix(chi) @ a + omni_coriolis_matrix(chi, v) @ v
        np.testing.assert_allclose(omni_regressor(a, v) @ chi, expected, atol=1e-12)
        control = omni_mass_matrix(chi) @ a + omni_coriolis_matrix(chi, v) @ vc
        np.testing.assert_allclose(omni_control_regressor(a, v, vc) @ chi, control, atol=1e-12)
        np.testing.assert_array_equal(omni_control_regressor(a, v, v), omni_regressor(a, v))


def test_accel_inverts_the_model():
    rng = np.random.default_rng(2)
    for _ in range(50):
        chi, v, v_ref = random_chi(rng), rng.normal(size=3), rng.normal(size=3)
        a = omni_accel(chi, v, v_ref)
        assert np.all(np.isfinite(a))
        np.testing.assert_allclose(omni_regressor(a, v) @ chi, v_ref, atol=1e-12)
        np.testing.assert_allclose(
            a, np.linalg.solve(omni_mass_matrix(chi), v_ref - omni_coriolis_matrix(chi, v) @ v)
        )


def test_model_by_hand():
    # χ = 1..11 / 10, v = [0.5, 0.2, 1], a = [1, 2, 3]:
    # u:   0.1·1 − 0.4·0.2·1 − 0.6·1² + 0.9·0.5          = −0.13
    # v_y: 0.2·2 + 0.5·0.5·1 + 0.7·3 + 1.0·0.2            = 2.95
    # ω:   0.3·3 + 0.8·(2 + 0.5·1) + 1.1·1                = 4.0
    chi = np.arange(1, 12) / 10.0
    v, a = np.array([0.5, 0.2, 1.0]), np.array([1.0, 2.0, 3.0])
    np.testing.assert_allclose(omni_regressor(a, v) @ chi, [-0.13, 2.95, 4.0], atol=1e-12)
    np.testing.assert_allclose(omni_accel(chi, v, [-0.13, 2.95, 4.0]), a, atol=1e-12)


def test_without_lateral_motion_it_is_martins_model():
    rng = np.random.default_rng(3)
    for _ in range(20):
        u, w, du, dw, uc, wc = rng.normal(size=6)
        y = omni_regressor([du, 0.0, dw], [u, 0.0, w])
        phi = omni_control_regressor([du, 0.0, dw], [u, 0.0, w], [uc, 0.0, wc])
        np.testing.assert_array_equal(
            y[[0, 2]][:, MARTINS_OF_OMNI], martins_regressor([du, dw], [u, w])
        )
        np.testing.assert_array_equal(
            phi[[0, 2]][:, MARTINS_OF_OMNI], martins_control_regressor([du, dw], [u, w], [uc, wc])
        )
        others = [i for i in range(NUM_OMNI_PARAMETERS) if i not in MARTINS_OF_OMNI]
        np.testing.assert_array_equal(y[[0, 2]][:, others], 0.0)


# A rigid platform: 21.75 kg, I_P = 0.866 kg·m² about P's origin, centre of mass 0.05 m ahead.
MASS, YAW_INERTIA, COM_X = 21.75, 0.866, 0.05
RESISTANCE = np.array([2.0, 4.0, 0.45])


def reference(t: float) -> np.ndarray:
    """Smooth references (m/s, m/s, rad/s) from 0 at t = 0 (no step)."""
    return np.array([0.4 * np.sin(0.7 * t), 0.3 * np.sin(0.5 * t), 0.8 * np.sin(0.9 * t)])


def newton_euler(kp, ki, beta, duration):
    """The platform's body-frame velocities under PI servos, simulated about the centre of mass.

    State: the centre of mass's position and velocity in W, ψ, ω and the servos'
    integrals. Efforts (at P's origin, in P): ``kp(β v_ref − v) + ki ∫e − b v``.
    Newton: ``m a_c = R F``; Euler about the centre of mass: ``I_c ω̇ = τ − x_c F_y``.
    """
    i_cm = YAW_INERTIA - MASS * COM_X**2

    def body(state):
        psi, vcx, vcy, w = state[2], state[3], state[4], state[5]
        c, s = np.cos(psi), np.sin(psi)
        # v_P = v_c − ω × (R r_c), r_c = (x_c, 0)
        vpx, vpy = vcx + w * s * COM_X, vcy - w * c * COM_X
        return np.array([c * vpx + s * vpy, -s * vpx + c * vpy, w]), c, s

    def rhs(t, state):
        v, c, s = body(state)
        v_ref = reference(t)
        effort = kp * (beta * v_ref - v) + ki * state[6:9] - RESISTANCE * v
        fx, fy, tau = effort
        return np.concatenate(
            [
                state[3:5],
                [state[5]],
                [(c * fx - s * fy) / MASS, (s * fx + c * fy) / MASS],
                [(tau - COM_X * fy) / i_cm],
                v_ref - v,
            ]
        )

    t = np.linspace(0.0, duration, 401)
    sol = solve_ivp(rhs, (0, duration), np.zeros(9), t_eval=t, rtol=1e-10, atol=1e-12)
    return t, np.array([body(x)[0] for x in sol.y.T])


def omni_model(chi, duration):
    t = np.linspace(0.0, duration, 401)
    sol = solve_ivp(
        lambda t, v: omni_accel(chi, v, reference(t)),
        (0, duration),
        np.zeros(3),
        t_eval=t,
        rtol=1e-10,
        atol=1e-12,
    )
    return sol.y.T


def test_pd_servo_model_matches_newton_euler():
    # Proportional servos (d = 0, ki = 0, β = 1): the model is exact.
    kp = np.array([150.0, 120.0, 9.0])
    chi = omni_chi_from_pd_servos(MASS, YAW_INERTIA, COM_X, kp, np.zeros(3), RESISTANCE)
    _, v_ne = newton_euler(kp, np.zeros(3), 1.0, 8.0)
    v_model = omni_model(chi, 8.0)
    assert np.max(np.abs(v_ne)) > 0.3  # the references moved the platform
    np.testing.assert_allclose(v_model, v_ne, atol=1e-7)


def test_pi_servo_equivalent_chi_predicts_the_velocities():
    # The design rule of the description (a = 6, 6, 10): the PI-equivalent χ predicts
    # every channel within 3 % of its reference's amplitude (measured 1.5, 2.5, 0.6 %: what
    # it leaves out is mostly the coupling forces' derivative over ki, m·d(v_y ω)/dt / ki
    # ≈ 21.75·0.3·0.8·0.9/783 = 6 mm/s on u); the naive m/kp ratios are off by 5-6.5 %.
    a = np.array([6.0, 6.0, 10.0])
    inertia = np.array([MASS, MASS, YAW_INERTIA])
    kp, ki = 2 * a * inertia - RESISTANCE, a**2 * inertia
    _, v_ne = newton_euler(kp, ki, 0.5, 15.0)
    amplitude = np.array([0.4, 0.3, 0.8])
    chi = omni_chi_from_pi_servos(kp, ki, RESISTANCE, 0.5)
    error = np.max(np.abs(omni_model(chi, 15.0) - v_ne), axis=0) / amplitude
    assert np.all(error < 0.03), error
    naive = chi.copy()
    naive[:3] = inertia / kp
    naive_error = np.max(np.abs(omni_model(naive, 15.0) - v_ne), axis=0) / amplitude
    assert np.all(naive_error > 2 * error), (naive_error, error)


def test_lyapunov_conditions():
    kp, kd = np.array([150.0, 120.0, 9.0]), np.array([3.0, 2.0, 0.1])
    chi = omni_chi_from_pd_servos(MASS, YAW_INERTIA, COM_X, kp, kd, RESISTANCE)
    rng = np.random.default_rng(4)
    hm = np.diag(kp) @ omni_mass_matrix(chi)
    np.testing.assert_allclose(hm, hm.T, atol=1e-12)
    assert np.all(np.linalg.eigvalsh(hm) > 0)
    assert omni_yaw_rate_bound(chi, kp) == np.inf
    for w in rng.uniform(-5, 5, 5):
        hc = np.diag(kp) @ omni_coriolis_matrix(chi, [0.1, 0.2, w])
        np.testing.assert_allclose((hc + hc.T) / 2, np.diag(kp + RESISTANCE), atol=1e-12)
    # Another H: a finite bound, exact by the eigenvalues on either side of it.
    h = np.array([33.4, 33.4, 16.7])
    bound = omni_yaw_rate_bound(chi, h)
    assert 0 < bound < np.inf
    for w, sign in ((0.999 * bound, 1), (1.001 * bound, -1)):
        hc = np.diag(h) @ omni_coriolis_matrix(chi, [0.0, 0.0, w])
        assert sign * np.min(np.linalg.eigvalsh((hc + hc.T) / 2)) > 0


def test_validate_omni_chi():
    chi = np.arange(1, 12) / 10.0
    chi[[6, 7]] = 0.1  # χ2·χ3 = 0.06 > χ7·χ8 = 0.01
    np.testing.assert_array_equal(validate_omni_chi("chi", list(chi)), chi)
    with pytest.raises(ValueError, match="chi must have 11"):
        validate_omni_chi("chi", chi[:6])
    with pytest.raises(ValueError, match="finite"):
        validate_omni_chi("chi", np.where(np.arange(11) == 4, np.nan, chi))
    for i in (0, 1, 2, 8, 9, 10):
        bad = chi.copy()
        bad[i] = 0.0
        with pytest.raises(ValueError, match=rf"χ\[{i + 1}\] must be > 0"):
            validate_omni_chi("chi", bad)
    bad = chi.copy()
    bad[6] = bad[7] = 1.0  # χ2·χ3 = 0.06 < χ7·χ8 = 1
    with pytest.raises(ValueError, match="det"):
        validate_omni_chi("chi", bad)


# --------------------------------------------------------------------------------------
# The SDF and the description
# --------------------------------------------------------------------------------------


def mecanum_plant():
    plant = MultibodyPlant(0.0)
    (instance,) = package.make_parser(plant).AddModels(file_name=str(SDF))
    models._add_planar_base(plant, instance, "platform", "platform_planar")
    plant.Finalize()
    return plant, instance


@pytest.fixture(scope="module")
def description():
    with open(DESCRIPTION, encoding="utf-8") as f:
        return yaml.safe_load(f)


def test_sdf_masses_and_camera():
    plant, instance = mecanum_plant()
    context = plant.CreateDefaultContext()
    assert plant.num_positions() == 6 and plant.num_velocities() == 6
    assert plant.GetBodyByName("platform", instance).default_mass() == 20.0
    # 20 (base) + 1.0 (riser) + 0.25 + 0.25 + 0.20 (links) + 0.05 (camera)
    assert plant.CalcTotalMass(context) == pytest.approx(21.75, abs=1e-12)
    # The same arm at the same heights: the camera's pose is pioneer_cyton's.
    pioneer = MultibodyPlant(0.0)
    models.add_mobile_manipulator(pioneer, PIONEER)
    pioneer.Finalize()
    pioneer_context = pioneer.CreateDefaultContext()
    rng = np.random.default_rng(5)
    for _ in range(5):
        q = np.concatenate([rng.uniform(-2, 2, 3), rng.uniform(-1, 1, 3)])
        plant.SetPositions(context, q)
        pioneer.SetPositions(pioneer_context, q)
        X_WC = plant.GetFrameByName("camera").CalcPoseInWorld(context)
        X_WC_pioneer = pioneer.GetFrameByName("camera").CalcPoseInWorld(pioneer_context)
        np.testing.assert_allclose(X_WC.GetAsMatrix4(), X_WC_pioneer.GetAsMatrix4(), atol=1e-12)
    # Drake's camera convention at q = 0: optical axis +z_C along +x_W, x_C = −y_W, y_C = −z_W.
    plant.SetPositions(context, np.zeros(6))
    R_WC = plant.GetFrameByName("camera").CalcPoseInWorld(context).rotation().matrix()
    np.testing.assert_allclose(R_WC, [[0, 0, 1], [-1, 0, 0], [0, -1, 0]], atol=1e-12)
    # The platform's solid box, and the joints of the description.
    spatial = plant.GetBodyByName("platform").default_spatial_inertia()
    np.testing.assert_allclose(
        np.diag(spatial.CalcRotationalInertia().CopyToFullMatrix3()),
        np.array([0.2733, 0.5933, 0.8013]) + 20.0 * np.array([0.07**2, 0.07**2, 0.0]),
        rtol=1e-12,
    )
    for joint in ("theta1", "theta2", "theta3"):
        assert plant.HasJointNamed(joint, instance)


def test_servo_gains_from_the_mass_matrix(description):
    plant, _ = mecanum_plant()
    context = plant.CreateDefaultContext()
    theta_d = [0.0, 0.6155, -1.2310]  # the gains are designed at θd, the tracking posture
    plant.SetPositions(context, np.concatenate([[0.0, 0.0, 0.0], theta_d]))
    mass_matrix = plant.CalcMassMatrix(context)
    servo = description["plants"]["multibody"]["servo"]
    b = np.array(description["omni_resistance"]["viscous"])
    inertia = np.diag(mass_matrix)[:3]
    a = np.array([6.0, 6.0, 10.0])
    np.testing.assert_allclose(servo["kp_platform"], 2 * a * inertia - b, rtol=0.02)
    np.testing.assert_allclose(servo["ki_platform"], a**2 * inertia, rtol=0.02)
    joints = np.diag(mass_matrix)[3:] + np.array(
        description["plants"]["multibody"]["joint_reflected_inertia_kgm2"]
    )
    np.testing.assert_allclose(servo["kp_joints"], 2 * 40.0 * joints - 0.01, rtol=0.02)
    np.testing.assert_allclose(servo["ki_joints"], 40.0**2 * joints, rtol=0.02)
    # The reduced plant's χ is the closed form of the written gains.
    chi = omni_chi_from_pi_servos(
        servo["kp_platform"], servo["ki_platform"], b, servo["setpoint_weight"]
    )
    chi_nominal = description["plants"]["reduced"]["chi"]
    np.testing.assert_allclose(chi_nominal, chi, rtol=1e-4, atol=1e-12)
    validate_omni_chi("plants.reduced.chi", chi_nominal)
    h = description["scenario"]["controller"]["adaptive"]["H"]
    assert omni_yaw_rate_bound(chi_nominal, h) == np.inf


def test_description_sizes(description):
    n = len(description["arm_joints"])
    assert description["platform_kind"] == "omnidirectional"
    for key in ("platform_velocity_limits", "platform_effort_limits"):
        assert len(description[key]) == 3
    assert len(description["acceleration_limits"]) == 3 + n
    for key in ("kp_platform", "ki_platform"):
        assert len(description["plants"]["multibody"]["servo"][key]) == 3
    assert len(description["plants"]["reduced"]["chi"]) == NUM_OMNI_PARAMETERS
    controller = description["scenario"]["controller"]
    kinematic, adaptive = controller["kinematic"], controller["adaptive"]
    sizes = [len(kinematic[k]) for k in ("W", "D", "L_D", "k_v", "theta_d")]
    assert sizes == [3 + n] * 3 + [n] * 2
    assert [len(adaptive[k]) for k in ("H", "K_v", "L_v")] == [3] * 3
    assert [len(adaptive[k]) for k in ("gamma_inv", "Gamma")] == [NUM_OMNI_PARAMETERS] * 2
    resistance = description["omni_resistance"]
    assert len(resistance["viscous"]) == len(resistance["coulomb"]) == 3
    assert set(description["payload_rating_kg"]) == {"camera_link", "platform"}
