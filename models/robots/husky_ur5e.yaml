# husky_ur5e: a Husky-class skid-steer platform with a UR5e-class arm and a wrist
# camera (models/husky_ur5e.sdf; frames, datasheet values and choices in
# docs/robots.md#husky_ur5e). What the model file does not hold. The arm's joint
# limits (position, velocity, effort) are the SDF's (UR5e datasheet).
name: husky_ur5e
description: "Husky-class skid-steer platform + UR5e-class 6-DOF arm, wrist camera"
model: package://mmvs_drake_models/husky_ur5e.sdf
platform_body: platform
platform_kind: differential
arm_joints: [shoulder_pan, shoulder_lift, elbow, wrist_1, wrist_2, wrist_3]
camera_frame: camera
camera_body: camera_link
# |u| (m/s): the Husky datasheet's maximum speed. |ω| (rad/s), our choice (the
# datasheet gives none): a skid-steer turns about an effective track of 1.875 × its
# 0.5708 m track (wheel_separation_multiplier of Clearpath's husky_control), 1.07 m,
# so wheels at the full 1.0 m/s turn it at 2·1.0/1.07 = 1.87 rad/s; 1.8 rad/s stays
# just inside what the drive can reach.
platform_velocity_limits: [1.0, 1.8]
# Stall efforts (our choice, a few-hundred-watt 24 V drive per side): F_u = 300 N,
# 150 N per side (24.8 N·m at each side's wheels, r = 0.165 m), 0.43 g on the
# 70.7 kg robot, within the tires' traction μ·m·g = 347 N at μ = 0.5, and above
# what the acceleration limit asks (70.7 × 3 + 10.8 + 10.8 × 1.0 = 234 N at 1 m/s);
# τ_ω = 85 N·m, both sides' 150 N in opposition at the half track 0.2854 m
# (85.6 N·m), within traction (2 × 347/2 × 0.2854 = 99 N·m) and above what the yaw
# acceleration limit asks at the largest yaw inertia (12.1 kg·m² × 6 + scrub
# 2.71 × 1.8 + 5.42 = 83 N·m, arm stretched sideways).
platform_effort_limits: [300.0, 85.0]
# As the Pioneer's (models/robots/pioneer_cyton.yaml): the motors' torque-speed
# envelope reaches 0 at 1.05 × each channel's velocity limit.
no_load_speed_ratio: 1.05
# Payload ratings (kg). camera_link: the UR5e datasheet's 5 kg payload less the
# 0.1 kg camera; at the worst pose (stretched horizontally) it needs 106 N·m of
# shoulder_lift's 150 N·m (margin 1.41; tests/test_husky_ur5e_model.py).
# platform: the Husky datasheet's 75 kg less the arm (20.6 kg, UR5e datasheet) and
# the camera (0.1 kg): 54.3 kg (the UR5e's control box, not modelled, would be
# part of it).
payload_rating_kg:
  camera_link: 4.9
  platform: 54.3
# Half-length and half-width (m) of the footprint: the Husky's 990 × 670 mm.
footprint_half_extents_m: [0.495, 0.335]
# The laser of the obstacle avoidance: at the front bumper (a Husky's usual lidar
# mount, our choice), 0.45 m ahead of P's origin (the front is at 0.495 m), 0.30 m above
# the floor (below the 0.39 m top, above the 0.13 m clearance).
laser: {offset_x_m: 0.45, height_m: 0.30}
# Rates of change of the velocity references (m/s², rad/s²: u, ω, six joint rates).
# u, ω: Clearpath's husky_control limits (3.0 m/s², 6.0 rad/s²). Joints, our choice
# (UR does not publish acceleration limits): 1.5 rad/s², so that no joint reversing at it
# back-drives another held at its velocity limit past its no-load speed (mmvs check's
# back-drive probes, docs/robots.md#acceleration-limits: the closest the shoulder lift
# under u, 1.048 ×, its gravity alone 1.039 ×; at 10 rad/s², the elbow under the shoulder
# lift 1.115 ×). Experiment II asks at most 0.47 rad/s² of a joint.
acceleration_limits: [3.0, 6.0, 1.5, 1.5, 1.5, 1.5, 1.5, 1.5]
# Home pose (rad; [0, -75, 90, -15, 90, 0] deg, our choice): upper arm 75° above the
# horizontal, elbow at 90° (the elbow's best-conditioned angle, sin = 1), wrist_1 =
# −(shoulder_lift + elbow) keeps wrist_2's axis vertical, wrist_2 = 90° (far from
# the wrist singularity at 0) turns the tool axis forward. The camera then looks
# along +x of P, horizontally, 0.762 m above the floor (between the target's
# markers at its typical 0.6 and 0.9 m), 0.613 m ahead of P's origin, on the
# centre line.
home_arm_angles: [0.0, -1.3089969389957472, 1.5707963267948966, -0.2617993877991494,
                  1.5707963267948966, 0.0]
