id: elbow-follow
title: Low impedance (Q = 1) with the subject following the trajectory vs relaxed
seed:
  document: '000'
  section: '3.3'
  shows: following gives a lower tracking error and needs less motor power than relaxed
  published: 'Fig. 10-12: smaller error and lower motor power when the subject follows'
robot: elbow
mode: active_assist
controller:
  name: free_regressor
  gains: {imp_inertia: [1.0], imp_damping: [4.0], imp_stiffness: [1.0], feedback_gain: [100.0]}
trajectory:
  exercise: elbow_flexion_20s
patient:
  profile: healthy        # the follower; `--patient moderate` replaces it (make demo)
  subjects: 1
  seed: 0
# Seed 000 has no assist-as-needed switching: a 1 rad epsilon keeps the supervisor's safety
# checks but not its seed 002 deviation check (the impedance controller does the assisting).
supervisor: {epsilon: 1.0}
trials:
  duration: 20.0
  repetitions: 1
  conditions:
    - name: follow
      vars: {follows: 1}
    - name: relaxed
      vars: {follows: 0}
      set: {patient.profile: relaxed}
expect:
  - check: position_error_rms.elbow[follows=1] < position_error_rms.elbow[follows=0]
    why: the joint stays closer to the rehabilitation trajectory when the subject follows
  - check: effort_rms.elbow[follows=1] < effort_rms.elbow[follows=0]
    why: the motor provides less power when the subject follows
short:
  trajectory.params.completion_time: 8.0
  trials.duration: 8.0
