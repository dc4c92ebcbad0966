"""The husky_ur5e model (``models/husky_ur5e.sdf``) and description (``robots/husky_ur5e.yaml``).

Checked against the datasheets they cite (Clearpath Husky, Universal Robots UR5e), an
independent numpy forward kinematics of the UR5e's DH table, closed forms of the home
pose, the servo design rule of ``ServoParams`` recomputed from Drake's mass matrix, and
central finite differences of the camera's pose.

The files are read from the ``models/`` folder next to this test's folder (the source
tree under test), not from the installed models package.
"""

from pathlib import Path

import numpy as np
import pytest
from pydrake.common.yaml import yaml_load
from pydrake.math import RotationMatrix
from pydrake.multibody.plant import MultibodyPlant
from pydrake.multibody.tree import JacobianWrtVariable, PlanarJoint

from mmvs_drake.robot.package import PACKAGE_URL_PREFIX, make_parser

MODELS = Path(__file__).resolve().parents[1] / "models"
SDF = MODELS / "husky_ur5e.sdf"
DESCRIPTION = MODELS / "robots" / "husky_ur5e.yaml"

#: Keys of a robot description (the lead's schema).
SCHEMA_KEYS = {
    "name", "description", "model", "platform_body", "platform_kind", "arm_joints",
    "camera_frame", "camera_body", "platform_velocity_limits", "platform_effort_limits",
    "no_load_speed_ratio", "payload_rating_kg", "acceleration_limits", "home_arm_angles",
    "footprint_half_extents_m", "laser", "plants", "scenario",
}  # fmt: skip
#: Keys of its plants' parameters (plants.multibody, plants.reduced).
MULTIBODY_KEYS = {"plant_config", "servo", "tires", "joint_reflected_inertia_kgm2"}
REDUCED_KEYS = {"chi", "joint_time_constants_s"}
JOINTS = ("shoulder_pan", "shoulder_lift", "elbow", "wrist_1", "wrist_2", "wrist_3")

# Universal Robots, UR5e technical specifications / DH parameters (standard DH, m, rad).
UR5E_D = np.array([0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996])
UR5E_A = np.array([0.0, -0.425, -0.3922, 0.0, 0.0, 0.0])
UR5E_ALPHA = np.array([np.pi / 2, 0.0, 0.0, np.pi / 2, -np.pi / 2, 0.0])
UR5E_LINK_MASSES_KG = np.array([3.761, 8.058, 2.846, 1.37, 1.3, 0.365])
UR5E_WEIGHT_KG = 20.6
UR5E_PAYLOAD_KG = 5.0
UR5E_TORQUES_NM = np.array([150.0, 150.0, 150.0, 28.0, 28.0, 28.0])
UR5E_SPEED_RADPS = np.deg2rad(180.0)
UR5E_RANGE_RAD = np.deg2rad(360.0)
# Clearpath Robotics, Husky UGV datasheet.
HUSKY_MASS_KG = 50.0
HUSKY_PAYLOAD_KG = 75.0
HUSKY_MAX_SPEED_MPS = 1.0
HUSKY_TOP_M = 0.39
CAMERA_MASS_KG = 0.1  # the SDF's camera_link (our choice)

H_S = 0.002  # the robot's plant step (plants.multibody.plant_config.time_step), s
G = 9.81  # Drake's default gravity, m/s²


@pytest.fixture(scope="module")
def description() -> dict:
    return yaml_load(filename=str(DESCRIPTION))


def multibody(description) -> dict:
    """The description's multibody plant parameters (plants.multibody)."""
    return description["plants"]["multibody"]


def reduced(description) -> dict:
    """The description's reduced plant parameters (plants.reduced)."""
    return description["plants"]["reduced"]


