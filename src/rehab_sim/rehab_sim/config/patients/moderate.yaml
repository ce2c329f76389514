# Moderately impaired (seed 003 ch. 2 "moderately impaired" group: FM >= 40 or BB >= 20):
# about half strength, clearly weaker extension, a wide impaired region (min weight 0.35),
# flexor spasticity, faster fatigue, marked slacking, poor individuation.
base: healthy
description: Moderate hemiparesis
strength: 0.55
flexion_gain: 0.8
extension_gain: 0.6
impairment_centre: [0.8]
impairment_radius: 0.35
impairment_min_weight: 0.35
tone_stiffness: 1.0
tone_damping: 0.08
spasticity_flexors: 1.0
spasticity_extensors: 0.3
spasticity_threshold: 0.4
tremor_frequency: 5.0
tremor_amplitude: 0.02
noise_variance: 0.001          # seed 003 section 5.2.3
fatigue_time_constant: 1200.0
fatigue_floor: 0.6
slacking_rate: 0.1
slacking_recovery_time: 15.0
slacking_floor: 0.4
reaction_delay: 0.25
feedback_stiffness: 5.0
feedback_damping_ratio: 0.9
feedforward_fraction: 0.7
individuation_coupling: 0.3
