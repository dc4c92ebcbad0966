# Experiment II of the paper (§5): visual tracking of a moving target with
# obstacle avoidance and manipulability control in the null space. Every published value (docs/paper.md#published-values) is here; the values the
# paper does not give are our choices, documented next to them.
name: experiment2
description: >-
  Experiment II: xi(0) = [156, 22, 134] px, xi_d = [0, -50, 50] px, an obstacle on
  the platform's path, manipulability control, 25 % error in the platform's
  dynamic parameters.
duration_s: 60.0
seed: 1
q0: [0.0, 0.0, 0.0, 0.0, 0.35, -0.15]         # our choice (paper: not given): camera pitched up 0.2 rad
xi0_px: [156.0, 22.0, 134.0]                  # paper: initial features; the target is placed to match
initial_chi_error: 0.25                       # paper: "an error of 25 % in model parameters"
camera_type: geometric
simulator_config:                             # Drake's SimulatorConfig. Only the reduced plant
  integration_scheme: runge_kutta3            #   is continuous: error-controlled RK3, whose steps
  accuracy: 0.0001                            #   the loop's 2 ms events bound anyway (Drake's
  use_error_control: true                     #   defaults; docs/architecture.md)
  max_step_size: 0.1
robot:
  name: pioneer_cyton                         # the paper's robot (models/robots/pioneer_cyton.yaml:
                                              #   its W, D, L_D, k_v, H, K_v, L_v, gamma_inv, Gamma,
                                              #   the paper's among them, and its identified chi)
  plant: multibody
  multibody:
    plant_config:                             # Drake's MultibodyPlantConfig
      time_step: 0.002                        # our choice: 500 Hz servos and plant step; also
                                              #   the stage of the loop's timing (LoopTiming)
      discrete_contact_approximation: tamsi   # the only contact is platform-obstacle
      contact_model: point                    # no hydroelastic geometry: what Drake falls back to
camera:
  config:                                     # Drake's CameraConfig (intrinsics, rate, renderer)
    width: 640                                # our choice (paper: JK-805, not specified): 640x480,
                                              #   f = 550 px; docs/paper.md#our-choices
    height: 480
    focal: !FocalLength {x: 550.0, y: 550.0}
    center_x: 320.0                           # the principal point is the image centre
    center_y: 240.0
    fps: 25.0                                 # our choice: the JK-805 is a PAL (25 fps) camera;
                                              #   every once-per-frame block runs at this rate
  noise_std_px: 0.5                           # our choice: sub-pixel centroid noise
  latency_frames: 0
  seed: 1
estimator:
  alpha: 0.2653                               # our choice (paper: not given): Kalata's gains for
  beta: 0.0408                                #   tracking index 1/21 (designed at 30 Hz); at 25 Hz
                                              #   they fit sigma_a/sigma_n = 30 /s^2 (the 25 Hz design
                                              #   for the original noise figures would be 0.309,
                                              #   0.057); see mmvs_drake/vision/estimator.py
  growing_memory_start: false                 # start from v = 0: the least-squares start
                                              #   differences two noisy frames (a spike in v_c)
kinematic:
  K: [0.12, 0.12, 0.12]                       # paper (on normalized image coordinates, docs/paper.md#normalized-gains)
  L_K: [0.15, 0.15, 0.15]                     # paper
  theta_d: [0.0, 0.6155, -1.2310]             # ours (RobotKinematics.optimal_arm_angles); paper's Cyton: [0, 0.6065, -1.2346]
  xi_d: [0.0, -50.0, 50.0]                    # paper
  use_obstacle_avoidance: true                # Experiment II: both secondary objectives
  use_manipulability: true
adaptive:
  mode: adaptive
  adaptation: platform                        # paper: adaptation for the platform alone
  rate_hz: 100.0                              # our choice: faster than the camera, on a smooth
  reference_filter_s: 0.1                     #   filtered v_c (see adaptive_compensator.py)
target:
  initial_pose: [1.5, -0.4, 0.0]              # x, y: solved from xi0_px (when given); heading kept
  mast_height_m: 0.6                          # solved from xi0_px (when given)
  path: arc                                   # our choice (paper: not given): a Pioneer 3DX
  speed_mps: 0.15                             #   turning a left-hand corner (0.9 rad at 0.03
  accel_mps2: 0.1                             #   rad/s) at 0.15 m/s from t = 2 s, then straight
  start_time_s: 2.0                           #   on; the follower cuts the corner, where the
  turn_rate_radps: 0.03                       #   obstacle stands
  turn_angle_rad: 0.9
avoidance:
  d_o_m: 1.5                                  # see mmvs_drake/control/obstacle_avoidance.py
  k_u_obs: 1.0
  k_w_obs: 4.0
  I: 0.05                                     # impedance Z = I s^2 + B s + K (our choice)
  B: 0.5
  K: 1.0
obstacle_scene:
  enabled: true                               # on the platform's path (it cuts the target's
  center_xy: [2.4, -0.04]                     #   corner), clear of the target's own path
  radius_m: 0.15
  height_m: 0.35                              # below the camera's line of sight
