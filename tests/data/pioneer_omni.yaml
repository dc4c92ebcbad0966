# TEST-ONLY robot (tests/test_robot_sizes.py): the paper's robot (mobile_manipulator.sdf)
# driven as an omnidirectional base, to test the omnidirectional multibody plant before
# a real one (mecanum_cyton) is in models/. The platform values are the paper's robot's,
# the lateral channel a copy of the forward one: its servo has the same design
# (m = 13.05 kg, b = 2 N·s/m, a = 6 rad/s → kp = 155, ki = 470).
name: pioneer_omni
description: test robot, the paper's robot with an omnidirectional base
model: package://mmvs_drake_models/mobile_manipulator.sdf
platform_body: platform
platform_kind: omnidirectional
arm_joints: [theta1, theta2, theta3]
camera_frame: camera
camera_body: camera_link
platform_velocity_limits: [0.7, 0.7, 2.44]
platform_effort_limits: [60.0, 60.0, 15.0]
no_load_speed_ratio: 1.05
payload_rating_kg: {camera_link: 0.5, platform: 12.0}
footprint_half_extents_m: [0.254, 0.2485]
laser: {offset_x_m: 0.20, height_m: 0.30}
acceleration_limits: [5.0, 5.0, 10.0, 10.0, 10.0, 10.0]
home_arm_angles: [0.0, 0.6155, -1.2310]
omni_resistance: {viscous: [2.0, 2.0, 0.5], coulomb: [2.0, 2.0, 1.0]}
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    servo:
      kp_platform: [155.0, 155.0, 10.7]
      ki_platform: [470.0, 470.0, 56.0]
      kp_joints: [1.77, 1.93, 0.57]
      ki_joints: [35.6, 38.8, 11.7]
      setpoint_weight: 0.5
      joint_limit_gain: 10.0
      overload_hold_s: 0.5
    tires: {c_lat: 0.0, rolling_viscous_u: 0.0, rolling_coulomb_u_N: 0.0, scrub_viscous_w: 0.0,
            scrub_coulomb_w_Nm: 0.0, coulomb_speed_u: 0.01, coulomb_speed_w: 0.02}
    joint_reflected_inertia_kgm2: [0.0035, 0.0035, 0.0035]
  reduced:
    chi: [0.168, 0.169, 0.103, 0.01, 0.012, 0.002, 0.003, 0.004, 1.05, 1.04, 1.03]
    joint_time_constants_s: [0.05, 0.05, 0.05]
scenario:
  controller:
    kinematic:
      theta_d: [0.0, 0.6155, -1.2310]  # the arm's manipulability maximum (pioneer_cyton's)
      W: [1.0, 1.0, 1.0, 1.0, 1.0, 1.0]
      D: [0.14, 0.14, 0.2, 0.02, 0.02, 0.02]
      L_D: [0.7, 0.7, 1.0, 0.1, 0.1, 0.1]
      k_v: [5.0, 5.0, 5.0]
    adaptive:
      H: [33.4, 33.4, 16.7]
      K_v: [10.0, 10.0, 10.0]
      L_v: [1.0, 1.0, 2.0]
      # χ_omni's 11 parameters (plants.reduced.chi inside the box): as mecanum_cyton's.
      gamma_inv: [2.0, 2.0, 2.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [1.0e-4, 1.0e-4, 1.0e-4, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5, 1.0e-5]
      hold_deceleration: [0.5, 0.5, 1.5, 2.0, 2.0, 2.0]
      chi_min: [0.02, 0.02, 0.02, -0.2, -0.2, -0.2, -0.2, -0.2, 0.5, 0.5, 0.5]
      chi_max: [1.0, 1.0, 1.0, 0.2, 0.2, 0.2, 0.2, 0.2, 2.0, 2.0, 2.0]
