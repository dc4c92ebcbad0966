# Experiment II of the paper (§5): visual tracking of a moving target with obstacle
# avoidance and manipulability control in the null space. Its setup (camera, loop, gains)
# is paper_setup.yaml's; here is the task. The values the paper does not give are our
# choices, documented next to them; the avoidance's gains are ObstacleAvoidanceParams'
# defaults (our choice, docs/paper.md#avoidance-design).
base: paper_setup
name: experiment2
description: >-
  Experiment II: xi(0) = [156, 22, 134] px, xi_d = [0, -50, 50] px, an obstacle on
  the platform's path, manipulability control, 25 % error in the platform's
  dynamic parameters.
duration_s: 60.0
xi0_px: [156.0, 22.0, 134.0]                  # paper: initial features; the target is placed to match
xi_d_px: [0.0, -50.0, 50.0]                   # paper
robots:
  pioneer_cyton:                              # our choice (paper: not given): the camera
    q0: [0.0, 0.0, 0.0, 0.0, 0.35, -0.15]     #   pitched up 0.2 rad
controller:
  kinematic:
    use_obstacle_avoidance: true              # Experiment II: both secondary objectives
    use_manipulability: true
target:
  initial_pose: [1.5, -0.4, 0.0]              # x, y: solved from xi0_px; heading kept
  mast_height_m: 0.6                          # solved from xi0_px
  path: arc                                   # our choice (paper: not given): a Pioneer 3DX
  speed_mps: 0.15                             #   turning a left-hand corner (0.9 rad at 0.03
  accel_mps2: 0.1                             #   rad/s) at 0.15 m/s from t = 2 s, then straight
  start_time_s: 2.0                           #   on; the follower cuts the corner, where the
  turn_rate_radps: 0.03                       #   obstacle stands
  turn_angle_rad: 0.9
obstacle_scene:
  enabled: true                               # on the platform's path (it cuts the target's
  center_xy: [2.4, -0.04]                     #   corner), clear of the target's own path
  radius_m: 0.15
  height_m: 0.35                              # below the camera's line of sight
