id: lowerlimb-disturbance
title: Ankle under a ramp-hold-ramp disturbance torque with controllers A / B / C
seed:
  document: '004'
  section: '4.4'
  shows: the steady error at 10 N*m is close to each controller's e_max and A > B > C
  published: 'Fig. 5: errors at 10 N*m close to 0.07 / 0.05 / 0.03 rad (A / B / C)'
robot: lowerlimb
mode: passive
controller:
  name: exp_impedance
  gains: {kd: [5.0, 4.0, 2.0], effort_limit: [50.0, 20.0, 10.0]}
  # Table 6 / 7 by the gain selection procedure (eqs. 5-8): controller B by default.
  design: {exp_gains: {slope: [100.0, 100.0, 100.0], max_error: [0.05, 0.05, 0.05],
                       max_torque: [50.0, 20.0, 10.0]}}
trajectory:
  exercise: lowerlimb_posture
patient:
  profile: relaxed          # no subject in the exoskeleton
  subjects: 1
  seed: 0
sim:
  # Disturbance: ramp 2-3 s, 10 N*m held 3-7 s (seed: 1 s; longer so that the whole of
  # trajectory segment 2, 4-6 s, lies in the steady part), ramp down 7-8 s.
  # Where the relaxed leg rests with zero torque (the graph idles transparent before the
  # session starts); the exercise then moves to the posture and holds it.
  initial_position: [0.0, 1.607, 0.785]
  disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 10.0, start: 2.0, ramp: 1.0,
                  hold: 4.0}]
trials:
  duration: 10.0
  settle: 0.0
  conditions:
    -
      name: A-10
      vars: {ctrl: A, design_error: 0.07, max: 10}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
    - name: B-10
      vars: {ctrl: B, design_error: 0.05, max: 10}
    -
      name: C-10
      vars: {ctrl: C, design_error: 0.03, max: 10}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
    - name: A-1
      vars: {ctrl: A, design_error: 0.07, max: 1}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 1.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: A-4
      vars: {ctrl: A, design_error: 0.07, max: 4}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 4.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: A-7
      vars: {ctrl: A, design_error: 0.07, max: 7}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 7.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: B-1
      vars: {ctrl: B, design_error: 0.05, max: 1}
      set:
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 1.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: B-4
      vars: {ctrl: B, design_error: 0.05, max: 4}
      set:
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 4.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: B-7
      vars: {ctrl: B, design_error: 0.05, max: 7}
      set:
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 7.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: C-1
      vars: {ctrl: C, design_error: 0.03, max: 1}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 1.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: C-4
      vars: {ctrl: C, design_error: 0.03, max: 4}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 4.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
    - name: C-7
      vars: {ctrl: C, design_error: 0.03, max: 7}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 7.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
expect:
  - check: segment2.error_rms.ankle[max=10] within 30% of design_error
    for_each: ctrl
    why: at 10 N*m the ankle error approaches the design e_max of each controller
  - check: segment2.error_rms.ankle[ctrl=A, max=10] > segment2.error_rms.ankle[ctrl=B, max=10] > segment2.error_rms.ankle[ctrl=C, max=10]
    why: controller A allows the largest error, C the smallest
  - check: segment2.error_rms.ankle[ctrl=B, max=10] > segment2.error_rms.ankle[ctrl=B, max=1]
    why: a larger disturbance torque gives a larger error
short:
  trials.conditions:
    - name: A-10
      vars: {ctrl: A, design_error: 0.07, max: 10}
      set:
        controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07],
                                      max_torque: [50.0, 20.0, 10.0]}
    - name: B-10
      vars: {ctrl: B, design_error: 0.05, max: 10}
    - name: C-10
      vars: {ctrl: C, design_error: 0.03, max: 10}
      set:
        controller.design.exp_gains: {slope: [300.0, 300.0, 300.0],
                                      max_error: [0.03, 0.03, 0.03],
                                      max_torque: [50.0, 20.0, 10.0]}
    - name: B-1
      vars: {ctrl: B, design_error: 0.05, max: 1}
      set:
        sim.disturbance: [{type: ramp_hold_ramp, joint: ankle, max: 1.0, start: 2.0,
                            ramp: 1.0, hold: 4.0}]
