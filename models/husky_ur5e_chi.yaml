# Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot 'husky_ur5e'
# (mmvs_drake.robot.multibody_plant with its parameters), identified by
# mmvs_drake.robot.identification. Generated file: regenerate, do not edit.
# command: mmvs identify --robot husky_ur5e --duration 90 --seed 1 --validation-duration 40 --validation-seed 2 --noise-std-u 0 --noise-std-w 0 --filter-bandwidth 10 --write-model
# filter bandwidth λ = 10 rad/s, noise std (u, ω) = (0.0, 0.0)
# std errors (Newey-West): 0.00177, 0.000829, 0.00303, 0.00751, 0.0228, 0.00307
# condition number 1.13
# validation: seed 2, 40 s (fit_*_percent are on this run)
chi: [0.277824, 0.213301, 0.00589355, 1.0498, 0.0156864, 0.997137]
method: state-variable-filter least squares
duration: 90.0
seed: 1
fit_u_percent: 89.22
fit_w_percent: 93.68
date: '2026-12-16'
