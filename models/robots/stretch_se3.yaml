# stretch_se3: Hello Robot's Stretch 3 from its vendor's published URDF, unedited
# (models/hello_robot_stretch_urdf/README.md: source, commit, licence). This file is the
# only one written for it: what the URDF does not say. The arm joints' limits (position,
# velocity, effort) are the URDF's. Walk-through: docs/robots.md#bring-your-own-robot.
name: stretch_se3
description: "Hello Robot Stretch 3 (vendor's URDF, unedited): differential base, lift, telescoping arm, wrist camera"
model: package://mmvs_drake_models/hello_robot_stretch_urdf/stretch_urdf/SE3/stretch_description_SE3_eoa_wrist_dw3_tool_sg3.urdf
platform_body: base_link          # its origin is on the floor between the drive wheels
platform_kind: differential
# The lift (prismatic, m, N), the arm's last telescoping segment (prismatic: the arm's
# lateral reach, which keeps the camera put while the platform turns), the wrist's yaw
# and pitch (rad, N·m).
arm_joints: [joint_lift, joint_arm_l0, joint_wrist_yaw, joint_wrist_pitch]
# Everything else is welded at load (rad or m). The real arm drives its four telescoping
# segments together; here the other three stay retracted (0.13 m of reach is enough for
# the task). The wheels are the platform's drive (the planar joint and the tire model),
# the head's pan and tilt and the gripper are not used, the wrist's roll stays level.
locked_joints:
  joint_left_wheel: 0.0
  joint_right_wheel: 0.0
  joint_arm_l3: 0.0
  joint_arm_l2: 0.0
  joint_arm_l1: 0.0
  joint_head_pan: 0.0
  joint_head_tilt: 0.0
  joint_wrist_roll: 0.0
  joint_gripper_finger_left: 0.0
  joint_gripper_finger_right: 0.0
# The vendor's gripper camera (the SG3's D405), its colour optical frame: ROS's optical
# convention is Drake's camera convention (+z optical axis, +x right, +y down).
camera_frame: gripper_camera_color_optical_frame
camera_body: link_gripper_s3_body
# Stretch 3's published drive speed (0.3 m/s); |ω| our choice, 1 rad/s (the wheels at
# 0.3 m/s on the 0.34 m track turn it at 1.76 rad/s).
platform_velocity_limits: [0.3, 1.0]
# Stall efforts (our choice): 60 N is 0.25 g on the 24.8 kg robot, above what the
# acceleration limit asks (24.8 × 1.0 + 3.8 + 3.8 × 0.3 = 30 N); 10 N·m covers
# 0.56 kg·m² × 3 rad/s² plus the scrub (2.9 N·m).
platform_effort_limits: [60.0, 10.0]
no_load_speed_ratio: 1.05
# Payload ratings (kg). link_gripper_s3_body: arm_payload_capacity_kg gives 1.25 kg (the
# lift's 100 N over a margin of 2 less the arm's 3.9 kg; mmvs check prints it), rated
# 1.0 kg. base_link: our choice, 5 kg (the vendor publishes no base payload).
payload_rating_kg:
  link_gripper_s3_body: 1.0
  base_link: 5.0
