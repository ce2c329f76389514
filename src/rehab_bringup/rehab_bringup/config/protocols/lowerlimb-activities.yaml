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
  # the first way-point is then reached through the controller.
  initial_position: [0.0, 1.607, 0.785]
metrics: {torque_source: assistance}
trials:
  duration: 75.6
  settle: 1.0
  conditions:
    - {name: marching-low, vars: {activity: marching, level: 1},
       set: {controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: marching-medium, vars: {activity: marching, level: 2}}
    - {name: marching-high, vars: {activity: marching, level: 3},
       set: {controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Ankle: -0.2 -> 0.5 rad, 2 x 0.7 / 0.339 + 2 = 6.13 s per cycle.
    - {name: ankle-low, vars: {activity: ankle, level: 1},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 49.0,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-medium, vars: {activity: ankle, level: 2},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 49.0}}
    - {name: ankle-high, vars: {activity: ankle, level: 3},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 49.0,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Knee: 0.1 -> 1.5 rad, 2 x 1.4 / 0.1248 + 2 = 24.43 s per cycle.
    - {name: knee-low, vars: {activity: knee, level: 1},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 195.5,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: knee-medium, vars: {activity: knee, level: 2},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 195.5}}
    - {name: knee-high, vars: {activity: knee, level: 3},
       set: {trajectory.params.points: [[0.4, 0.1, 0.0], [0.4, 1.5, 0.0]], trajectory.params.speed: 0.1248, trials.duration: 195.5,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    # Cycling (hip + knee, closed cycle, no end pause): 11.45 s per cycle.
    - {name: cycling-low, vars: {activity: cycling, level: 1},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 92.0,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: cycling-medium, vars: {activity: cycling, level: 2},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 92.0}}
    - {name: cycling-high, vars: {activity: cycling, level: 3},
       set: {trajectory.params.points: [[0.2, 0.4, 0.0], [0.6, 0.6, 0.0], [0.5, 1.3, 0.0], [0.1, 1.0, 0.0]],
             trajectory.params.waypoint_mode: cycle, trajectory.params.end_pause: 0.0, trajectory.params.speed: 0.2, trials.duration: 92.0,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
expect:
  - check: position_error_rms.hip[activity=marching, level=1] > position_error_rms.hip[activity=marching, level=2] > position_error_rms.hip[activity=marching, level=3]
    why: more assistance, less error (marching, hip)
  - check: position_error_rms.ankle[activity=ankle, level=1] > position_error_rms.ankle[activity=ankle, level=3]
    why: more assistance, less error (ankle training)
  - check: assistance_rms.hip[activity=marching, level=1] < assistance_rms.hip[activity=marching, level=3]
    why: the high-assistance controller supplies more torque
short:
  trajectory.params.cycles: 1.0
  trials.duration: 9.45
  trials.conditions:
    - {name: marching-low, vars: {activity: marching, level: 1},
       set: {controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: marching-medium, vars: {activity: marching, level: 2}}
    - {name: marching-high, vars: {activity: marching, level: 3},
       set: {controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-low, vars: {activity: ankle, level: 1},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 6.13,
             controller.design.exp_gains: {slope: [30.0, 30.0, 30.0], max_error: [0.07, 0.07, 0.07], max_torque: [50.0, 20.0, 10.0]}}}
    - {name: ankle-high, vars: {activity: ankle, level: 3},
       set: {trajectory.params.points: [[0.4, 0.5, -0.2], [0.4, 0.5, 0.5]], trajectory.params.speed: 0.339, trials.duration: 6.13,
             controller.design.exp_gains: {slope: [300.0, 300.0, 300.0], max_error: [0.03, 0.03, 0.03], max_torque: [50.0, 20.0, 10.0]}}}
