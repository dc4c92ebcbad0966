# Experiment I of the paper (§5): visual tracking of a moving target, no secondary
# objectives. Its setup (camera, loop, gains) is paper_setup.yaml's; here is the task.
# The values the paper does not give are our choices, documented next to them.
base: paper_setup
name: experiment1
description: >-
  Experiment I: q_p = [0, 0, 0], q_a = [-0.18, 0, 0], xi(0) = [-162, -70, 68] px,
  xi_d = [0, -60, 65] px, 25 % error in the platform's dynamic parameters.
duration_s: 50.0
xi0_px: [-162.0, -70.0, 68.0]                 # paper: initial features; the target is placed to match
xi_d_px: [0.0, -60.0, 65.0]                   # paper
robots:
  pioneer_cyton:                              # the paper's robot: its arm pose of the paper
    q0: [0.0, 0.0, 0.0, -0.18, 0.0, 0.0]      # paper: q_p = [0 m, 0 m, 0 rad], q_a = [-0.18, 0, 0] rad
controller:
  kinematic:
    use_obstacle_avoidance: false             # Experiment I: primary task only
    use_manipulability: false
target:
  initial_pose: [1.3, -0.3, 0.0]              # x, y: solved from xi0_px; heading kept
  mast_height_m: 0.45                         # solved from xi0_px
  path: line                                  # our choice (paper: not given): a Pioneer 3DX driving
  speed_mps: 0.1                              #   straight at 0.1 m/s after 2 s
  accel_mps2: 0.1
  start_time_s: 2.0
