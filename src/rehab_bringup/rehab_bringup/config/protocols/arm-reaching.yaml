id: arm-reaching
title: Centre-out reaching of an impaired arm, inertial vs non-inertial adaptive assistance
seed:
  document: '003'
  section: '5.2.3'
  shows: the inertial internal-model controller keeps the hand closer to the healthy path than the non-inertial AAN
  published: 'Fig. 5.6-5.9: inertial model tracks closer to the unimpaired trajectories'
robot: planar_arm
mode: active_assist
controller:
  name: internal_model
  gains: {kp: [1.8], kd: [0.3], gamma: 10.0, model: inertial}
trajectory:
  exercise: arm_centre_out
  params: {space: task}
patient:
  profile: arm_impaired
  subjects: 1
  seed: 500
trials:
  duration: 16.0
  repetitions: 1
  conditions:
    - name: inertial
      vars: {inertial: 1}
    - name: non-inertial
      vars: {inertial: 0}
      set: {controller.gains.model: non_inertial}
expect:
  - check: task_error_rms[inertial=1] < task_error_rms[inertial=0]
    why: the inertial model compensates the impaired arm's dynamics (closer to the path)
  - check: task_error_rms[inertial=1] < 0.05
    why: the hand stays within a few cm of the 0.15 m reaches
short:
  trials.duration: 8.0
  trajectory.params.n_targets: 4
