id: arm-reaching
title: Centre-out reaching of an impaired arm, inertial vs non-inertial adaptive assistance
seed:
  document: '003'
  section: '5.2.3'
  shows: the inertial internal-model controller keeps the hand closer to the healthy path than the non-inertial AAN
  # Seed 003 ch. 5 numbers its figures 5.1-5.4: 5.1 the reaches and the impaired region,
  # 5.2 unimpaired vs impaired arm, 5.3 learning rates (K_rp 18, K_rd 6), 5.4 the comparison.
  published: 'Fig. 5.4 (sec. 5.3): the inertial model tracks closer to the unimpaired (red) trajectories than the non-inertial AAN'
robot: planar_arm
mode: active_assist
controller:
  name: internal_model
  # Seed 003 sec. 5.3 comparison gains: K_rp = diag(1.8) N/m, K_rd = diag(0.3) N*s/m,
  # Gamma = diag(10) used as in eq. 5.10-5.11 (theta_hat' = -Gamma^-1 Y^T s). Read that way,
  # Gamma = 10 learns almost nothing in one pass of 8 reaches (learned feed-forward ~0.001 N
  # against ~0.01 N of PD force and ~1 N of missing arm inertia force), so the two models act
  # as the same PD controller; the seed also calls Gamma "the adaptation rate" (after eq.
  # 5.10), which would read as gamma = 0.1 here. Kept at the literal eq. 5.10 value.
  gains: {kp: [1.8], kd: [0.3], gamma: 10.0, model: inertial}
trajectory:
  exercise: arm_centre_out
  params: {space: task}
patient:
  profile: arm_impaired
  subjects: 1
  seed: 500
trials:
  # The exercise lasts 16 s (8 targets out and back, 1 s min-jerk reaches, seed 003 sec.
  # 5.2.3); the trajectory starts 0.5-1.8 s after the trial clock, so the trial allows 3 s
  # more and ends when the trajectory does (target inactive, progress 1): both conditions
  # are scored over the same, complete set of reaches.
  duration: 19.0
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
  trials.duration: 11.0  # 4 targets out and back (8 s) + the same 3 s start-up margin
  trajectory.params.n_targets: 4
