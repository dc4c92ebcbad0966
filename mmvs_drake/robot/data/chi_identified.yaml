# Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot (mmvs_drake.robot.
# multibody_plant with default parameters), identified by
# mmvs_drake.robot.identification. Generated file: regenerate, do not edit.
# command: python -m mmvs_drake.robot.identification
# filter bandwidth λ = 10 rad/s, noise std (u, ω) = (0.0, 0.0)
# std errors (Newey-West): 0.000651, 0.000696, 0.000825, 0.00306, 0.0159, 0.00224
# condition number 1.14
# validation: seed 2, 40 s (fit_*_percent are on this run)
chi: [0.181732, 0.127015, 0.000187531, 1.02661, 0.0129674, 1.03383]
method: state-variable-filter least squares
duration: 90.0
seed: 1
fit_u_percent: 94.95
fit_w_percent: 92.27
date: '2026-12-13'
