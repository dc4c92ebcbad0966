# The mobile manipulator's description: what its model file (mobile_manipulator.sdf)
# does not hold. The arm's joint limits (position, velocity, effort) are the SDF's.
# Read by mmvs_drake.robot.limits.robot_limits(); every block takes its limits from there.
model: package://mmvs_drake_models/mobile_manipulator.sdf
# |u| (m/s) and |ω| (rad/s) of the platform: a Pioneer 3AT's datasheet maximum
# speeds, 0.7 m/s and 140 deg/s.
platform_velocity_limits: [0.7, 2.44]
# Stall effort of the platform's drive: forward force (N) and yaw torque (N·m).
# 60 N is ≈ 0.47 g on the 13 kg robot, within the tires' traction.
platform_effort_limits: [60.0, 15.0]
# No-load speed of every drive channel (platform u, ω and the three joints) as a
# multiple of its velocity limit: the motors' torque-speed envelope (back-EMF)
# falls linearly from the stall effort at rest to 0 there, so no reference can
# drive a channel faster than this in steady state.
no_load_speed_ratio: 1.05
# Payload ratings (kg). camera_link: a point mass at the camera link's origin,
# from the arm's joint efforts at its worst (horizontal) pose with a holding
# margin of 2 (mmvs_drake.robot.limits.arm_payload_capacity_kg gives 0.536 kg;
# θ2 is the limiting joint; rated 0.5 kg). platform: the Pioneer 3AT's
# datasheet payload (12 kg).
payload_rating_kg:
  camera_link: 0.5
  platform: 12.0
# Largest rates of change of the velocity references (m/s², rad/s²: u, ω, θ̇1..3) the
# robot accepts, as a Pioneer's controller ramps its setpoints: 3 m/s² is about 0.3 g,
# within the tires' traction; the yaw and joint rates' bounds keep the platform's and
# the arm's accelerations from back-driving each other's servos past their no-load
# speeds. Our choice: the nominal experiments stay below them (Experiment II: 2.3 m/s²).
acceleration_limits: [5.0, 10.0, 10.0, 10.0, 10.0]
