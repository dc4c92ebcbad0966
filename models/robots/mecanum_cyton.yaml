# mecanum_cyton: a KUKA youBot-class mecanum platform carrying the 3-DOF Cyton-like arm of
# pioneer_cyton (models/mecanum_cyton.sdf; derivations in docs/robots.md and
# mmvs_drake/robot/omni.py). Numbers recomputed by tests/test_omni.py.
name: mecanum_cyton
description: "KUKA youBot-class mecanum (omnidirectional) base + 3-DOF Cyton-like arm, eye-in-hand camera"
model: package://mmvs_drake_models/mecanum_cyton.sdf
platform_body: platform
platform_kind: omnidirectional       # v = [u, v_y, ω, θ̇1..3], u and v_y in the platform frame P
arm_joints: [theta1, theta2, theta3]
camera_frame: camera
camera_body: camera_link
# |u|, |v_y| (m/s): KUKA youBot datasheet, max. 0.8 m/s. |ω| (rad/s): a wheel at 0.8 m/s
# turns the base at 0.8/(l_x + l_y) = 0.8/(0.228 + 0.158) = 2.07 rad/s; 2.0. (The
# wheels' true bound is the diamond |u| + |v_y| + 0.386|ω| <= 0.8; these are its corners.)
platform_velocity_limits: [0.8, 0.8, 2.0]
# F_x, F_y (N), τ_ω (N·m): our choice from traction (the datasheet gives no drive force):
# 4 wheels, 20 N each (μ ≈ 0.4 on a wheel's 53 N load), F = 4·20 = 80 N (0.37 g on
# the 21.75 kg robot), τ = 80 N × (l_x + l_y) = 30.9 N·m → 30.
platform_effort_limits: [80.0, 80.0, 30.0]
no_load_speed_ratio: 1.05            # as pioneer_cyton (the motors' torque-speed envelope)
# camera_link: the arm's rating (same arm, limits.arm_payload_capacity_kg: 0.536 kg,
# rated 0.5). platform: KUKA youBot datasheet payload, 20 kg.
payload_rating_kg: {camera_link: 0.5, platform: 20.0}
# Half-length and half-width (m) of the footprint: the youBot-class 0.58 × 0.38 m base.
footprint_half_extents_m: [0.29, 0.19]
# The laser of the obstacle avoidance: at the front (the youBot's usual Hokuyo mount,
# our choice), 0.26 m ahead of P's origin (the front is at 0.29 m), 0.12 m above the
# floor, on top of the 0.14 m chassis' front.
laser: {offset_x_m: 0.26, height_m: 0.12}
# u̇, v̇_y (m/s²): below the stall acceleration less the resistance,
# (80 − 6 − 4·0.8)/21.75 = 3.3 m/s² (v_y, the harder channel), so a reference ramping at the
# limit can be followed: 3.0. ω̇ (rad/s²): 3, far below what the drive could (τ/I_P =
# 30/0.866 = 35); θ̈ (rad/s²): 2.5. So no channel reversing at its limit back-drives
# another held at its velocity limit past its no-load speed (mmvs check's back-drive
# probes, docs/robots.md#acceleration-limits: the closest θ2 under u, 1.049 ×; with ω̇ and
# θ̈ at 10, θ3 under θ2 1.130 × and θ1 under ω 1.079 ×). Experiment II asks at most
# 0.25 m/s², 0.22 rad/s² of the base and 1.45 rad/s² of a joint.
acceleration_limits: [3.0, 3.0, 3.0, 2.5, 2.5, 2.5]
# The arm's pose when a scenario gives no q0 for this robot (our choice): the upper arm
# 0.35 rad up and the forearm level (θ2 + θ3 = 0), so the camera looks forward,
# horizontally, 0.64 m above the floor, as a target placed from ξ(0) needs (at θd,
# [0, 0.6155, −1.2310], the camera looks 0.62 rad down at the floor).
home_arm_angles: [0.0, 0.35, -0.35]
# The floor only resists each channel. Viscous
# [b_x N·s/m, b_y N·s/m, b_ω N·m·s/rad], Coulomb [F_cx N, F_cy N, τ_c N·m]; our choice:
#   u: as pioneer_cyton's rolling resistance, b_x = 2, F_cx = 3.0 (0.014·m·g).
#   v_y: twice u's: sideways, the wheels turn as fast as for u and the rollers also roll
#     (√2 times faster) under load: b_y = 4, F_cy = 6.0.
#   ω: every wheel's contact moves at (l_x + l_y)|ω|, half forward-like and half
#     sideways-like: b_ω = (b_x + b_y)/2·0.386² = 0.45, τ_c = (F_cx + F_cy)/2·0.386 = 1.74.
omni_resistance:
  viscous: [2.0, 4.0, 0.45]
  coulomb: [3.0, 6.0, 1.74]