def make_plant(reflected_inertia=None) -> tuple[MultibodyPlant, object]:
    """The robot in a continuous plant with the planar joint world→platform (q = [x, y, ψ, θ])."""
    plant = MultibodyPlant(0.0)
    (instance,) = make_parser(plant).AddModels(file_name=str(SDF))
    plant.AddJoint(
        PlanarJoint(
            "platform_planar", plant.world_frame(), plant.GetFrameByName("platform", instance)
        )
    )
    if reflected_inertia is not None:
        for name, inertia in zip(JOINTS, reflected_inertia, strict=True):
            actuator = plant.GetJointActuatorByName(name, instance)
            actuator.set_default_rotor_inertia(float(inertia))
            actuator.set_default_gear_ratio(1.0)
    plant.Finalize()
    return plant, instance


def positions(plant, x_y_psi, theta) -> np.ndarray:
    """Plant positions from the platform pose [x, y, ψ] and the arm angles (6)."""
    q = np.zeros(plant.num_positions())
    planar = plant.GetJointByName("platform_planar")
    q[planar.position_start() : planar.position_start() + 3] = x_y_psi
    for name, angle in zip(JOINTS, theta, strict=True):
        q[plant.GetJointByName(name).position_start()] = angle
    return q


def arm_velocity_indices(plant) -> np.ndarray:
    return np.array([plant.GetJointByName(name).velocity_start() for name in JOINTS])


def dh_forward_kinematics(theta: np.ndarray) -> np.ndarray:
    """X_B6 (4×4) of the standard DH table: Π Rz(θi) Tz(di) Tx(ai) Rx(αi) (numpy only)."""
    X = np.eye(4)
    for th, d, a, al in zip(theta, UR5E_D, UR5E_A, UR5E_ALPHA, strict=True):
        ct, st, ca, sa = np.cos(th), np.sin(th), np.cos(al), np.sin(al)
        X = X @ np.array(
            [
                [ct, -st * ca, st * sa, a * ct],
                [st, ct * ca, -ct * sa, a * st],
                [0.0, sa, ca, d],
                [0.0, 0.0, 0.0, 1.0],
            ]
        )
    return X


def test_description_has_the_schema_keys_and_names_the_model(description):
    assert set(description) == SCHEMA_KEYS
    assert set(multibody(description)) == MULTIBODY_KEYS
    assert set(reduced(description)) == REDUCED_KEYS
    assert set(description["scenario"]) == {"controller"}
    assert description["name"] == "husky_ur5e"
    assert description["model"] == PACKAGE_URL_PREFIX + SDF.name
    assert reduced(description)["chi"] == PACKAGE_URL_PREFIX + "husky_ur5e_chi.yaml"
    assert description["arm_joints"] == list(JOINTS)
    assert description["platform_kind"] == "differential"
    assert multibody(description)["plant_config"]["time_step"] == H_S
    n, delta = len(JOINTS), 2 + len(JOINTS)
    for part, key, size in (
        (description, "acceleration_limits", delta),
        (description, "home_arm_angles", n),
        (multibody(description), "joint_reflected_inertia_kgm2", n),
        (reduced(description), "joint_time_constants_s", n),
    ):
        assert len(part[key]) == size, key
    servo = multibody(description)["servo"]
    assert len(servo["kp_platform"]) == len(servo["ki_platform"]) == 2
    assert len(servo["kp_joints"]) == len(servo["ki_joints"]) == n
    controller = description["scenario"]["controller"]
    kinematic, adaptive = controller["kinematic"], controller["adaptive"]
    sizes = [len(kinematic[k]) for k in ("theta_d", "W", "D", "L_D", "k_v")]
    assert sizes == [n, delta, delta, delta, n]
    assert [len(adaptive[k]) for k in ("H", "K_v", "L_v", "gamma_inv", "Gamma")] == [2, 2, 2, 6, 6]
    assert description["platform_velocity_limits"][0] == HUSKY_MAX_SPEED_MPS


