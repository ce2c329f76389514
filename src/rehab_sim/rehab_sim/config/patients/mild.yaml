# Mildly impaired stroke survivor: 80 % strength, extension a little weaker than flexion
# (seed 003 ch. 3: extension deficits are typical), a mildly impaired region near the end
# of the flexion range (seed 003 section 5.2.3 weight map, here min weight 0.6), low spastic
# tone in the flexors, seed 003's motor noise (variance 0.001 N*m^2), a slower reaction
# and a less complete internal model, moderate fatigue and slacking.
base: healthy
description: Mild hemiparesis
strength: 0.8
flexion_gain: 0.9
extension_gain: 0.8
impairment_centre: [0.85]      # ROM fraction, near full flexion
impairment_radius: 0.3
impairment_min_weight: 0.6
tone_stiffness: 0.5
tone_damping: 0.05
spasticity_flexors: 0.3
spasticity_extensors: 0.1
spasticity_threshold: 0.6
tremor_frequency: 6.0
tremor_amplitude: 0.01
noise_variance: 0.001          # seed 003 section 5.2.3
fatigue_time_constant: 1800.0
fatigue_floor: 0.7
slacking_rate: 0.05
slacking_recovery_time: 10.0
slacking_floor: 0.6
reaction_delay: 0.2
feedback_stiffness: 7.0
feedforward_fraction: 0.85
individuation_coupling: 0.15
