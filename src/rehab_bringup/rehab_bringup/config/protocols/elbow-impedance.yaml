id: elbow-impedance
title: Impedance settings without subject movement, low (Q = 1) vs high (Q = 4) impedance
seed:
  document: '000'
  section: '3.2'
  shows: Q = 4 needs more motor power than Q = 1 and keeps the joint closer to theta_d
  published: 'Fig. 7-8: both impedance trajectories followed; higher motor power at Q = 4'
robot: elbow
mode: passive
controller:
  name: free_regressor
  gains: {imp_inertia: [1.0], imp_damping: [4.0], imp_stiffness: [1.0], feedback_gain: [100.0]}
trajectory:
  exercise: elbow_flexion_20s
patient:
  profile: relaxed        # the subject does not move (seed 000 sec. 3.2)
  subjects: 1
  seed: 0
trials:
  duration: 20.0
  conditions:
    - name: Q1
      vars: {Q: 1}
      set: {controller.gains.imp_stiffness: [1.0]}
    - name: Q4
      vars: {Q: 4}
      set: {controller.gains.imp_stiffness: [4.0]}
expect:
  - check: effort_rms.elbow[Q=4] > effort_rms.elbow[Q=1]
    why: high impedance, high assistive motor power (Fig. 8)
  - check: position_error_rms.elbow[Q=4] < position_error_rms.elbow[Q=1]
    why: a stiffer impedance trajectory yields less to the arm's weight
  - check: rom_max.elbow[Q=4] > 0.75 * 2.09
    why: the joint follows the impedance trajectory up through most of the 2.09 rad ROM
short:
  trajectory.params.completion_time: 8.0
  trials.duration: 8.0