def test_sdf_parses_with_its_bodies_frames_and_masses(description):
    plant, instance = make_plant()
    assert plant.num_positions() == plant.num_velocities() == 3 + 6
    context = plant.CreateDefaultContext()
    for body in (description["platform_body"], description["camera_body"]):
        plant.GetBodyByName(body, instance)
    plant.GetFrameByName(description["camera_frame"], instance)
    links = ["shoulder_link", "upper_arm_link", "forearm_link", "wrist_1_link", "wrist_2_link"]
    links.append("wrist_3_link")
    masses = [plant.GetBodyByName(name).default_mass() for name in links]
    np.testing.assert_allclose(masses, UR5E_LINK_MASSES_KG, rtol=0, atol=1e-12)
    arm = sum(masses) + plant.GetBodyByName("arm_base").default_mass()
    assert arm == pytest.approx(UR5E_WEIGHT_KG, abs=1e-9)
    assert plant.GetBodyByName("platform").default_mass() == HUSKY_MASS_KG
    total = plant.CalcTotalMass(context)
    assert total == pytest.approx(HUSKY_MASS_KG + UR5E_WEIGHT_KG + CAMERA_MASS_KG, abs=1e-9)
    # What the platform carries (arm + camera) is within the Husky's payload, and the
    # platform's rating is what is left of it.
    carried = total - HUSKY_MASS_KG
    assert carried <= HUSKY_PAYLOAD_KG
    assert description["payload_rating_kg"]["platform"] == pytest.approx(
        HUSKY_PAYLOAD_KG - carried, abs=1e-9
    )
    assert description["payload_rating_kg"]["camera_link"] == pytest.approx(
        UR5E_PAYLOAD_KG - CAMERA_MASS_KG, abs=1e-9
    )
    # Solid-box inertia of the platform (datasheet envelope and mass) about its centre.
    spatial = plant.GetBodyByName("platform").default_spatial_inertia()
    size = np.array([0.99, 0.67, 0.39])
    expected = HUSKY_MASS_KG / 12.0 * (np.sum(size**2) - size**2)
    I_Bcm = spatial.Shift(spatial.get_com()).CalcRotationalInertia().CopyToFullMatrix3()
    np.testing.assert_allclose(I_Bcm, np.diag(expected), rtol=0, atol=1e-4)
    np.testing.assert_allclose(spatial.get_com(), [0.0, 0.0, HUSKY_TOP_M / 2], atol=1e-12)


def test_joint_limits_and_efforts_are_the_datasheet_values():
    plant, instance = make_plant()
    for name, torque in zip(JOINTS, UR5E_TORQUES_NM, strict=True):
        joint = plant.GetJointByName(name, instance)
        # The elbow is narrowed to ±π (self-collision, as in UR's ROS description).
        limit = np.pi if name == "elbow" else UR5E_RANGE_RAD
        assert joint.position_lower_limits()[0] == pytest.approx(-limit, abs=1e-12)
        assert joint.position_upper_limits()[0] == pytest.approx(limit, abs=1e-12)
        assert joint.velocity_upper_limits()[0] == pytest.approx(UR5E_SPEED_RADPS, abs=1e-12)
        assert plant.GetJointActuatorByName(name, instance).effort_limit() == torque
        assert joint.default_damping() > 0


def test_flange_matches_the_dh_forward_kinematics():
    plant, _ = make_plant()
    context = plant.CreateDefaultContext()
    base, flange = plant.GetFrameByName("arm_base"), plant.GetFrameByName("flange")
    rng = np.random.default_rng(7)
    for theta in [np.zeros(6), *rng.uniform(-np.pi, np.pi, size=(10, 6))]:
        plant.SetPositions(context, positions(plant, [0.3, -0.2, 0.4], theta))
        X_BF = plant.CalcRelativeTransform(context, base, flange).GetAsMatrix4()
        np.testing.assert_allclose(X_BF, dh_forward_kinematics(theta), rtol=0, atol=1e-9)
    # At zero angles, UR's published flange position (in B), p = (a2 + a3, −d4 − d6, d1 − d5).
    np.testing.assert_allclose(
        dh_forward_kinematics(np.zeros(6))[:3, 3], [-0.8172, -0.2329, 0.0628], atol=1e-12
    )


