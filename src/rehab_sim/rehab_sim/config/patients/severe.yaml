# Severely impaired (seed 003 ch. 2 "highly impaired": FM < 40 and BB < 20): a quarter of
# healthy strength, weak extension, the seed 003 minimum weight 0.1 over a large region,
# strong flexor spasticity and tone, a poor internal model, fast fatigue, heavy slacking and
# little individuation.
base: healthy
description: Severe hemiparesis
strength: 0.25
flexion_gain: 0.6
extension_gain: 0.35
impairment_centre: [0.75]
impairment_radius: 0.45
impairment_min_weight: 0.1     # seed 003 section 5.2.3: weight from 0.1 to 1
tone_stiffness: 2.0
tone_damping: 0.12
spasticity_flexors: 2.5
spasticity_extensors: 0.8
spasticity_threshold: 0.3
tremor_frequency: 4.0
tremor_amplitude: 0.03
noise_variance: 0.002
fatigue_time_constant: 900.0
fatigue_floor: 0.5
slacking_rate: 0.2
slacking_recovery_time: 20.0
slacking_floor: 0.25
reaction_delay: 0.35
feedback_stiffness: 3.0
feedback_damping_ratio: 1.0
feedforward_fraction: 0.5
individuation_coupling: 0.5