# The parameters of the robot's plants: a scenario's robot.plant starts from the one
# it names (mmvs_drake/robot/plant_params.py).
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    # PI velocity servos, the ServoParams design rule: double pole at s = −a,
    # kp = 2·a·m − b, ki = a²·m, β = 0.5, with m the mass-matrix diagonal at the home
    # pose (Drake, reflected rotor inertia included; recomputed to 2 % by
    # tests/test_husky_ur5e_model.py) and b the viscous resistance of the channel.
    #   u: m = 70.7 kg (the whole robot), b = 10.8 N·s/m, a = 4 rad/s (settling ≈ 1 s;
    #      slower than the Pioneer's 6 for a robot 5.4 × heavier).
    #   ω: m = 7.362 kg·m² (6.15–12.1 over the arm's postures), b = 2.71 N·m·s/rad,
    #      a = 6 rad/s (≈ 0.67 s).
    #   joints: m = [1.918, 2.740, 1.316, 0.1293, 0.1096, 0.1023] kg·m², b = the SDF's
    #      damping [0.5 × 3, 0.1 × 3], a = 20 rad/s (≈ 0.2 s, 5 × the platform's u loop;
    #      1/a = 0.05 s, the Pioneer scenarios' joint time constant).
    # The platform's 1/a (0.25 s, 0.17 s) lie inside the adaptive law's default χ box
    # for θ1, θ2 ([0.05, 1] s). Explicit loops at h = 2 ms: kp·h/m = 0.016 (u),
    # 0.023 (ω), 0.08 (joints) at home; at most 0.028 (ω) and 0.22 (joints) and a
    # spectral radius of h·M_arm⁻¹·Kp ≤ 0.28 over random postures (the tests' 200), far below 2.
    servo:
      kp_platform: [554.8, 85.64]
      ki_platform: [1131.0, 265.0]
      kp_joints: [76.24, 109.1, 52.13, 5.072, 4.283, 3.993]
      ki_joints: [767.4, 1096.0, 526.3, 51.72, 43.83, 40.93]
      setpoint_weight: 0.5
      joint_limit_gain: 5.0         # the Pioneer's rule k = a/4 (critically damped approach to a
                                    #   limit) at a = 20; at π rad/s it acts within 0.63 rad
      overload_hold_s: 0.5          # as the Pioneer's
    # Tire model: the Pioneer's TireParams scaled by the mass ratio 70.7/13.05 = 5.42.
    # c_lat·h/m = 27100 × 0.002/70.7 = 0.77 at h = 2 ms (≤ 1; the Pioneer's 0.77);
    # rolling 10.8 N ≈ 0.016·m·g as the Pioneer's; the scrub terms scale by mass only
    # (the Husky's longer wheelbase would raise them; χ is identified on this model).
    tires: {c_lat: 27100.0, rolling_viscous_u: 10.8, rolling_coulomb_u_N: 10.8,
            scrub_viscous_w: 2.71, scrub_coulomb_w_Nm: 5.42, coulomb_speed_u: 0.01,
            coulomb_speed_w: 0.02}
    # Gear-reflected rotor inertia ρ²·I_rotor (kg·m²), our choice (UR does not publish
    # it): harmonic drives of ratio ρ = 101 (the figure commonly reported for UR
    # joints), rotor inertia 5e-5 kg·m² on the size-3 joints (150 N·m) and 1e-5 on the
    # size-1 wrists (28 N·m): 101² × 5e-5 = 0.51, 101² × 1e-5 = 0.102. They dominate
    # the wrists' inertia, as on a real geared wrist.
    joint_reflected_inertia_kgm2: [0.51, 0.51, 0.51, 0.102, 0.102, 0.102]
  reduced:
    # Identified on the multibody robot by mmvs identify --robot husky_ur5e (u 89.2 %,
    # ω 93.7 % validation fit).
    chi: package://mmvs_drake_models/husky_ur5e_chi.yaml
    # The reduced plant's first-order joint servos: 1/a of the joint servos above.
    joint_time_constants_s: [0.05, 0.05, 0.05, 0.05, 0.05, 0.05]
