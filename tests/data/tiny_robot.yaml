# TEST-ONLY robot (tests/test_vendor_model.py): tiny_vendor's URDF as published, with
# what a user adds for a vendor's model: locked joints, a camera mount, the model beside
# the description (a path, not a package URL). The numbers are of the right sizes.
name: tiny_robot
description: test robot, a vendor-style URDF with a prismatic lift and a continuous pan
model: tiny_vendor/tiny_description/urdf/tiny.urdf
platform_body: base
platform_kind: differential
arm_joints: [lift_joint, pan_joint, tilt_joint]
locked_joints: {wheel_joint: 0.3}
camera_frame: camera
camera_mount:
  parent: tilt
  X_PC: {translation: [0.05, 0.0, 0.0], rotation: !Rpy {deg: [-90.0, 0.0, -90.0]}}
camera_body: tilt
platform_velocity_limits: [0.5, 1.0]
platform_effort_limits: [60.0, 15.0]
payload_rating_kg: {tilt: 0.5, base: 10.0}
footprint_half_extents_m: [0.2, 0.15]
laser: {offset_x_m: 0.1, height_m: 0.15}
acceleration_limits: [2.0, 5.0, 1.0, 5.0, 5.0]
home_arm_angles: [0.2, 0.0, 0.0]
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    servo:
      kp_platform: [150.0, 10.0]
      ki_platform: [450.0, 50.0]
      kp_joints: [100.0, 0.5, 0.5]
      ki_joints: [1000.0, 5.0, 5.0]
      setpoint_weight: 0.5
      joint_limit_gain: 5.0
      overload_hold_s: 0.5
    tires: {c_lat: 5000.0, rolling_viscous_u: 2.0, rolling_coulomb_u_N: 2.0, scrub_viscous_w: 0.5,
            scrub_coulomb_w_Nm: 1.0, coulomb_speed_u: 0.01, coulomb_speed_w: 0.02}
    joint_reflected_inertia_kgm2: [0.5, 0.005, 0.005]
  reduced:
    chi: [0.2, 0.2, 0.0, 1.0, 0.0, 1.0]
    joint_time_constants_s: [0.05, 0.05, 0.05]
scenario:
  controller:
    kinematic:
      theta_d: [0.2, 0.0, 0.0]
      W: [1.0, 1.0, 1.0, 1.0, 1.0]
      D: [0.1, 0.2, 0.02, 0.02, 0.02]
      L_D: [0.5, 1.0, 0.1, 0.1, 0.1]
      k_v: [5.0, 5.0, 5.0]
    adaptive:
      H: [33.4, 16.7]
      K_v: [10.0, 10.0]
      L_v: [0.4, 1.0]
      gamma_inv: [2.0, 2.0, 20.0, 20.0, 20.0, 20.0]
      Gamma: [0.0001, 0.0001, 0.00001, 0.00001, 0.00001, 0.00001]
      hold_deceleration: [0.3, 0.7, 0.5, 2.0, 2.0]
      chi_min: [0.05, 0.05, -0.2, 0.5, -0.2, 0.5]
      chi_max: [1.0, 1.0, 0.2, 2.0, 0.2, 2.0]
