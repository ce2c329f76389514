# Unimpaired adult (seed 000 section 4.2: ten healthy subjects follow the rehab trajectory).
# Every field is listed so this file doubles as the reference of the schema; the other
# profiles inherit from here with `base:` and state only what differs. Joint-space values are
# for a reference elbow (N*m, rad); the simulator's LimbModel converts them per joint
# (see rehab_sim/core/patient.py). Ranges are enforced on load.
description: Unimpaired adult who follows the target (seed 000 "follows")
voluntary: true
# Strength: full healthy isometric maximum (the LimbModel's, or explicit per joint in N*m | N).
strength: 1.0                  # fraction of the healthy maximum, 0..2
isometric_max: []              # N*m | N per joint; empty: from the LimbModel
flexion_gain: 1.0              # motor output gain while flexing, 0..1.5
extension_gain: 1.0            # ... while extending, 0..1.5
direction_blend_velocity: 0.0125  # rad/s, tanh switch width (seed 003 eq. 3.7: 1/80)
# No impaired region (seed 003 section 5.2.3 weight map): centre empty, weight 1.
impairment_space: rom          # rom (ROM fractions per joint) | task (task_map coordinates)
impairment_centre: []          # ROM fraction | m
impairment_radius: 0.3         # ROM fraction | m
impairment_min_weight: 1.0     # 0.1..1
impairment_taper: 0.5          # 0..1
# Low passive tone of relaxed healthy muscle; no spasticity.
tone_stiffness: 0.2            # N*m/rad, 0..50
tone_damping: 0.02             # N*m*s/rad, 0..10
spasticity_flexors: 0.0        # N*m*s/rad, resists fast extension
spasticity_extensors: 0.0      # N*m*s/rad, resists fast flexion
spasticity_threshold: 0.5      # rad/s
# Physiological tremor (8-12 Hz, tiny) and small motor noise.
tremor_frequency: 9.0          # Hz
tremor_amplitude: 0.003        # N*m
noise_variance: 1.0e-5         # (N*m)^2
noise_bandwidth: 10.0          # Hz
# Slow fatigue over a long (1.5 h time constant) session.
fatigue_time_constant: 5400.0  # s
fatigue_floor: 0.9             # fraction
# Healthy subjects also slack a little when a robot does the work for them.
slacking_rate: 0.02            # 1/s
slacking_recovery_time: 10.0   # s
slacking_floor: 0.8            # fraction
# Visuomotor reaction delay ~150 ms; a stiff, well damped position loop; near-complete
# internal model of the limb (seed 003 eq. 5.3: theta* -> theta for a healthy person).
reaction_delay: 0.15           # s
feedback_stiffness: 10.0       # N*m/rad (reference elbow; x s/r^2 per joint)
feedback_damping_ratio: 0.8    # -
kp: []                         # N*m/rad | N/m per joint; empty: from feedback_stiffness
kd: []                         # N*m*s/rad | N*s/m per joint
feedforward_fraction: 0.95     # 0..1
# Good finger individuation (seed 003 Fig. 2.16, unimpaired: small leak).
individuation_coupling: 0.05   # fraction, FINGER only
middle_coupling_factor: 1.5    # middle finger leaks 1.5x more than the index
