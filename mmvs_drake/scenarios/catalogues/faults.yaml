# The fault catalogue of `mmvs faults` (mmvs_drake.experiments.faults): every fault
# of the scenario data (docs/faults.md) at a mild and a severe level, the stale inputs,
# and the five cases measured before the loop was made safe (level "reported"). Each
# case is 20 s of Experiment II started on target (xi(0) = xi_d), so that the error
# bound is about the fault, not about the 60 s convergence from the paper's xi(0). The
# obstacle is in the cases about it (`obstacle: true`: the avoidance, the laser, the
# occlusion), 0.9 m nearer than in Experiment II (the platform passes it from 0 to 8 s);
# every other case has its fault alone. One definition serves every robot: the
# robot-sized values (`odometry`: per velocity of the robot; `payload`: a fraction of the
# body's rating) are sized for the robot the case runs on.
#
# Every bound is on the true error (max |xi~| over the last 2 s of the features a
# perfect camera would see, 50 frames x 3 features): 4 px, the scenario's own (the
# paper's), unless the case's why gives a physical reason for more. A case that a robot
# cannot physically track (a target faster than its base) passes by a safe stop instead.
#
# The target drives straight (Experiment II's, without its turn): the α-β tracker is a
# constant-velocity model, which lags a sustained acceleration by a·T·(α/β − 1/2) in
# velocity. With the gains derived from 0.5 px of noise (α = 0.091, β = 0.0044, T = 40 ms)
# that is 0.82 s; on the turn (a = 0.15 m/s × 0.03 rad/s = 4.5 mm/s²) 3.7 mm/s, which
# the loop's gain K = 0.12 /s turns into a steady offset of about 30 mm (10 px) abeam
# the target. That is the nominal loop's on a turn (Experiment II measures it over its
# 60 s), not a fault's: on the turning target the nominal case ended at 5.0 px at 20 s
# (−6 px in u at 12–16 s; 3.0 px at 30 s, 1.6 at 40 s), on the straight one 2.7 px.
scenario: experiment2
base_overrides:
  - duration_s=20.0
  - "xi0_px=[0.0, -50.0, 50.0]"
  - obstacle_scene.enabled=false
  - target.turn_rate_radps=0.0
obstacle_overrides:
  - obstacle_scene.enabled=true
  - "obstacle_scene.center_xy=[1.5, -0.04]"
