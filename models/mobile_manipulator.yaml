# The mobile manipulator's description: what its model file (mobile_manipulator.sdf)
# does not hold. The arm's joint limits (position, velocity, effort) are the SDF's.
# Read by mmvs_drake.robot.limits.robot_limits(); every block takes its limits from there.
model: package://mmvs_drake_models/mobile_manipulator.sdf
# |u| (m/s) and |ω| (rad/s) of the platform: a Pioneer 3AT's datasheet maximum
# speeds, 0.7 m/s and 140 deg/s.
platform_velocity_limits: [0.7, 2.44]
