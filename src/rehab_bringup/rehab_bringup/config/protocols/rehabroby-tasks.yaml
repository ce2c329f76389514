id: rehabroby-tasks
title: Task 1 (elbow 90 deg) and Task 2 (elbow 90 deg + shoulder 20 deg) in AAT and RAT
seed:
  document: '002'
  section: '4.1-4.2'
  shows: RAT gives larger errors and more assistances than AAT; Task 2 needs more assistance
  published: 'Tables 4.2-4.3 (9 healthy subjects): errors 0.2-0.8 deg, larger in RAT; more assistances in RAT and in Task 2'
robot: rehabroby
mode: active_assist
controller:
  name: admittance_dob
  gains:
    inertia: [17.0, 10.0, 48.0, 2.0, 30.0, 1.0]
    viscous: [0.0139, 0.0379, 0.0029, 0.0139, 0.0014, 0.0011]
    torque_constant: [3.96, 2.77, 16.0664, 1.98, 16.7120, 2.59]
    adm_inertia: [2.0, 2.0, 2.0, 4.0, 4.0, 4.0]      # shoulder M_d 2, elbow M_d 4
    adm_damping: [120.0, 120.0, 120.0, 3.0, 3.0, 3.0]  # shoulder B_d 120, elbow B_d 3
    adm_stiffness: [0.0]
  design: {pole_placement: {zeta: 0.7071067811865476, time_constant: 0.4}}
trajectory:
  kind: min_jerk
  params: {end: [0.0, 0.0, 0.0, -1.5708, 0.0, 0.0], duration: 30.0}
patient:
  profile: healthy        # 9 healthy subjects
  subjects: 9
  seed: 200
supervisor: {epsilon: 0.02618, check_period: 2.0}   # 1.5 deg, checked every 2 s
trials:
  duration: 30.0
  settle: 1.0
  conditions:
    - name: task1-AAT
      vars: {task: 1, rat: 0}
    - name: task1-RAT
      vars: {task: 1, rat: 1}
      set: {mode: resistive}
    - name: task2-AAT
      vars: {task: 2, rat: 0}
      set: {trajectory.params.end: [0.0, 0.349, 0.0, -1.5708, 0.0, 0.0]}
    - name: task2-RAT
      vars: {task: 2, rat: 1}
      set: {mode: resistive, trajectory.params.end: [0.0, 0.349, 0.0, -1.5708, 0.0, 0.0]}
expect:
  - check: position_error_rms_deg.elbow[rat=1] > position_error_rms_deg.elbow[rat=0]
    why: the resistance of RAT makes the subjects deviate more (Table 4.2)
  - check: assistance_count[rat=1] >= assistance_count[rat=0]
    why: RAT needs assistance more often (Table 4.3)
  - check: assistance_count[task=2] >= assistance_count[task=1]
    why: the two-joint Task 2 is harder (Table 4.3)
short:
  patient.subjects: 1
  trajectory.params.duration: 10.0
  trials.duration: 10.0
