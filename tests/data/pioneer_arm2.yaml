# TEST-ONLY robot (tests/test_robot_sizes.py): the paper's Pioneer base and arm with
# theta3 made fixed, a 2-joint arm, to check that every plant is sized by n. The test
# writes its model (mobile_manipulator.sdf with theta3 fixed) into a temporary models
# folder; the values are the paper's robot's (models/robots/pioneer_cyton.yaml), cut to n = 2.
name: pioneer_arm2
description: test robot, Pioneer base + the Cyton-class arm's first two joints
model: package://mmvs_drake_models/pioneer_arm2.sdf
platform_body: platform
platform_kind: differential
arm_joints: [theta1, theta2]
camera_frame: camera
camera_body: camera_link
platform_velocity_limits: [0.7, 2.44]
platform_effort_limits: [60.0, 15.0]
no_load_speed_ratio: 1.05
payload_rating_kg: {camera_link: 0.5, platform: 12.0}
footprint_half_extents_m: [0.254, 0.2485]
laser: {offset_x_m: 0.20, height_m: 0.30}
acceleration_limits: [5.0, 10.0, 10.0, 10.0]
home_arm_angles: [0.0, 0.6155]
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    servo:
      kp_platform: [155.0, 10.7]
      ki_platform: [470.0, 56.0]
      kp_joints: [1.77, 1.93]
      ki_joints: [35.6, 38.8]
      setpoint_weight: 0.5
      joint_limit_gain: 10.0
      overload_hold_s: 0.5
    tires: {c_lat: 5000.0, rolling_viscous_u: 2.0, rolling_coulomb_u_N: 2.0, scrub_viscous_w: 0.5,
            scrub_coulomb_w_Nm: 1.0, coulomb_speed_u: 0.01, coulomb_speed_w: 0.02}
    joint_reflected_inertia_kgm2: [0.0035, 0.0035]
  reduced:
    chi: package://mmvs_drake_models/mobile_manipulator_chi.yaml
    joint_time_constants_s: [0.05, 0.05]
scenario:
  controller:
    kinematic:
      theta_d: [0.0, 0.0]  # the manipulability maximum: the arm stretched level (w ∝ its reach)
      W: [1.0, 1.0, 1.0, 1.0]
      D: [0.14, 0.2, 0.02, 0.02]
      L_D: [0.7, 1.0, 0.1, 0.1]
      k_v: [5.0, 5.0]
    adaptive:
      H: [33.4, 16.7]
      K_v: [10.0, 10.0]
      L_v: [1.0, 2.0]
      gamma_inv: [2.0, 2.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [0.0001, 0.0001, 0.00001, 0.00001, 0.00001, 0.00001]
      hold_deceleration: [0.5, 1.5, 2.0, 2.0]
      chi_min: [0.05, 0.05, -0.2, 0.5, -0.2, 0.5]
      chi_max: [1.0, 1.0, 0.2, 2.0, 0.2, 2.0]
