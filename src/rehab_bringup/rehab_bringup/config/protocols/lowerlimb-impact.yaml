id: lowerlimb-impact
title: Impact at the foot while the exoskeleton holds a fixed posture, low / medium / high
seed:
  document: '004'
  section: '4.5'
  shows: the impact saturates the joints but the robot returns to the posture (0.703, 0.097, 0.0 rad)
  published: 'Fig. 6: torque limits reached within a short time, posture recovered in each mode'
robot: lowerlimb
mode: passive
controller:
  name: exp_impedance
  gains: {kd: [5.0, 4.0, 2.0], effort_limit: [50.0, 20.0, 10.0]}
  design: {exp_gains: {slope: [100.0, 100.0, 100.0], max_error: [0.05, 0.05, 0.05],
                       max_torque: [50.0, 20.0, 10.0]}}
trajectory:
  exercise: lowerlimb_posture
patient:
  profile: relaxed          # no subject in the exoskeleton
  subjects: 1
  seed: 0
sim:
  # Where the relaxed leg rests with zero torque (the graph idles transparent before the
  # session starts); the exercise then moves to the posture and holds it.
  initial_position: [0.0, 1.607, 0.785]
  # A short hard blow at the foot, as joint torques (N*m): the knee is driven into its
  # 20 N*m limit; short enough that no joint exceeds the supervisor's velocity limits
  # (1.1 x 3 / 4 / 5 rad/s), which would rightly e-stop the robot (a 30 N*m knee blow
  # reached 4.43 rad/s against the knee's 4.4 in one CI run: 25 N*m leaves a margin).
  disturbance:
    - {type: impulse, joint: hip, magnitude: 60.0, start: 6.0, duration: 0.02}
    - {type: impulse, joint: knee, magnitude: 25.0, start: 6.0, duration: 0.02}
trials:
  duration: 10.0
  settle: 0.0
  conditions:
    - name: low
      vars: {level: 1}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
    - name: medium
      vars: {level: 2}
    - name: high
      vars: {level: 3}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
expect:
  - check: effort_max.knee >= 0.95 * 20
    for_each: level
    why: the impact drives the knee to its 20 N*m torque limit
  - check: final_error.hip within 0.01 of segment1.error_rms.hip
    for_each: level
    why: the hip returns to the posture it held before the impact (segment 1, 2-4 s)
  - check: final_error.knee within 0.01 of segment1.error_rms.knee
    for_each: level
    why: the knee returns to the posture it held before the impact (segment 1, 2-4 s)
  - check: final_error.ankle within 0.01 of segment1.error_rms.ankle
    for_each: level
    why: the ankle returns to the posture it held before the impact (segment 1, 2-4 s)
short:
  trials.duration: 10.0
