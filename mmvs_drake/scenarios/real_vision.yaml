# Real vision (docs/vision.md): Experiment II with the target's markers AprilTags instead of
# the paper's coloured spheres, seen through the shipped calibration of a webcam-class lens
# (models/cameras/webcam_640x480.yaml: 0.22 % of barrel at the corners), its features
# undistorted before the controller sees them. The base of the three-controller campaign
# (docs/vision.md#the-campaign): the paper's law, IBVS and PBVS on the same cases.
base: experiment2
name: real_vision
description: >-
  Experiment II with two AprilTags (tag36h11, ids 0 and 1, 0.12 m) on the target's mast,
  seen through a calibrated webcam lens with its distortion corrected.
target:
  markers: !Apriltag
    family: tag36h11
    ids: [0, 1]
    size_m: 0.12                  # our choice: 40 px at Experiment II's 1.65 m, 16 px at 4 m
camera:
  calibration: webcam_640x480