# Half-length and half-width (m) of the footprint about P: the base reaches 0.27 m
# behind the wheels (the caster at −0.245 m) and is 0.34 m wide.
footprint_half_extents_m: [0.28, 0.17]
# The URDF's laser link: 0.004 m ahead of P's origin, 0.1664 m above the floor.
laser: {offset_x_m: 0.004, height_m: 0.1664}
# Rates of change of the references (m/s², rad/s²: u, ω, lift, arm, yaw, pitch), our
# choice: a slow, light robot; the lift's and the arm's 0.5 m/s², so that neither
# back-drives a wrist joint held at its velocity limit past its no-load speed (mmvs
# check's back-drive probes, docs/robots.md#acceleration-limits: the yaw under the arm
# 1.043 ×; at 1 m/s², 1.054 ×, and the pitch under the lift 1.056 ×).
acceleration_limits: [1.0, 3.0, 0.5, 0.5, 5.0, 5.0]
# Home pose: the lift at 0.6 m (the camera 0.79 m above the floor, between the target's
# markers), the arm segment at mid-travel, the wrist yawed a quarter turn (the gripper,
# which points along the arm's −y, turned forward) and pitched 0.2 rad up, so that the
# D405 (pitched 80° down on the gripper) looks forward within 1.5° of the horizontal.
home_arm_angles: [0.6, 0.065, 1.5707963267948966, 0.2]
# SHA-256 of the vendor's files as shipped (upstream, unedited; checked by mmvs check and
# tests/test_vendor_model.py), by path in the models folder.
vendor_files_sha256:
  hello_robot_stretch_urdf/LICENSE.md: 2e911e85c745952b29cfe73ad4bbbff96920437113576ff694eb5c4ae8934c06
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/base_imu.STL: d384abc4c7462c795c6b7956f7ada7c6969922f2d90bb75985619690f30f58cd
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/base_link_collision.STL: 6cf7217a699c8cf0a7b4cb2ac413ed97bcad1cdfc5f1bab09ac6c90bb66a2608
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/d405.stl: a248f41149d12b28311829feecbe7a80cf1481fd05e0f5df2c4c7ecd556edd48
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/laser.STL: 3df00385906829cc0116112c28297caf935e91b88fa346611d898c58273d7a11
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/laser_collision.STL: 1de9a41c69fa9d52e8ba86742c42824801edea8264b693faa2219947a77bacb3
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_pitch.STL: 9fb47ba958d9ce65d8020d3aa328aa62bc47d4bbb01fd30e3b632a6b25238b5c
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_pitch_collision.STL: b9aef1c18d7906702e1ef0acad3d379ea6d067fbf1475d8a9763706974817d1c
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_roll.STL: 011844e1ac98d106d9bcf0c94eff7567716fa4841b8ab26eee55c5689bc3c90b
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_roll_collision.STL: da5007bd06034f0748698530c49960093f75cef4d47faed42a7addf3550c9a38
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_yaw_bottom.STL: e6e7052e8334f01edc3b8d03e698c06bc03d27289f9568e20baed562d6a36cab
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_DW3_wrist_yaw_bottom_collision.STL: 484e90c562d5adc1236914802b464815f53f3036adb6ff623a12db7abc7c8617
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SE3_head_nav_cam_collision.STL: c8e28ca98c21691fd54797895c275e1f0a39fc0b27fc06861bd123ffb0f9da22
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_aruco_d405.STL: f66c19da9687ba064be67b7d4b233b1779488427db7667db3604c60b8348c170
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_aruco_fingertip_left.STL: d0f9b10e7fce70db0bd3c4b2b316bc7224455081510b5fb1b0b8793833c23017
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_aruco_fingertip_right.STL: 62930afd6d1fc875709ee4e6c17c06a2ad96d2f51de173408ab41dc2b52754d2
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_body_collision.STL: a22e1490ac099b93e54273a58cc948a9569048fa0a70627a617c8c35ce289ab2
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_finger_left.STL: 7789e43160728aa4cf69ac5131e77c4eb2ae479024e67aa3bde7ef15355050b2
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_finger_left_collision.STL: f8984676d705ea3e292a03f56991d84f71b778fc28975f032ad9fa778486233b
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_finger_right.STL: 850c6a8aef06e0099db72f06bca3f04ad5cfe868edeacde998ea105f35eacb18
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_finger_right_collision.STL: 4d7ff5038a67c802845dc88e5a72d973fa80a9485374e1139c1d6722c687e48c
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_fingertip_left.STL: c20d0895d03b1be7262997797de824b257fb19e2c6a92080e30f86dde736a36d
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_fingertip_left_collision.STL: beef6adf6c6a9c92200dd66cd29b375f6cff61b57ea4ca78281cd60f76003595
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_fingertip_right.STL: 21e7b3c8fb1a4c1d061e01dd17d32dda70868c3a4ac1ebc6075887453ad04178
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_SG3_gripper_fingertip_right_collision.STL: beef6adf6c6a9c92200dd66cd29b375f6cff61b57ea4ca78281cd60f76003595
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l0_collision.STL: 2a3a3cc76847c85e814c620ed1007ea96d9b27230286054b9357c1b660c722a0
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l1.STL: 25eb89b94cbad1e9c264a3e85a8261161945d34b86f1b239c687a1786ceea47c
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l1_collision.STL: a17bc7f3ebb60082779cc6836f88b62cd1e02fdeefae6d2edf8122ccb0ab4501
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l2.STL: 471dfcb056de103b6eb1e264a19d71b89f3b78da5dbec38c9dbcc66e26f22d6b
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l2_collision.STL: 42572100e9af8c40fb0eeeb542136f958f8cfd9208d299a4232be03f90e4f799
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l3.STL: 4c1689afa4153b95fc0bf374c707e495a71d67d938cef712d98f21c7bd6b041a
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l3_collision.STL: 6f3aabfb646f726fa3d2f0d708b2804049bf9204aae62272334e7f5b4dc0af82
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l4.STL: 54ff5e6fd42a9e23989e66c5c1b93cb0ecebdc72afb577be440fb959c17e4e59
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_arm_l4_collision.STL: 216a1ababa0d88d16a73f99e6f4e8c2d9d43b5cfb705edde99d5fd4fe0155dab
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_aruco_inner_wrist.STL: c4c02f372675ecc53abe9371a78c00aff62a18d43dcf3ed0821591243884669d
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_aruco_left_base.STL: fa43a9a14ac57614e18ac91cca6afb79d46fd489dcac51aa575927b0ef871026
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_aruco_right_base.STL: 3eed2da7c4a37d26fdb49db931a8c46d5bd01aea7fc65d0e850612aad9974d70
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_aruco_shoulder.STL: 6d3954dbbceae5e180eb61e95c36d89945c00dd6cf6baeafb7f8da32765c5457
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_aruco_top_wrist.STL: f9305049c8abf25700029a67e13afa1342a0be9955f9311a0464487841c66750
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_head_collision.STL: 461e40f90793a025f6fdcf237935cef50082f63c50e8909fce780e400a36a7c7
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_head_pan_collision.STL: cbb7d1a333d8c2a70b6a1a89253bc2b7e410e0c424d7f716fcb523a6916ed25f
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_head_tilt_collision.STL: 5953f9e4c5d65843893f4542887bd1a0c392ededcef528b30e83c7eb45e34aee
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_left_wheel_collision.STL: da9ade47b00d94b267eaa18d7af350e5e64d109b28d7985c3eb4de709aa75265
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_lift_collision.STL: ce47e8b2c8941932af475f92d160c39ca23f10f59e38937a3d3ecc037337083e
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_mast.STL: b534aa7a35440d1ce02d4a810c2db527335d90c4e962fb4d47353a3d4ebb27ee
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_mast_collision.STL: 4011d60b196b8847336df0e6dabde0571dbaa276174e12e5dabcb14da984eed7
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_right_wheel_collision.STL: 5bdab0ea0a9c66c0e2f29414d2c645c3efaaf9ee1577ee7e380d2919207d8fce
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_wrist_yaw.STL: 0b0dfd2303a39f47e4cba973cdef249d2ab32578c4f51a7228a398b18a6fbbec
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/link_wrist_yaw_collision.STL: 2367e793dee3022c36f1d6eda41489f55f3638ee212ca9ffb1bb861bb79370fe
  hello_robot_stretch_urdf/stretch_urdf/SE3/meshes/respeaker_base.STL: cf9543341d23e998369c6c94bcb01b5d15c63b671072ff0accb984def31b69e6
  hello_robot_stretch_urdf/stretch_urdf/SE3/stretch_description_SE3_eoa_wrist_dw3_tool_sg3.urdf: 14ef56041efaa5cae405ce2ae4aa7a6ac45c98cc0bdc0c3ff2a873c6241627f1
