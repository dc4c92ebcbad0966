# The paper's robot: a Pioneer 3AT-like skid-steer platform carrying a 3-DOF
# Cyton-like arm with an eye-in-hand camera (docs/robots.md#pioneer_cyton).
# What the model file (mobile_manipulator.sdf) does not hold; the arm's joint
# limits (position, velocity, effort) are the SDF's. Read by
# mmvs_drake.robot.description.load_robot("pioneer_cyton").
name: pioneer_cyton
description: Pioneer 3AT-class skid-steer base + 3-DOF Cyton-class arm (the paper's robot)
model: package://mmvs_drake_models/mobile_manipulator.sdf
platform_body: platform
platform_kind: differential
arm_joints: [theta1, theta2, theta3]
camera_frame: camera
camera_body: camera_link
# |u| (m/s) and |ω| (rad/s) of the platform: a Pioneer 3AT's datasheet maximum
# speeds, 0.7 m/s and 140 deg/s.
platform_velocity_limits: [0.7, 2.44]
# Stall effort of the platform's drive: forward force (N) and yaw torque (N·m).
# 60 N is ≈ 0.47 g on the 13 kg robot, within the tires' traction.
platform_effort_limits: [60.0, 15.0]
# No-load speed of every drive channel (platform u, ω and the three joints) as a
# multiple of its velocity limit: the motors' torque-speed envelope (back-EMF)
# falls linearly from the stall effort at rest to 0 there, so no reference can
# drive a channel faster than this in steady state.
no_load_speed_ratio: 1.05
# Payload ratings (kg). camera_link: a point mass at the camera link's origin,
# from the arm's joint efforts at its worst (horizontal) pose with a holding
# margin of 2 (mmvs_drake.robot.limits.arm_payload_capacity_kg gives 0.536 kg;
# θ2 is the limiting joint; rated 0.5 kg). platform: the Pioneer 3AT's
# datasheet payload (12 kg).
payload_rating_kg:
  camera_link: 0.5
  platform: 12.0
# Half-length and half-width (m) of the footprint: the Pioneer 3AT's 0.508 × 0.497 m.
footprint_half_extents_m: [0.254, 0.2485]
# The laser of the obstacle avoidance (mobile_manipulator.sdf's `laser` visual): 0.20 m
# ahead of P's origin, 0.30 m above the floor.
laser: {offset_x_m: 0.20, height_m: 0.30}
# Largest rates of change of the velocity references (m/s², rad/s²: u, ω, θ̇1..3) the
# robot accepts, as a Pioneer's controller ramps its setpoints: 4 for every channel (u:
# 0.4 g, within what the 60 N drive gives the robot, 4.6 m/s²), so that no channel
# reversing at its limit back-drives another held at its velocity limit past its no-load
# 1.05 × (mmvs check's back-drive probes, docs/robots.md#acceleration-limits: the closest
# θ2 under u, 1.047 ×; at the former [5, 10, 10, 10, 10], θ3 under θ2 1.078 × and θ1
# under ω 1.064 ×, 1.060 × in the fault catalogue's reported-tight-fast-arc). The nominal
# experiments stay far below them (Experiment II asks at most 0.45 m/s², 0.31 rad/s² of
# the base and 1.6 rad/s² of a joint).
acceleration_limits: [4.0, 4.0, 4.0, 4.0, 4.0]
# The arm's pose of q0 when a scenario gives none for this robot: θd, the
# manipulability's maximum (RobotKinematics.optimal_arm_angles).
home_arm_angles: [0.0, 0.6155, -1.2310]
# The parameters of the robot's plants: a scenario's robot.plant starts from the one
# it names (mmvs_drake/robot/plant_params.py).
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    # The multibody plant's PI velocity servos; design in
    # mmvs_drake.robot.multibody_plant.ServoParams: a double pole at s = −a,
    # kp = 2am − b, ki = a²m, set-point weight 0.5.
    servo:
      # u: m = 13.05 kg, b = 2 N·s/m, a = 6 rad/s; ω: I ≈ 0.56 kg·m², b = 0.5, a = 10 rad/s.
      kp_platform: [155.0, 10.7]
      ki_platform: [470.0, 56.0]
      # joints at θd, reflected rotor inertia included (0.0223, 0.0243, 0.0073 kg·m²),
      # damping 0.01 N·m·s/rad, a = 40 rad/s.
      kp_joints: [1.77, 1.93, 0.57]
      ki_joints: [35.6, 38.8, 11.7]
      setpoint_weight: 0.5
      joint_limit_gain: 10.0
      overload_hold_s: 0.5
    # The tire / floor model (mmvs_drake.robot.multibody_plant.TireParams).
    tires:
      c_lat: 5000.0              # slip ≈ 1.3 mm/s at u = 0.5 m/s, ω = 1 rad/s
      rolling_viscous_u: 2.0
      rolling_coulomb_u_N: 2.0   # ≈ 0.016·m·g
      scrub_viscous_w: 0.5
      scrub_coulomb_w_Nm: 1.0
      coulomb_speed_u: 0.01
      coulomb_speed_w: 0.02
    # 200² × 8.7e-8 kg·m²: a Dynamixel-class servo's gear-reflected rotor inertia.
    joint_reflected_inertia_kgm2: [0.0035, 0.0035, 0.0035]
  reduced:
    # Martins χ identified on the multibody robot (mmvs identify --robot pioneer_cyton).
    chi: package://mmvs_drake_models/mobile_manipulator_chi.yaml
    # The reduced plant's first-order joint servos (τ θ̈ + θ̇ = θ̇_ref): 0.05 s, about
    # the multibody servos' 1/a = 25 ms plus their lag under load.
    joint_time_constants_s: [0.05, 0.05, 0.05]
# The robot's first layer of every scenario run on it (docs/robots.md): the settings
# of the paper's controllers (paper, no_feedforward, ibvs) sized for this robot.
scenario:
  controller:
    kinematic:
      theta_d: [0.0, 0.6155, -1.2310]  # the arm's manipulability maximum
      W: [1.0, 1.0, 1.0, 1.0, 1.0]          # plain minimum norm
      D: [0.14, 0.2, 0.02, 0.02, 0.02]      # paper
      L_D: [0.7, 1.0, 0.1, 0.1, 0.1]        # paper
      k_v: [5.0, 5.0, 5.0]                  # our choice
    adaptive:
      H: [33.4, 16.7]                       # paper
      K_v: [10.0, 10.0]                     # our choice: a stiff velocity loop
      L_v: [1.0, 2.0]                       # our choice
      # The velocity terms θ3..θ6 are excited only by small ω, so they get a larger gain;
      # the σ-modification stays small against the adaptation (γ⁻¹Γ ≤ 2e-4 /s).
      gamma_inv: [2.0, 2.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [0.0001, 0.0001, 0.00001, 0.00001, 0.00001, 0.00001]
      # From the platform's limits (0.7 m/s, 2.44 rad/s) a stop in about 1.5 s; an arm
      # joint stops from its 1 rad/s in 0.5 s.
      hold_deceleration: [0.5, 1.5, 2.0, 2.0, 2.0]
      # θ1, θ2 (inertia terms) in [0.05, 1]: about twice the heaviest published value;
      # θ4, θ6 in [0.5, 2]; θ3, θ5 in [−0.2, 0.2] (docs/paper.md#compensator-gains).
      chi_min: [0.05, 0.05, -0.2, 0.5, -0.2, 0.5]
      chi_max: [1.0, 1.0, 0.2, 2.0, 0.2, 2.0]
