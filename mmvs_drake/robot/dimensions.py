"""Sizes of the robot's vectors, defined once (docs/paper.md#symbols).

``q = [x, y, ψ, θ1, θ2, θ3]``: platform pose in W and arm joint angles.
``v = [u, ω, θ̇1, θ̇2, θ̇3]``: platform forward speed and yaw rate, arm joint
rates (the paper's control vector of mobility, δn = 5; the unicycle platform
has one velocity fewer than positions).
"""

#: Entries of the generalized position q.
NUM_Q = 6
#: Entries of the velocity v (and of v_c, v_ref).
NUM_V = 5
#: Arm joints used (the paper's 3 of the Cyton's 7).
NUM_ARM_JOINTS = 3
