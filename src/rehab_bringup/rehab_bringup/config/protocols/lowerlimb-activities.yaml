id: lowerlimb-activities
title: Taught-path training, seated marching / knee / ankle / cycling x low / medium / high
seed:
  document: '004'
  section: '5'
  shows: the tracking error falls from low to high assistance while the assistive torque rises
  published: 'Tables 8-9: RMS error low > medium > high, RMS torque low < high, 8 cycles each'
robot: lowerlimb
mode: active_assist
controller:
  name: exp_impedance
  gains: {kd: [5.0, 4.0, 2.0], effort_limit: [50.0, 20.0, 10.0]}
  design: {exp_gains: {slope: [100.0, 100.0, 100.0], max_error: [0.05, 0.05, 0.05],
                       max_torque: [50.0, 20.0, 10.0]}}
trajectory:
  # Seated marching (hip): 0.1 -> 0.6 rad and back at constant speed, 1 s pauses at the
  # ends: 2 x 0.5 / 0.1342 + 2 = 9.45 s per cycle (seed 004 sec. 5).
  kind: waypoints
  params: {points: [[0.1, 0.3, 0.0], [0.6, 0.3, 0.0]], speed: 0.1342, waypoint_mode: back_and_forth,
           end_pause: 1.0, cycles: 8.0}
patient:
  profile: moderate         # a weak leg that needs assistance
  subjects: 1
  seed: 600
sim:
  # Where the leg rests with zero torque (the graph idles transparent before the start);
  # the trajectory node approaches the first way-point from there by a 2 s minimum-jerk
  # lead-in (trajectory segment 0, left out of the cycle statistics), then runs the path.
  initial_position: [0.0, 1.607, 0.785]
metrics: {torque_source: assistance}
trials:
  duration: 78.0          # 2 s lead-in + 8 x 9.45 s + margin
  settle: 1.0
  conditions:
    - {name: marching-low, vars: {activity: marching, level: 1},
       set: {controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: marching-medium, vars: {activity: marching, level: 2}}
    - {name: marching-high, vars: {activity: marching, level: 3},
       set: {controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Ankle: -0.2 -> 0.5 rad, 2 x 0.7 / 0.339 + 2 = 6.13 s per cycle.
    - {name: ankle-low, vars: {activity: ankle, level: 1},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 51.5,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-medium, vars: {activity: ankle, level: 2},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 51.5}}
    - {name: ankle-high, vars: {activity: ankle, level: 3},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 51.5,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Knee: 0.1 -> 1.5 rad, 2 x 1.4 / 0.1248 + 2 = 24.43 s per cycle.
    - {name: knee-low, vars: {activity: knee, level: 1},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 198.0,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: knee-medium, vars: {activity: knee, level: 2},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 198.0}}
    - {name: knee-high, vars: {activity: knee, level: 3},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 198.0,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Cycling (hip + knee, closed cycle, no end pause): 11.45 s per cycle.
    - {name: cycling-low, vars: {activity: cycling, level: 1},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 94.0,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: cycling-medium, vars: {activity: cycling, level: 2},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 94.0}}
    - {name: cycling-high, vars: {activity: cycling, level: 3},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 94.0,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
expect:
  # Seed 004 Tables 8-9: e_rms between the reference and the mean of the 8 cycles, and the
  # RMS assistance torque per cycle (the approach and the tail are not cycles).
  - check: cycle_rms_ref_vs_mean.hip[activity=marching, level=1] > cycle_rms_ref_vs_mean.hip[activity=marching, level=2] > cycle_rms_ref_vs_mean.hip[activity=marching, level=3]
    why: more assistance, less error (marching, hip; Table 8)
  - check: cycle_rms_ref_vs_mean.ankle[activity=ankle, level=1] > cycle_rms_ref_vs_mean.ankle[activity=ankle, level=3]
    why: more assistance, less error (ankle training)
  - check: cycle_torque_rms.hip[activity=marching, level=1] < cycle_torque_rms.hip[activity=marching, level=3]
    why: the high-assistance controller supplies more torque (Table 8)
short:
  trajectory.params.cycles: 2.0     # the cycle statistics need two cycles
  trials.duration: 21.5
  trials.conditions:
    - {name: marching-low, vars: {activity: marching, level: 1},
       set: {controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: marching-medium, vars: {activity: marching, level: 2}}
    - {name: marching-high, vars: {activity: marching, level: 3},
       set: {controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-low, vars: {activity: ankle, level: 1},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 14.8,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-high, vars: {activity: ankle, level: 3},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 14.8,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