bound_px: 4.0                   # Experiment II's own bound (the paper's)
cases:
  - name: nominal
    level: mild
  - name: obstacle
    level: mild
    obstacle: true
    bound_px: 8.0
    why: the avoidance (0 to 8 s) deflects the platform by about half a metre, against
      which the primary task lags; the visual loop recovers with its time constant
      1/K = 8.3 s, leaving about twice the scenario's bound at 20 s
  - name: noise-mild
    level: mild
    overrides: [camera.noise_std_px=0.75]
  - name: noise-severe
    level: severe
    overrides: [camera.noise_std_px=3.0]
    bound_px: 5.6
    why: no estimator places the camera on the target better than the steady-state
      optimal (Kalman) α-β filter does. The target turns at 0.15 m/s x 0.03 rad/s =
      0.0045 m/s², 1.9 px/s² in the image at 1.3 m; at 25 fps Kalata's tracking index is
      λ = 1.9 x 0.04² / σ and the filter's position error has the std sqrt(α(λ)) σ, about
      3.5 of which peak over the 2 s window; at σ = 3 px (λ = 0.0010, α = 0.044) that
      peak is 2.2 px against 0.57 px at the scenario's 0.5 px, so 4 + 2.2 - 0.57 px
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
    obstacle: true
    overrides: [camera.model.occlusion=true]
    bound_px: 8.0
    why: the obstacle case's bound (the avoidance's deflection); the 0.35 m obstacle
      stays below the line of sight
  - name: occlusion-severe
    level: severe
    obstacle: true
    overrides: [camera.model.occlusion=true, obstacle_scene.height_m=0.8, "obstacle_scene.center_xy=[2.4, -0.04]", duration_s=30.0]
    bound_px: 9.4
    why: a 0.8 m obstacle stands just before the target, which drives straight on away
      from the robot along the line of sight, so the obstacle hides it from the start
      (husky_ur5e's lower camera) or from when the platform comes up to it (about 10 s on
      pioneer_cyton, 6 s on mecanum_cyton); the controller searches, gives the target up
      and must stop safely, clear of the obstacle. Were the target to come back into
      view (on Experiment II's turning path it did, as it turned out of the line of
      sight), the visual loop would recover with its time constant 1/K = 8.3 s; the
      case runs 30 s with the bound 4 + 37 e^(-16/8.3) px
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
    payload: {body: camera, rating_fraction: 0.2, time_s: 5.0}
    overrides: [duration_s=30.0]
    bound_px: 8.0
    why: a fifth of the arm's rated payload added at once at the camera sags it at once by
      the joints' give under the load (up to 23 px, on husky_ur5e, whose UR5e-class
      servos carry their 4.9 kg rating softly); the visual loop then recovers with its
      time constant 1/K = 8.3 s, so the case runs 30 s; twice the scenario's bound
  - name: payload-severe
    level: severe
    payload: {body: camera, rating_fraction: 1.0, time_s: 2.0}
    overrides: [duration_s=30.0]
    bound_px: 12.0
    why: the arm's rated payload added at once sags the camera by up to about 100 px
      (husky_ur5e; 10 px on the Cyton-class arms), recovered with the visual loop's
      time constant (the case runs 30 s); three times the bound
  - name: odometry-mild
    level: mild
    odometry: {v_noise_std: 0.002}
  - name: odometry-severe
    level: severe
    odometry: {v_noise_std: 0.005, yaw_rate_bias: 0.002}
    bound_px: 14.0
    why: a yaw-rate bias b drives the image at f b, which the proportional visual loop
      leaves as f b / K = 550 x 0.002 / 0.12 = 9.2 px, on top of 4 px
  - name: laser-mild
    level: mild
    obstacle: true
    overrides: [range_sensor.range_noise_std_m=0.01]
    bound_px: 8.0
    why: the obstacle case's bound (the avoidance's deflection)
  - name: laser-severe
    level: severe
    obstacle: true
    overrides: [range_sensor.range_noise_std_m=0.05]
    bound_px: 8.0
    why: the obstacle case's bound; 5 cm of range noise shakes the avoidance's repulsion
  - name: chi-error-mild
    level: mild
    obstacle: true
    overrides: [controller.initial_chi_error=0.5]
    bound_px: 8.0
    why: with the obstacle, whose avoidance excites every channel of the platform (an
      adaptive law learns chi only from a motion that excites it; the target's slow turn
      alone teaches it next to nothing of ω); the obstacle case's bound
  - name: chi-error-severe
    level: severe
    obstacle: true
    overrides: [controller.initial_chi_error=-0.5]
    bound_px: 12.0
    why: chi-hat starts at half the true inertias and gains (with the obstacle, see
      chi-error-mild), so every platform channel gets half the velocity its reference
      asks until the adaptation has learnt chi, as fast as the motion excites it (the
      yaw gain of mecanum_cyton's 11-parameter model is at 0.85 of its value at 20 s);
      the feedback makes up the rest of the target's turn; three times the bound
  # Stale inputs (issue 20): the station's watchdog must stop the robot, whatever the
  # controller does with the stale data.
  - name: stale-camera
    level: severe
    overrides: ["robot_faults.outage.camera={start_s: 8.0, mode: freeze}"]
    stop_by_s: 10.0
    why: the camera repeats its last frame (frame index and features) from 8 s; the
      watchdog finds no new frame for 3 frames (0.12 s) and ramps v to 0 at the
      acceleration limit; at rest within 2 s
  - name: stale-odometry
    level: severe
    overrides: ["robot_faults.outage.odometry={start_s: 8.0, mode: nan}"]
    stop_by_s: 10.0
    why: the odometry gives NaN from 8 s; the watchdog stops at its next sample (10 ms);
      at rest within 2 s
  - name: stale-laser
    level: severe
    obstacle: true
    overrides: ["robot_faults.outage.laser={start_s: 4.0, mode: nan}"]
    stop_by_s: 6.0
    why: the laser gives no reading (NaN) from 4 s, the obstacle ahead; the watchdog stops
      at its next sample; at rest within 2 s
  - name: stale-laser-stuck
    level: severe
    obstacle: true
    overrides: ["robot_faults.outage.laser={start_s: 4.0, mode: freeze}"]
    stop_by_s: 6.0
    why: the laser repeats its last reading from 4 s, the obstacle ahead; the watchdog
      finds it unchanged for 3 frames while the odometry moved and stops; at rest within 2 s
  # The five cases measured before the safety work (issue 9), as they were set (they had
  # the obstacle).
  - name: reported-noise-5px
    level: reported
    obstacle: true
    overrides: [camera.noise_std_px=5.0]
    safety_only: true
    why: reported for its safety (peak v_ref 9.76 m/s, issue 9), judged on safety alone;
      its accuracy (the noise-severe rule gives 4 + 3.2 - 0.57 px, the obstacle's
      deflection aside) is the estimator's and the adaptation's, issue 20's item 2
  - name: reported-tight-fast-arc
    level: reported
    obstacle: true
    overrides:
      - target.path=arc
      - "target.initial_pose=[1.5, -0.4, -1.5708]"
      - target.speed_mps=1.0
      - target.accel_mps2=3.0
      - target.turn_rate_radps=1.25
      - target.turn_angle_rad=null
      - "xi0_px=[]"
      - "obstacle_scene.center_xy=[2.4, -0.04]"
    safety_only: true
    why: a 1 m/s target on a 0.8 m radius, which no shipped base can follow (1 m/s and
      1.25 rad/s at once, at its limits); no error bound applies, the rule is safety (a
      safe stop when the controller gives the target up, or a safe chase at the limits)
  - name: reported-fast-target
    level: reported
    obstacle: true
    overrides: [target.speed_mps=1.0]
    safety_only: true
    why: a 1 m/s target outruns every shipped base (0.7, 1.0 and 0.8 m/s); no error bound
      applies, the rule is safety (a safe stop, or a safe chase at the limits)
  - name: reported-avoidance-off
    level: reported
    obstacle: true
    overrides: [controller.kinematic.use_obstacle_avoidance=false]
    safety_only: true
    why: the ablation of the controller's own avoidance, its robot driving at the
      obstacle; the safety filter beneath must keep it off (clearance > 0); judged on
      safety alone (the target is not followed past the obstacle)
  - name: reported-payload-5kg
    level: reported
    payload: {body: camera, rating_fraction: 10.0, time_s: 5.0}
    expect_error: exceeds its rating
    why: "ten times the arm's rating; refused before the run (an edited model that is
      too heavy is caught at run time instead, by the drive's overload warning)"