def test_home_pose_camera_looks_forward_horizontally(description):
    plant, _ = make_plant()
    context = plant.CreateDefaultContext()
    theta = np.array(description["home_arm_angles"])
    plant.SetPositions(context, positions(plant, [0.0, 0.0, 0.0], theta))
    X_PC = plant.CalcRelativeTransform(
        context, plant.GetFrameByName("platform"), plant.GetFrameByName("camera")
    )
    R = X_PC.rotation().matrix()
    # Drake's camera convention: z_C along +x_P, x_C right (−y_P), y_C down (−z_P).
    np.testing.assert_allclose(R[:, 2], [1.0, 0.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(R[:, 0], [0.0, -1.0, 0.0], atol=1e-6)
    np.testing.assert_allclose(R[:, 1], [0.0, 0.0, -1.0], atol=1e-6)
    # Closed form: upper arm 75° up, forearm 15° down, wrist_2's offset d5 down, the
    # tool axis forward (d6 + the camera's 0.025 m).
    e2, e3 = np.deg2rad(75.0), np.deg2rad(15.0)
    a2, a3 = -UR5E_A[1], -UR5E_A[2]
    height = HUSKY_TOP_M + UR5E_D[0] + a2 * np.sin(e2) - a3 * np.sin(e3) - UR5E_D[4]
    ahead = a2 * np.cos(e2) + a3 * np.cos(e3) + UR5E_D[5] + 0.025
    np.testing.assert_allclose(X_PC.translation(), [ahead, 0.0, height], atol=1e-9)
    assert 0.6 <= height <= 1.0
    assert height == pytest.approx(0.762, abs=5e-4)
    # Within the joint limits and far from the UR's singularities: elbow (sin θ3 = 0),
    # wrist (sin θ5 = 0) and shoulder (wrist centre on the shoulder_pan axis).
    for name, angle in zip(JOINTS, theta, strict=True):
        joint = plant.GetJointByName(name)
        assert joint.position_lower_limits()[0] < angle < joint.position_upper_limits()[0]
    assert abs(np.sin(theta[2])) == pytest.approx(1.0)
    assert abs(np.sin(theta[4])) == pytest.approx(1.0)
    p_BW = dh_forward_kinematics(theta)[:3, 3] - UR5E_D[5] * dh_forward_kinematics(theta)[:3, 2]
    assert np.hypot(p_BW[0], p_BW[1]) > 0.4  # m from the shoulder_pan axis


def servo_inertias(description) -> tuple[np.ndarray, np.ndarray]:
    """Mass-matrix diagonal at the home pose: [m (u), I_ψ (ω)] and the joints' (6)."""
    plant, _ = make_plant(multibody(description)["joint_reflected_inertia_kgm2"])
    context = plant.CreateDefaultContext()
    plant.SetPositions(context, positions(plant, [0, 0, 0], description["home_arm_angles"]))
    M = plant.CalcMassMatrix(context)
    planar = plant.GetJointByName("platform_planar").velocity_start()
    # At ψ = 0, x of W is the platform's forward direction u.
    platform = np.array([M[planar, planar], M[planar + 2, planar + 2]])
    arm = np.diag(M)[arm_velocity_indices(plant)]
    return platform, arm


def test_servo_gains_follow_the_design_rule_on_the_mass_matrix(description):
    """ServoParams' rule kp = 2am − b, ki = a²m (double pole at −a), m from Drake at home."""
    servo, tires = multibody(description)["servo"], multibody(description)["tires"]
    platform, arm = servo_inertias(description)
    plant, _ = make_plant()
    damping = np.array([plant.GetJointByName(name).default_damping() for name in JOINTS])
    # Joints: a = 1 / joint_time_constants_s (the description's own statement).
    a_joint = 1.0 / np.array(reduced(description)["joint_time_constants_s"])
    np.testing.assert_allclose(servo["kp_joints"], 2 * a_joint * arm - damping, rtol=0.02)
    np.testing.assert_allclose(servo["ki_joints"], a_joint**2 * arm, rtol=0.02)
    # Platform: the bandwidth a from ki = a²m, then kp must be 2am − b.
    b_platform = np.array([tires["rolling_viscous_u"], tires["scrub_viscous_w"]])
    a_platform = np.sqrt(np.array(servo["ki_platform"]) / platform)
    np.testing.assert_allclose(
        servo["kp_platform"], 2 * a_platform * platform - b_platform, rtol=0.02
    )
    np.testing.assert_allclose(a_platform, [4.0, 6.0], rtol=0.01)
    assert np.all(a_platform < a_joint.min())  # the platform is slower than the arm
    assert platform[0] == pytest.approx(HUSKY_MASS_KG + UR5E_WEIGHT_KG + CAMERA_MASS_KG)


def test_explicit_servo_loops_are_stable_at_2_ms_in_every_posture(description):
    """kp·h/I ≪ 2 on the mass-matrix diagonal, and ρ(h·M_arm⁻¹·Kp) ≪ 2, over random postures."""
    servo = multibody(description)["servo"]
    kp_arm = np.array(servo["kp_joints"])
    plant, _ = make_plant(multibody(description)["joint_reflected_inertia_kgm2"])
    context = plant.CreateDefaultContext()
    rows = arm_velocity_indices(plant)
    yaw_row = plant.GetJointByName("platform_planar").velocity_start() + 2
    upper = np.array([plant.GetJointByName(n).position_upper_limits()[0] for n in JOINTS])
    rng = np.random.default_rng(3)
    worst_joint, worst_rho, yaw = 0.0, 0.0, []
    for theta in rng.uniform(-upper, upper, size=(200, 6)):
        plant.SetPositions(context, positions(plant, [0, 0, 0], theta))
        M = plant.CalcMassMatrix(context)
        M_arm = M[np.ix_(rows, rows)]
        worst_joint = max(worst_joint, np.max(kp_arm * H_S / np.diag(M_arm)))
        eigenvalues = np.linalg.eigvals(H_S * np.linalg.solve(M_arm, np.diag(kp_arm)))
        worst_rho = max(worst_rho, np.max(np.abs(eigenvalues)))
        yaw.append(M[yaw_row, yaw_row])
    mass = HUSKY_MASS_KG + UR5E_WEIGHT_KG + CAMERA_MASS_KG
    assert servo["kp_platform"][0] * H_S / mass < 0.05
    assert servo["kp_platform"][1] * H_S / min(yaw) < 0.05
    assert worst_joint < 0.3
    assert worst_rho < 0.3
    # The yaw stall torque covers the yaw acceleration limit at the largest yaw inertia
    # (plus the scrub at the yaw-rate limit), and stays within traction.
    tires = multibody(description)["tires"]
    w_max = description["platform_velocity_limits"][1]
    scrub = tires["scrub_viscous_w"] * w_max + tires["scrub_coulomb_w_Nm"]
    tau_w = description["platform_effort_limits"][1]
    assert max(yaw) * description["acceleration_limits"][1] + scrub <= tau_w
    assert tau_w <= 0.5 * mass * G * 0.2854  # both sides' traction at the half track


def test_platform_efforts_tires_and_joint_accelerations_are_consistent(description):
    mass = HUSKY_MASS_KG + UR5E_WEIGHT_KG + CAMERA_MASS_KG
    tires, accel = multibody(description)["tires"], description["acceleration_limits"]
    # Tires: the explicit lateral force is within the refusal bound c_lat·h/m ≤ 1.
    assert tires["c_lat"] * H_S / mass <= 1.0
    f_u = description["platform_effort_limits"][0]
    rolling = tires["rolling_viscous_u"] * HUSKY_MAX_SPEED_MPS + tires["rolling_coulomb_u_N"]
    assert mass * accel[0] + rolling <= f_u <= 0.5 * mass * G
    # Joints at the worst (stretched, horizontal) pose, unloaded: gravity + M_ii·θ̈_max
    # within the stall torque; with the rated payload at the camera link, gravity alone.
    plant, _ = make_plant(multibody(description)["joint_reflected_inertia_kgm2"])
    context = plant.CreateDefaultContext()
    stretched = np.array([0.0, 0.0, 0.0, 0.0, np.pi / 2, 0.0])  # tool axis forward
    plant.SetPositions(context, positions(plant, [0, 0, 0], stretched))
    rows = arm_velocity_indices(plant)
    gravity = np.abs(plant.CalcGravityGeneralizedForces(context)[rows])
    inertia = np.diag(plant.CalcMassMatrix(context))[rows]
    assert np.all(gravity + inertia * np.array(accel[2:]) <= UR5E_TORQUES_NM)
    payload = description["payload_rating_kg"]["camera_link"]
    p_WL = plant.GetFrameByName("camera_link").CalcPoseInWorld(context).translation()
    holding = -plant.CalcGravityGeneralizedForces(context)[rows]
    for k, name in enumerate(JOINTS):
        # The torque about joint k that holds the payload's weight at the camera link.
        X_WJ = plant.GetJointByName(name).frame_on_child().CalcPoseInWorld(context)
        axis_W = X_WJ.rotation() @ plant.GetJointByName(name).revolute_axis()
        holding[k] -= axis_W @ np.cross(p_WL - X_WJ.translation(), [0.0, 0.0, -payload * G])
    holding = np.abs(holding)
    assert np.all(holding <= UR5E_TORQUES_NM)
    assert holding[1] == pytest.approx(106.0, abs=1.0)  # the docs' figure (margin 1.41)


def test_camera_jacobian_matches_central_differences():
    """Drake's J_V_WC (w.r.t. v, [angular; linear] in W) against differences of X_WC.

    The planar joint's q̇ = v, so a step of q along e_k is a step of v along e_k.
    """
    plant, _ = make_plant()
    context = plant.CreateDefaultContext()
    camera, world = plant.GetFrameByName("camera"), plant.world_frame()
    n = plant.num_velocities()
    np.testing.assert_allclose(plant.MapVelocityToQDot(context, np.arange(1.0, n + 1)),
                               np.arange(1.0, n + 1))  # fmt: skip
    rng = np.random.default_rng(11)
    eps = 1e-6
    for _ in range(20):
        q0 = positions(plant, rng.uniform(-2, 2, 3), rng.uniform(-np.pi, np.pi, 6))
        plant.SetPositions(context, q0)
        J = plant.CalcJacobianSpatialVelocity(
            context, JacobianWrtVariable.kV, camera, np.zeros(3), world, world
        )
        J_fd = np.empty_like(J)
        for k in range(n):
            poses = []
            for sign in (1.0, -1.0):
                q = q0.copy()
                q[k] += sign * eps
                plant.SetPositions(context, q)
                poses.append(camera.CalcPoseInWorld(context))
            X_plus, X_minus = poses
            dR = X_plus.rotation() @ X_minus.rotation().inverse()
            J_fd[:3, k] = _rotation_vector(dR) / (2 * eps)
            J_fd[3:, k] = (X_plus.translation() - X_minus.translation()) / (2 * eps)
        assert np.linalg.norm(J_fd - J) <= 1e-5 * np.linalg.norm(J)


def _rotation_vector(R: RotationMatrix) -> np.ndarray:
    """The rotation vector (axis × angle, rad) of ``R``."""
    angle_axis = R.ToAngleAxis()
    return angle_axis.axis() * angle_axis.angle()
