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
  # Gamma = diag(10) s, used as in eq. 5.10-5.11 (theta_hat' = -Gamma^-1 Y^T s, Gamma "the
  # learning time constant" of Fig. 5.3). At that rate one pass of the reaches learns a few
  # hundredths of the missing arm inertia, so the two models differ by about 1 % in hand
  # error; the conditions at Gamma = 0.01 s show the difference once both learn.
  gains: {kp: [1.8], kd: [0.3], gamma: 10.0, model: inertial}
trajectory:
  exercise: arm_centre_out
  params: {space: task}
patient:
  profile: arm_impaired
  subjects: 1
  seed: 500
supervisor:
  # Seed 003's experiment has no deviation-triggered assistance (that is seed 002's): a
  # position-control assistance would replace the controllers being compared. epsilon =
  # 0.1 m keeps the supervisor's check as a safety net only (largest hand error measured
  # without any assistance: 44 mm).
  epsilon: 0.1
trials:
  # The exercise lasts 16 s (8 targets out and back, 1 s min-jerk reaches, seed 003 sec.
  # 5.2.3); the trajectory starts 0.5-1.8 s after the trial clock, so the trial allows 3 s
  # more and ends when the trajectory does (target inactive, progress 1): both conditions
  # are scored over the same, complete set of reaches.
  duration: 19.0
  repetitions: 1
  conditions:
    # The seed's comparison (Fig. 5.4 gains, Gamma = 10) ...
    - name: inertial
      vars: {inertial: 1, gamma: 10, robot: 1}
    - name: non-inertial
      vars: {inertial: 0, gamma: 10, robot: 1}
      set: {controller.gains.model: non_inertial}
    # ... the same at a fast learning rate (seed Fig. 5.3 varies it), where the
    # difference between the models is large enough to see in the plots ...
    - name: inertial-fast
      vars: {inertial: 1, gamma: 0.01, robot: 1}
      set: {controller.gains.gamma: 0.01}
    - name: non-inertial-fast
      vars: {inertial: 0, gamma: 0.01, robot: 1}
      set: {controller.gains.gamma: 0.01, controller.gains.model: non_inertial}
    # ... and the impaired arm on its own (seed Fig. 5.2, right).
    - name: unassisted
      vars: {robot: 0}
      set: {controller.name: transparent, controller.gains: {}}
expect:
  - check: task_error_rms[inertial=1, gamma=10] < task_error_rms[inertial=0, gamma=10]
    why: seed Fig. 5.4, the inertial model keeps the hand closer to the path
  - check: task_error_rms[inertial=1, gamma=0.01] < 0.8 * task_error_rms[inertial=0, gamma=0.01]
    why: learning fast, the inertial model learns what a position-only field cannot
  - check: task_error_rms[inertial=1, gamma=0.01] < 0.5 * task_error_rms[robot=0]
    why: the learned assistance at least halves the impaired arm's error
  - check: task_error_rms[inertial=1, gamma=10] < 0.05
    why: the hand stays within a few cm of the 0.15 m reaches
short:
  trials.duration: 11.0  # 4 targets out and back (8 s) + the same 3 s start-up margin
  trajectory.params.n_targets: 4
