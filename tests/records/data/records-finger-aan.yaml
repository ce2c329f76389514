# A one-trial cut of finger-aan (seed 003 sec. 3.3.5, experiment 2: the flexion-only viscous
# field with the direction-specific model) for the records tests: short enough to run twice
# in a test, long enough for the RBF model to learn a measurable damping estimate.
id: records-finger-aan
title: finger-aan experiment 2 in one short trial (records carry-over tests)
seed:
  document: '003'
  section: '3.3.5'
  shows: the direction-specific RBF model learns the flexion-only field
  published: 'Fig. 3.5: the flexion damping estimate rises in the field'
robot: finger
mode: active_assist
controller:
  name: rbf_aan
  gains: {kp: [1.15], kd: [0.575], gamma: 0.02, sliding_gain: [0.5], n_rbf: 15,
          rbf_width: 0.007, model: direction}
trajectory:
  exercise: finger_random_targets
  params: {count: 6}
patient:
  profile: healthy
  subjects: 1
  seed: 400
sim:
  disturbance: [{type: viscous, joint: index, coefficient: 1.0, direction: flexion}]
trials:
  duration: 4.0
  conditions:
    - name: field
      vars: {exp: 2}
expect:
  - check: controller.b_alpha.0[exp=2] > controller.b_beta.0[exp=2]
    why: the flexion-half damping estimate learns the flexion-only field