plants:
  multibody:
    plant_config: {time_step: 0.002, discrete_contact_approximation: tamsi, contact_model: point}
    # PI velocity servos by the rule of docs/paper.md#servo-design (pi_servo_gains): a
    # double pole at −a' = −max(a, b/m), kp = 2a'm − b, ki = a'²m, β = 0.5, with m the
    # mass-matrix diagonal at the home pose (Drake; reflected inertia included) and b the
    # channel's viscous resistance (the URDF gives the arm joints no damping).
    #   u: m = 24.79 kg, b = 3.8 N·s/m, a = 6 rad/s (the Pioneer's);
    #   ω: m = 0.5644 kg·m², b = 0.95 N·m·s/rad, a = 10 rad/s (the Pioneer's);
    #   joints: m = [4.345 kg, 1.731 kg, 0.01475 kg·m², 0.01149 kg·m²], b = 0, a = 20 rad/s.
    # kp·h/m = 0.08 on the joints, 0.024 (u) and 0.037 (ω) at h = 2 ms (mmvs check).
    servo:
      kp_platform: [293.7, 10.34]
      ki_platform: [892.4, 56.44]
      kp_joints: [173.8, 69.26, 0.590, 0.460]
      ki_joints: [1738.0, 692.6, 5.90, 4.60]
      setpoint_weight: 0.5
      joint_limit_gain: 5.0         # a/4 at a = 20 (critically damped approach to a limit)
      overload_hold_s: 0.5
    # The Pioneer's TireParams scaled by the mass ratio 24.79/13.05 = 1.9:
    # c_lat·h/m = 9500 × 0.002/24.79 = 0.77 (the Pioneer's).
    tires: {c_lat: 9500.0, rolling_viscous_u: 3.8, rolling_coulomb_u_N: 3.8,
            scrub_viscous_w: 0.95, scrub_coulomb_w_Nm: 1.9, coulomb_speed_u: 0.01,
            coulomb_speed_w: 0.02}
    # Reflected inertia of the drives (our choice; the vendor publishes none): 0.5 kg on
    # the belt-driven lift and arm, 0.0035 kg·m² on the wrist's Dynamixel-class servos
    # (the Pioneer's arm's figure).
    joint_reflected_inertia_kgm2: [0.5, 0.5, 0.0035, 0.0035]
  reduced:
    # Identified on the multibody robot: mmvs identify --robot stretch_se3 --write-model
    # (the excitation capped at 80 % of the 0.3 m/s and 1 rad/s limits).
    chi: package://mmvs_drake_models/stretch_se3_chi.yaml
    joint_time_constants_s: [0.05, 0.05, 0.05, 0.05]   # 1/a of the joint servos
