id: finger-aan
title: RBF assist-as-needed with a direction-specific vs a single-mass model (Table 3.1)
seed:
  document: '003'
  section: '3.3.5'
  shows: with a flexion-only viscous field the direction-specific model raises the flexion damping estimate only
  published: 'Fig. 3.4-3.7: b (flexion) rises, extension damping and stiffness stay near 0; single model raises stiffness; after removal damping decays'
robot: finger
mode: active_assist
controller:
  name: rbf_aan
  gains: {kp: [1.15], kd: [0.575], gamma: 0.02, sliding_gain: [0.5], n_rbf: 15,
          rbf_width: 0.007, model: direction}
trajectory:
  exercise: finger_random_targets
  params: {count: 90}
patient:
  profile: healthy          # four unimpaired subjects
  subjects: 1
  seed: 400
sim:
  disturbance: [{type: viscous, joint: index, coefficient: 1.0, direction: flexion}]
trials:
  duration: 60.0
  conditions:
    - name: exp1-direction
      vars: {exp: 1, model: direction}
      set: {sim.disturbance: []}
    - name: exp1-single
      vars: {exp: 1, model: single}
      set: {sim.disturbance: [], controller.gains.model: single}
    - name: exp2-direction
      vars: {exp: 2, model: direction}
    - name: exp2-single
      vars: {exp: 2, model: single}
      set: {controller.gains.model: single}
    - name: exp3-direction
      vars: {exp: 3, model: direction}
      set: {controller.gains.decay_tau: 1.0}
    - name: exp4-direction
      vars: {exp: 4, model: direction}
      set: {sim.disturbance: [{type: viscous, joint: index, coefficient: 1.0,
                                direction: flexion, end: 40.0}]}
expect:
  - check: controller.b_alpha.0[exp=2, model=direction] > controller.b_beta.0[exp=2, model=direction]
    why: the flexion-half damping estimate learns the flexion-only field
  - check: controller.b_alpha.0[exp=2, model=direction] > controller.b_alpha.0[exp=1, model=direction]
    why: the damping estimate rises only because of the field
  - check: abs(controller.b_alpha.0[exp=3, model=direction]) < abs(controller.b_alpha.0[exp=2, model=direction])
    why: the forgetting term (tau = 1) keeps the estimates small
  - check: controller.b_alpha.0[exp=4, model=direction] < controller.b_alpha.0[exp=2, model=direction]
    why: after the field is removed at 40 s the damping estimate decays
short:
  trials.conditions:
    - name: exp1-direction
      vars: {exp: 1, model: direction}
      set: {sim.disturbance: []}
    - name: exp2-direction
      vars: {exp: 2, model: direction}
    - name: exp3-direction
      vars: {exp: 3, model: direction}
      set: {controller.gains.decay_tau: 1.0}
    - name: exp4-direction
      vars: {exp: 4, model: direction}
      set: {sim.disturbance: [{type: viscous, joint: index, coefficient: 1.0,
                                direction: flexion, end: 8.0}]}
  trials.duration: 15.0
  trajectory.params.count: 23
