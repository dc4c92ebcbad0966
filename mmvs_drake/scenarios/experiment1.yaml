# Experiment I of the paper (§5): visual tracking of a moving target, no
# secondary objectives. Every published value (docs/paper.md#published-values) is here; the values the
# paper does not give are our choices, documented next to them.
name: experiment1
description: >-
  Experiment I: q_p = [0, 0, 0], q_a = [-0.18, 0, 0], xi(0) = [-162, -70, 68] px,
  xi_d = [0, -60, 65] px, 25 % error in the platform's dynamic parameters.
duration_s: 50.0
seed: 1
q0: [0.0, 0.0, 0.0, -0.18, 0.0, 0.0]          # paper: q_p = [0 m, 0 m, 0 rad], q_a = [-0.18, 0, 0] rad
xi0_px: [-162.0, -70.0, 68.0]                 # paper: initial features; the target is placed to match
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
  xi_d: [0.0, -60.0, 65.0]                    # paper
  use_obstacle_avoidance: false               # Experiment I: primary task only
  use_manipulability: false
adaptive:
  mode: adaptive
  adaptation: platform                        # paper: adaptation for the platform alone
  rate_hz: 100.0                              # our choice: faster than the camera, on a smooth
  reference_filter_s: 0.1                     #   filtered v_c (see adaptive_compensator.py)
target:
  initial_pose: [1.3, -0.3, 0.0]              # x, y: solved from xi0_px (when given); heading kept
  mast_height_m: 0.45                         # solved from xi0_px (when given)
  path: line                                  # our choice (paper: not given): a Pioneer 3DX driving
  speed_mps: 0.1                              #   straight at 0.1 m/s after 2 s
  accel_mps2: 0.1
  start_time_s: 2.0
obstacle_scene:
  enabled: false