# The parameters of the robot's plants: a scenario's robot.plant starts from the one
# it names (mmvs_drake/robot/plant_params.py).
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    servo:
      # Double pole at −a (ServoParams' rule): kp = 2am − b, ki = a²m, with Drake's mass matrix
      # of the planar joint at θd, the arm's posture while it tracks (m = 21.75 kg, I_P =
      # 0.8663 kg·m² about P's origin)
      # and b of omni_resistance. a = 6, 6, 10 rad/s as pioneer_cyton's u, ω (settling ≈ 4/a):
      #   u: 2·6·21.75 − 2 = 259, 36·21.75 = 783;  v_y: 261 − 4 = 257, 783;
      #   ω: 2·10·0.8663 − 0.45 = 16.88, 100·0.8663 = 86.63.
      kp_platform: [259.0, 257.0, 16.88]
      ki_platform: [783.0, 783.0, 86.63]
      # Joints: a = 40 rad/s, inertias at θd with the reflected rotor inertia
      # (0.02227, 0.02426, 0.00730 kg·m²), damping 0.01: pioneer_cyton's values (same arm).
      kp_joints: [1.77, 1.93, 0.57]
      ki_joints: [35.6, 38.8, 11.7]
      setpoint_weight: 0.5               # puts the PI's zero on the double pole (ServoParams)
      joint_limit_gain: 10.0             # ServoParams' default (k <= a/4 for the joints)
      overload_hold_s: 0.5               # ServoParams' default
    # The tire model of a unicycle does not apply: the mecanum rollers leave the base free
    # sideways (no lateral constraint: c_lat = 0) and the floor's resistance per channel is
    # omni_resistance below (the unicycle's rolling and scrub terms are 0). Only the Coulomb
    # terms' smoothing speeds are used, pioneer_cyton's (ε_u for u and v_y, ε_ω for ω).
    tires: {c_lat: 0.0, rolling_viscous_u: 0.0, rolling_coulomb_u_N: 0.0, scrub_viscous_w: 0.0,
            scrub_coulomb_w_Nm: 0.0, coulomb_speed_u: 0.01, coulomb_speed_w: 0.02}
    joint_reflected_inertia_kgm2: [3.5e-3, 3.5e-3, 3.5e-3]   # as pioneer_cyton (Dynamixel-class servos)
  reduced:
    # No χ file: the Martins χ (6) is for differential platforms. χ_omni (11, omni.py) of the
    # PI servos below, closed form (omni_chi_from_pi_servos): χ1..3 = ((1 − β) kp + b)/ki,
    # χ4..8 = 0 (the integral action rejects the coupling forces at low frequency), χ9..11 = 1:
    #   χ1 = (0.5·259 + 2)/783 = 0.16794   χ2 = (0.5·257 + 4)/783 = 0.16922
    #   χ3 = (0.5·16.88 + 0.45)/86.63 = 0.10262
    # (≈ 1/a + b/(2a²m): the servos' 1/a = 1/6 s and 1/10 s). PD servos would give the
    # ratios of omni_chi_from_pd_servos instead (m/k, m x_c/k, 1 + b/k).
    chi: [0.16794, 0.16922, 0.10262, 0.0, 0.0, 0.0, 0.0, 0.0, 1.0, 1.0, 1.0]
    joint_time_constants_s: [0.05, 0.05, 0.05]               # as pioneer_cyton (experiment2)
# The robot's first layer of every scenario run on it (docs/robots.md): the settings
# of the paper's controllers (paper, no_feedforward, ibvs) sized for this robot.
scenario:
  controller:
    kinematic:
      theta_d: [0.0, 0.6154278247889681, -1.2309010831536176]  # the arm's manipulability maximum
      W: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]                    # plain minimum norm, as experiment2
      # The paper's D, L_D, with v_y given u's (a translational channel of the same speed
      # scale: L_D = 0.7 m/s stays below the 0.8 m/s limit).
      D: [0.14, 0.14, 0.2, 0.02, 0.02, 0.02]
      L_D: [0.7, 0.7, 1.0, 0.1, 0.1, 0.1]
      k_v: [5.0, 5.0, 5.0]                                 # as experiment2 (same arm)
    adaptive:
      # Channels u, v_y, ω. H: the paper's u value for both translational channels (same servo
      # design a = 6), its ω value for ω; H·M̄ is symmetric since χ7 = χ8 = 0 in plants.reduced.chi
      # (for an identified χ: h2·χ7 = h3·χ8, see omni.py).
      H: [33.4, 33.4, 16.7]
      K_v: [10.0, 10.0, 10.0]                              # as experiment2: a stiff velocity loop
      L_v: [1.0, 1.0, 2.0]                                 # as experiment2, v_y as u
      # χ1..3 (inertias) as experiment2's θ1, θ2; the velocity and coupling terms χ4..11 as its
      # θ3..θ6 (a larger gain; the σ-modification small, γ⁻¹Γ ≤ 2e-4 /s).
      gamma_inv: [2.0, 2.0, 2.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]
      # From the platform's limits (0.8, 0.8 m/s, 2.0 rad/s) a stop in about 1.5 s, as the
      # Pioneer's; an arm joint stops from its 1 rad/s in 0.5 s.
      hold_deceleration: [0.5, 0.5, 1.5, 2.0, 2.0, 2.0]
      # The box of χ̂: the inertia terms χ1..3 (the servos' time constants, 0.1..0.17 s here)
      # in [0.02, 1]; the coupling terms χ4..8 (0 for PI servos, m/k or m x_c/k for PD ones,
      # below 0.1 here) in [−0.2, 0.2]; the static gains χ9..11 in [0.5, 2], as the Pioneer's.
      chi_min: [0.02, 0.02, 0.02, -0.2, -0.2, -0.2, -0.2, -0.2, 0.5, 0.5, 0.5]
      chi_max: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2, 0.2, 2.0, 2.0, 2.0]
