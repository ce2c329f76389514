protocol: records-finger-aan
source: tests/records/data/records-finger-aan.yaml
short: false
command: .venv/bin/rehab-session tests/records/data/records-finger-aan.yaml --quiet --out /tmp/rr-real/out
  --records /tmp/rr-real/store.sqlite
options:
  realtime: false
  shape: nodes
  domain_id: 19
  namespace: ''
  subjects: null
  patient: null
configuration:
  id: records-finger-aan
  title: finger-aan experiment 2 in one short trial (records carry-over tests)
  seed:
    document: '003'
    section: 3.3.5
    shows: the direction-specific RBF model learns the flexion-only field
    published: 'Fig. 3.5: the flexion damping estimate rises in the field'
  robot: finger
  mode: active_assist
  controller:
    name: rbf_aan
    gains:
      kp:
      - 1.15
      kd:
      - 0.575
      gamma: 0.02
      sliding_gain:
      - 0.5
      n_rbf: 15
      rbf_width: 0.007
      model: direction
    design: {}
    modes: {}
    params: {}
  trajectory:
    description: seed 003 ch. 3, min-jerk moves between pseudo-random points at 1.5 Hz
    kind: random_targets
    params:
      low:
      - 0.01
      - 0.01
      high:
      - 0.1
      - 0.1
      rate: 1.5
      count: 6
      seed: 3
    exercise: finger_random_targets
  patient:
    profile: healthy
    subjects: 1
    seed: 400
    overrides: {}
  sim:
    disturbance:
    - type: viscous
      joint: index
      coefficient: 1.0
      direction: flexion
  trials:
    duration: 4.0
    conditions:
    - name: field
      vars:
        exp: 2
    repetitions: 1
    timeout_factor: 20.0
    settle: 0.5
  expect:
  - check: controller.b_alpha.0[exp=2] > controller.b_beta.0[exp=2]
    why: the flexion-half damping estimate learns the flexion-only field
  supervisor: {}
  metrics: {}
  recorder: {}
  constants: {}
trials:
- index: 0
  label: 000-field-healthy-s00-r0
  condition: field
  vars:
    exp: 2
  subject: healthy-s00
  patient_seed: 400
  repetition: 0
  patient_subject: -1
  population_seed: 400
  overrides: {}
graph:
- role: recorder
  package: rehab_metrics
  executable: recorder_node
  name: recorder
  parameters:
    use_sim_time: true
    output: /tmp/rr-real/out/20261217T035855Z-records-finger-aan/bag/000-field-healthy-s00-r0
    topics:
    - robot_state
    - target
    - effort_command
    - supervisor/state
    - controller/status
    - metrics
    - notes
    - note_result
    - disturbance
    - interaction_wrench
    - joint_states
    robot: finger
    protocol: records-finger-aan
    mode: active_assist
    subject_id: healthy-s00
    parameters: '{"condition": "field", "controller": "rbf_aan", "patient": "healthy", "patient_seed":
      400, "patient_subject": -1, "population_seed": 400, "repetition": 0, "session_id": "20261217T035855Z-records-finger-aan",
      "trial": 0, "vars": {"exp": 2}}'
- role: sim
  package: rehab_sim
  executable: sim_node
  name: sim
  parameters:
    use_sim_time: false
    robot: finger
    patient: healthy
    patient_seed: 400
    mode: lockstep
    lockstep_timeout: 2.0
    disturbance: '[{coefficient: 1.0, direction: flexion, joint: index, type: viscous}]'
- role: supervisor
  package: rehab_control
  executable: supervisor_node
  name: supervisor
  parameters:
    use_sim_time: true
    robot: finger
    mode: 1
    lockstep_stale_timeout: 5.0
    position_margin: 0.005
- role: trajectory
  package: rehab_control
  executable: trajectory_node
  name: trajectory
  parameters:
    use_sim_time: true
    robot: finger
    kind: random_targets
    trial: 0
    low:
    - 0.01
    - 0.01
    high:
    - 0.1
    - 0.1
    rate: 1.5
    count: 6
    seed: 3
- role: controller
  package: rehab_control
  executable: controller_node
  name: controller
  parameters:
    use_sim_time: true
    robot: finger
    controller: rbf_aan
    target_timeout: 1.0
    gains.kp:
    - 1.15
    gains.kd:
    - 0.575
    gains.gamma: 0.02
    gains.sliding_gain:
    - 0.5
    gains.n_rbf: 15
    gains.rbf_width: 0.007
    gains.model: direction
- role: metrics
  package: rehab_metrics
  executable: metrics_node
  name: metrics
  parameters:
    use_sim_time: true
    robot: finger
