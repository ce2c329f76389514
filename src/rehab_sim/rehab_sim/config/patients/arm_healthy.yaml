# Seed 003 ch. 5 (section 5.2.3) unimpaired motor control model of the 2-DOF planar arm
# (SPEC section 1.5), eq. 5.3: complete internal model (feed-forward fraction 1, the
# simulator passes the arm's M(q) and C(q, q') in its LimbModel) plus the joint-space PD
# feedback of Table 5.1 (stiffness [[15, 6], [6, 15]] N*m/rad, viscosity [[2.5, 1], [1, 2.5]]
# N*m*s/rad, given here as row-major matrices in joint units). The seed's simulation has no
# reaction delay, passive tone, tremor, noise, fatigue or slacking, so they are off here.
base: healthy
description: Seed 003 ch. 5 unimpaired arm motor control (eq. 5.3)
kp: [15.0, 6.0, 6.0, 15.0]     # N*m/rad, row-major 2 x 2 (seed 003 Table 5.1)
kd: [2.5, 1.0, 1.0, 2.5]       # N*m*s/rad, row-major 2 x 2
feedforward_fraction: 1.0
reaction_delay: 0.0
tone_stiffness: 0.0
tone_damping: 0.0
tremor_amplitude: 0.0
noise_variance: 0.0
fatigue_time_constant: .inf
slacking_rate: 0.0
