# The setup of the paper's two experiments, the base of experiment1.yaml and
# experiment2.yaml: what they choose beyond the defaults. The defaults are the paper's
# published values where it gives them (docs/paper.md#published-values): the feature
# gains K, L_K (KinematicControllerParams), the 25 % error of chi_hat(0)
# (initial_chi_error), and, in the robot's layer (models/robots/pioneer_cyton.yaml:
# scenario), D, L_D, H and theta_d. The camera is the default one: 640x480, f = 550 px,
# 25 fps (the JK-805 is a PAL camera), 0.5 px of centroid noise (docs/paper.md#our-choices).
name: paper_setup
description: The paper's setup (camera, loop, gains) with the default target and no obstacle.
seed: 1
camera:
  seed: 1
controller:
  estimator:
    growing_memory_start: false   # start from v = 0: the least-squares start differences
                                  #   two noisy frames (a spike in v_c)
  adaptive:
    rate_hz: 100.0                # our choice: faster than the camera, on a smooth
    reference_filter_s: 0.05      #   filtered v_c, v_c/(0.05 s + 1)², whose derivative is
    reference_filter_order: 2     #   a state, not v_c's steps; its lag 0.1 s
                                  #   (docs/paper.md#compensator-smooth-derivative)
