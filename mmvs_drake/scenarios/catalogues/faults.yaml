# The fault catalogue of `mmvs faults` (mmvs_drake.experiments.faults): every fault
# of the scenario data at a mild and a severe level, and the cases measured before
# the loop was made safe (level "reported"). Each case is 20 s of Experiment II
# started on target (xi(0) = xi_d), so that the error bound is about the fault,
# not about the 60 s convergence from the paper's xi(0).
scenario: experiment2
base_overrides:
  - duration_s=20.0
  - "xi0_px=[0.0, -50.0, 50.0]"
# Mild cases are judged against Experiment II's own bound.
bound_px: 4.0
cases: []