# The robot's first layer of every scenario run on it (docs/robots.md): the settings
# of the paper's controllers (paper, no_feedforward, ibvs) sized for this robot.
scenario:
  controller:
    kinematic:
      theta_d: [0.0, -0.6795561076105948, 1.0703410797663082, -0.2470932144733528, 1.7347300949415856, 0.0]  # the arm's manipulability maximum
      # By experiment2.yaml's reasoning for the Pioneer, scaled by this robot's limits:
      # W = 1 (plain minimum norm); L_D = [1.0, 0.41, 0.1 × 6] × the velocity limits
      # (the Pioneer's L_D [0.7, 1.0, 0.1] over its limits [0.7, 2.44, 1.0]) and
      # D = L_D/5 (as the Pioneer's); k_v keeps the Pioneer's 10 s pull towards θd
      # (D_j·k_v = 0.0628 × 1.6 = 0.1 /s).
      W: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      D: [0.2, 0.148, 0.0628, 0.0628, 0.0628, 0.0628, 0.0628, 0.0628]
      L_D: [1.0, 0.74, 0.314, 0.314, 0.314, 0.314, 0.314, 0.314]
      k_v: [1.6, 1.6, 1.6, 1.6, 1.6, 1.6]
    adaptive:
      # The Pioneer's (experiment2.yaml), kept with the identified χ (Experiment II:
      # 1.6 px): H the paper's; K_v = 10 /s stays far below the 100 Hz deadbeat
      # gain a/(exp(a·T) − 1) ≈ 98 /s for the servo poles a = 4, 6 /s; L_v the
      # Pioneer's fraction (0.2) of the acceleration limits [3, 6]; γ⁻¹ and Γ the
      # Pioneer's.
      H: [33.4, 16.7]
      K_v: [10.0, 10.0]
      L_v: [0.6, 1.2]
      gamma_inv: [2.0, 2.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [0.0001, 0.0001, 0.00001, 0.00001, 0.00001, 0.00001]
      # From the platform's limits (1.0 m/s, 1.8 rad/s) a stop in about 1.5 s, as the
      # Pioneer's; a joint stops from π rad/s in about 0.5 s (within its 10 rad/s²).
      hold_deceleration: [0.67, 1.2, 6.0, 6.0, 6.0, 6.0, 6.0, 6.0]
      # The box of χ̂. θ1, θ2 (identified 0.278, 0.213: the servo time constants 1/a =
      # 0.25 s, 0.17 s) in [0.05, 1], as the Pioneer's; the centripetal terms θ3, θ5 in
      # [−0.2, 0.2]; θ4, θ6 (identified 1.050, 0.997) in [0.45, 2.2], a factor 2.2 either
      # way, so that χ̂(0) = 0.5 χ (the fault catalogue's chi-error-severe) is inside.
      chi_min: [0.05, 0.05, -0.2, 0.45, -0.2, 0.45]
      chi_max: [1.0, 1.0, 0.2, 2.2, 0.2, 2.2]
