# A 640x480 webcam-class camera, in ROS camera_info format (camera_calibration's output).
#
# Source: our choice, not the measurement of a real camera (docs/vision.md#the-shipped-
# calibration). The focal length is the paper's camera's (f = 550 px at 640x480, a 60 deg
# horizontal field: docs/paper.md#our-choices), with the small differences a calibration
# finds: fx/fy = 1.0024 (square pixels within 0.25 %), the principal point 1.3 px left of
# and 2.1 px below the image centre (319.5, 239.5). The lens is a well-corrected one: a
# barrel distortion (k1 < 0, k2 > 0) of 0.22 % at the image corners (0.9 px there; the
# issue's 0.1-0.3 % for a webcam-class lens), and a decentring (p1, p2) of 2e-4. Many
# cheap webcam lenses distort more (1-5 % at the corners).
image_width: 640
image_height: 480
camera_name: webcam_640x480
camera_matrix:
  rows: 3
  cols: 3
  data: [552.4, 0.0, 318.2, 0.0, 551.1, 241.6, 0.0, 0.0, 1.0]
distortion_model: plumb_bob
distortion_coefficients:
  rows: 1
  cols: 5
  data: [-0.0052, 0.0018, 0.00021, -0.00017, 0.0]
rectification_matrix:
  rows: 3
  cols: 3
  data: [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0]
projection_matrix:
  rows: 3
  cols: 4
  data: [550.0, 0.0, 319.5, 0.0, 0.0, 550.0, 239.5, 0.0, 0.0, 0.0, 1.0, 0.0]
