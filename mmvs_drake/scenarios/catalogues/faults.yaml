# The fault catalogue of `mmvs faults` (mmvs_drake.experiments.faults): every fault
# of the scenario data (docs/faults.md) at a mild and a severe level, and the five
# cases measured before the loop was made safe (level "reported"). Each case is
# 20 s of Experiment II started on target (xi(0) = xi_d) with the obstacle moved
# 0.9 m nearer (the platform passes it from 0 to 8 s instead of 8 to 20 s), so that
# the error bound is about the fault, not about the 60 s convergence from the
# paper's xi(0) and the slow recovery (time constant 8 s) after the avoidance.
#
# Bounds of severe cases (final error = max |xi~| over the last 2 s, 50 frames x 3
# features): a fault that adds pixel noise of std s adds about 3.5 s to that
# maximum (the largest of 150 normal samples); one that only delays or thins the
# measurements is bounded at twice the scenario's own 4 px.
scenario: experiment2
base_overrides:
  - duration_s=20.0
  - "xi0_px=[0.0, -50.0, 50.0]"
  - "obstacle_scene.center_xy=[1.5, -0.04]"
bound_px: 4.0                   # Experiment II's own bound (the paper's)
cases:
  - name: nominal
    level: mild
  - name: noise-mild
    level: mild
    overrides: [camera.noise_std_px=0.75]
  - name: noise-severe
    level: severe
    overrides: [camera.noise_std_px=3.0]
    bound_px: 14.5
    why: 4 px + 3.5 x 3 px of noise on the features the error is measured on
  - name: latency-mild
    level: mild
    overrides: [camera.latency_frames=1]
  - name: latency-severe
    level: severe
    overrides: [camera.latency_frames=4]
    bound_px: 8.0
    why: a 160 ms delay on a 0.15 m/s target; twice the scenario's bound
  - name: drops-mild
    level: mild
    overrides: [camera.drop_probability=0.02, camera.drop_burst_frames=1]
  - name: drops-severe
    level: severe
    overrides: [camera.drop_probability=0.05, camera.drop_burst_frames=5]
    bound_px: 8.0
    why: about 23 % of the frames lost in 0.2 s bursts; twice the scenario's bound
  - name: occlusion-mild
    level: mild
    overrides: [camera.model.occlusion=true]
  - name: occlusion-severe
    level: severe
    overrides: [camera.model.occlusion=true, obstacle_scene.height_m=0.8, "obstacle_scene.center_xy=[2.4, -0.04]"]
    bound_px: 8.0
    why: a 0.8 m obstacle hides the markers as the platform passes it; twice the bound
  - name: marker-loss-mild
    level: mild
    overrides: ["camera.marker_loss=[{marker: 1, start_s: 8.0, end_s: 8.4}]"]
  - name: marker-loss-severe
    level: severe
    overrides: ["camera.marker_loss=[{marker: 1, start_s: 6.0, end_s: 9.0}, {marker: 2, start_s: 6.0, end_s: 9.0}]"]
    bound_px: 8.0
    why: both markers lost for 3 s (the search must bring them back); twice the bound
  - name: target-waypoints
    level: mild
    overrides:
      - target.path=waypoints
      - "target.waypoints=[{x: 1.0, y: 0.0, speed_mps: 0.1}, {x: 2.5, y: 0.0, speed_mps: 0.15}]"
  - name: target-stop-and-go
    level: severe
    overrides:
      - target.path=waypoints
      - "target.waypoints=[{x: 1.0, y: 0.0, speed_mps: 0.15, wait_s: 4.0}, {x: 2.0, y: 0.3, speed_mps: 0.15}]"
    bound_px: 8.0
    why: the target stops and restarts at once (no ramp); the α-β estimate lags it
  - name: target-reverse-jump
    level: severe
    overrides:
      - target.path=waypoints
      - "target.waypoints=[{x: 1.0, y: 0.0, speed_mps: 0.2}, {x: 0.3, y: 0.0, speed_mps: 0.2}, {x: 0.6, y: 0.4, jump: true, wait_s: 2.0}, {x: 1.2, y: 0.4, speed_mps: 0.15}]"
    bound_px: 8.0
    why: a reversal and a 0.5 m jump of the target; twice the scenario's bound
  - name: payload-mild
    level: mild
    overrides: ["robot_faults.payload={body: camera_link, mass_kg: 0.1, time_s: 5.0}"]
  - name: payload-severe
    level: severe
    overrides: ["robot_faults.payload={body: camera_link, mass_kg: 0.5, time_s: 2.0}"]
    bound_px: 12.0
    why: the arm's rated payload at the camera, added at once during the run, sags the
      camera until the servos' integrators take the load (measured 9.5 px left at 20 s,
      decaying with the visual loop's 8.3 s time constant); three times the bound
  - name: odometry-mild
    level: mild
    overrides: ["robot_faults.odometry={v_noise_std: [0.002, 0.002, 0.002, 0.002, 0.002]}"]
  - name: odometry-severe
    level: severe
    overrides: ["robot_faults.odometry={v_bias: [0.0, 0.002, 0.0, 0.0, 0.0], v_noise_std: [0.005, 0.005, 0.005, 0.005, 0.005]}"]
    bound_px: 14.0
    why: a yaw-rate bias b drives the image at f b, which the proportional visual loop
      leaves as f b / K = 550 x 0.002 / 0.12 = 9.2 px, on top of 4 px
  - name: laser-mild
    level: mild
    overrides: [range_sensor.range_noise_std_m=0.01]
  - name: laser-severe
    level: severe
    overrides: [range_sensor.range_noise_std_m=0.05]
    bound_px: 8.0
    why: 5 cm of range noise shakes the avoidance's repulsion; twice the bound
  - name: chi-error-mild
    level: mild
    overrides: [controller.initial_chi_error=0.5]
  - name: chi-error-severe
    level: severe
    overrides: [controller.initial_chi_error=-0.5]
    bound_px: 8.0
    why: chi-hat starts at half the true inertias; twice the scenario's bound
  # The five cases measured before the safety work (issue 9), as they were set.
  - name: reported-noise-5px
    level: reported
    overrides: [camera.noise_std_px=5.0]
    bound_px: 21.5
    why: 4 px + 3.5 x 5 px of noise on the features the error is measured on
  - name: reported-tight-fast-arc
    level: reported
    overrides:
      - target.path=arc
      - "target.initial_pose=[1.5, -0.4, -1.5708]"
      - target.speed_mps=1.0
      - target.accel_mps2=3.0
      - target.turn_rate_radps=1.25
      - target.turn_angle_rad=null
      - "xi0_px=[]"
      - "obstacle_scene.center_xy=[2.4, -0.04]"
    bound_px: 8.0
    why: a 1 m/s target on a 0.8 m radius; tracked or the robot stops safely
  - name: reported-fast-target
    level: reported
    overrides: [target.speed_mps=1.0]
    bound_px: 8.0
    why: a 1 m/s target outruns the 0.7 m/s platform; tracked or the robot stops safely
  - name: reported-avoidance-off
    level: reported
    overrides: [controller.kinematic.use_obstacle_avoidance=false]
    safety_only: true
    why: an ablation meant to collide, judged on safety alone
  - name: reported-payload-5kg
    level: reported
    overrides: ["robot_faults.payload={body: camera_link, mass_kg: 5.0, time_s: 5.0}"]
    expect_error: exceeds its rating
    why: "ten times the arm's rating; refused before the run (an edited model that is
      too heavy is caught at run time instead, by the drive's overload warning)"
