id: elbow-metrics
title: Metrics P, ROM, S and W over 10 virtual subjects x 5 trials
seed:
  document: '000'
  section: '4.2'
  shows: P and ROM are consistent (small spread) while S and W vary between subjects
  published: 'Fig. 13-16: P and ROM with small variation, S and W vary; minimum W 13 J'
robot: elbow
mode: active_assist
controller:
  name: free_regressor
  gains: {imp_inertia: [1.0], imp_damping: [4.0], imp_stiffness: [1.0], feedback_gain: [100.0]}
trajectory:
  exercise: elbow_flexion_14s
patient:
  profile: healthy        # ten healthy subjects
  subjects: 10
  seed: 100
# Seed 000 has no assist-as-needed switching: a 1 rad epsilon keeps the supervisor's safety
# checks but not its seed 002 deviation check (the impedance controller does the assisting).
supervisor: {epsilon: 1.0}
trials:
  duration: 14.0
  repetitions: 5
expect:
  - check: cv(motor_function_index.elbow) < 0.05
    why: P is consistent across subjects and trials (Fig. 13)
  - check: cv(rom_max.elbow) < 0.05
    why: the maximum ROM is consistent (Fig. 14)
  - check: mean(motor_function_index.elbow) > 0.9
    why: healthy subjects reach a high motor function index
  - check: cv(strength_index.load_cell) > cv(motor_function_index.elbow)
    why: the strength index varies more than P (Fig. 15)
  - check: cv(work_index.load_cell) > cv(rom_max.elbow)
    why: the work index varies more than ROM (Fig. 16)
short:
  patient.subjects: 3
  trials.repetitions: 1
  trajectory.params.completion_time: 6.0
  trials.duration: 6.0
