# A 640x480 camera with a strong barrel lens, in ROS camera_info format: the ablation's
# (docs/vision.md#the-distortion-ablation), not a lab's.
#
# Source: our choice, not the measurement of a real camera. The focal length and principal
# point are those of webcam_640x480.yaml; the distortion (k1 = -0.15, k2 = 0.02) is of the
# order OpenCV's calibration reports for cheap wide webcam lenses: 7.4 % of barrel at the
# image corners (about 29 px there), 0.7 % (1 px) at 150 px from the centre.
image_width: 640
image_height: 480
camera_name: barrel_640x480
camera_matrix:
  rows: 3
  cols: 3
  data: [552.4, 0.0, 318.2, 0.0, 551.1, 241.6, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.15, 0.02, 0.001, -0.0005, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [550.0, 0.0, 319.5, 0.0, 0.0, 550.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
