# Martins parameters χ = [θ1 … θ6] of the MULTIBODY robot 'stretch_se3'
# (mmvs_drake.robot.multibody_plant with its parameters), identified by
# mmvs_drake.robot.identification. Generated file: regenerate, do not edit.
# command: mmvs identify --robot stretch_se3 --duration 90 --seed 1 --validation-duration 40 --validation-seed 2 --noise-std-u 0 --noise-std-w 0 --filter-bandwidth 10 --write-model
# filter bandwidth λ = 10 rad/s, noise std (u, ω) = (0.0, 0.0)
# std errors (Newey-West): 0.00146, 0.00323, 0.00359, 0.00613, 0.12, 0.00964
# condition number 1.15
# validation: seed 2, 40 s (fit_*_percent are on this run)
chi: [0.196396, 0.188789, -0.0073039, 1.04769, 0.04722, 1.09957]
method: state-variable-filter least squares
duration: 90.0
seed: 1
fit_u_percent: 89.61
fit_w_percent: 75.56
date: '2026-12-23'
