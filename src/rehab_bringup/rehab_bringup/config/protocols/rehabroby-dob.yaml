id: rehabroby-dob
title: Robust position control of the elbow with and without the Kalman disturbance estimator
seed:
  document: '002'
  section: '4.2'
  shows: with a 2 Hz disturbance the tracking error is large without and < 1 deg with the LKF
  published: 'Fig. 4.2-4.3: about 14 deg without the estimator, under 1 deg with it'
robot: rehabroby
mode: passive
controller:
  name: admittance_dob
  # Table 4.1 model of all six axes; k_p, k_d by pole placement (xi = 1/sqrt 2, T = 0.4 s).
  gains:
    inertia: [17.0, 10.0, 48.0, 2.0, 30.0, 1.0]
    viscous: [0.0139, 0.0379, 0.0029, 0.0139, 0.0014, 0.0011]
    torque_constant: [3.96, 2.77, 16.0664, 1.98, 16.7120, 2.59]
    adm_inertia: [2.0, 2.0, 2.0, 4.0, 4.0, 4.0]
    adm_damping: [120.0, 120.0, 120.0, 3.0, 3.0, 3.0]
    adm_stiffness: [0.0]
    use_admittance: false
    use_estimator: true
  design: {pole_placement: {zeta: 0.7071067811865476, time_constant: 0.4}}
trajectory:
  exercise: rehabroby_elbow_90
patient:
  profile: relaxed
  subjects: 1
  seed: 0
sim:
  # 0.75 A at 2 Hz on the elbow's current reference = 0.75 x K_tr (1.98 N*m/A) of torque.
  disturbance: [{type: sinusoid, joint: elbow, amplitude: 1.485, frequency: 2.0}]
trials:
  duration: 10.0
  settle: 1.0
  conditions:
    - name: without-estimator
      vars: {dob: 0}
      set: {controller.gains.use_estimator: false}
    - name: with-estimator
      vars: {dob: 1}
      set: {controller.gains.use_estimator: true}
expect:
  - check: position_error_max_deg.elbow[dob=1] < 1.0
    why: with the estimator the elbow error stays under 1 deg (Fig. 4.3)
  - check: position_error_rms_deg.elbow[dob=0] > 3 * position_error_rms_deg.elbow[dob=1]
    why: without the estimator the disturbance shows in the error (Fig. 4.2)
short:
  trajectory.params.duration: 5.0
  trials.duration: 5.0