scenario:
  controller:
    kinematic:
      theta_d: [0.6, 0.065, 1.5707963267948966, 0.2]  # the home pose (given, see below)
      # θd is given: the manipulability does not depend on the lift (a vertical
      # translation), which the search would hold at 0, the camera at the floor.
      # W: the arm segment and the wrist yaw weighted 3 (with W = 1 the cheap prismatic
      # column takes the lateral task, and the segment's 0.13 m runs out; with 10 the
      # null space leaves the obstacle avoidance too little yaw rate). D, L_D: the
      # Pioneer's reasoning (D = L_D/5 on the platform, a 10 s pull to θd on the lift and
      # the pitch), a 1 s pull on the arm segment and 2 s on the yaw (their range is small).
      W: [1.0, 1.0, 1.0, 3.0, 3.0, 1.0]
      D: [0.06, 0.2, 0.02, 0.2, 0.1, 0.02]
      L_D: [0.3, 1.0, 0.1, 0.1, 0.1, 0.1]
      k_v: [5.0, 5.0, 5.0, 5.0]
    adaptive:
      H: [33.4, 16.7]                       # the paper's
      K_v: [10.0, 10.0]
      L_v: [0.2, 0.6]                       # 0.2 × the acceleration limits
      # θ1, θ2 adapt 4 × slower than on the Pioneer: the target's 0.15 m/s keeps u
      # nearly constant, and at γ⁻¹ = 2 θ̂1 drifts to its box edge within 40 s.
      gamma_inv: [0.5, 0.5, 20.0, 20.0, 20.0, 20.0]
      Gamma: [0.0001, 0.0001, 0.00001, 0.00001, 0.00001, 0.00001]
      hold_deceleration: [0.2, 0.67, 2.0, 2.0, 2.0, 2.0]
      chi_min: [0.05, 0.05, -0.2, 0.5, -0.2, 0.5]
      chi_max: [1.0, 1.0, 0.2, 2.0, 0.2, 2.0]
