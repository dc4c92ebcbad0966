# Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot (mmvs_drake.robot.
# multibody_plant with default parameters), identified by
# mmvs_drake.robot.identification. Generated file: regenerate, do not edit.
# command: mmvs identify --duration 90 --seed 1 --validation-duration 40 --validation-seed 2 --noise-std-u 0 --noise-std-w 0 --filter-bandwidth 10 --write-model
# filter bandwidth λ = 10 rad/s, noise std (u, ω) = (0.0, 0.0)
# std errors (Newey-West): 0.00062, 0.000694, 0.000736, 0.00284, 0.0157, 0.00222
# condition number 1.14
# validation: seed 2, 40 s (fit_*_percent are on this run)
chi: [0.183532, 0.127191, 0.000446899, 1.0217, 0.0148048, 1.03269]
method: state-variable-filter least squares
duration: 90.0
seed: 1
fit_u_percent: 95.23
fit_w_percent: 92.29
date: '2026-12-16'
