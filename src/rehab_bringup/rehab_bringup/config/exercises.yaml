# Named exercises (trajectory presets) that protocols reference with
# `trajectory: {exercise: <name>, params: {...overrides}}`. `kind` selects the
# trajectory_node generator; `params` are its parameters (SI units: s, rad, m).
elbow_flexion_20s:
  description: seed 000 sec. 3.2-3.3 rehabilitation trajectory, 120 deg in 20 s (erratum E1)
  kind: sinusoid
  params: {amplitude: [2.09], completion_time: 20.0}
elbow_flexion_14s:
  description: seed 000 sec. 4.2 rehabilitation trajectory, 120 deg in 14 s
  kind: sinusoid
  params: {amplitude: [2.09], completion_time: 14.0}
rehabroby_elbow_90:
  description: seed 002 Task 1 / sec. 4.2, elbow theta4 0 -> 90 deg flexion by minimum jerk
  kind: min_jerk
  params: {end: [0.0, 0.0, 0.0, -1.5708, 0.0, 0.0], duration: 10.0}
finger_random_targets:
  description: seed 003 ch. 3, min-jerk moves between pseudo-random points at 1.5 Hz
  kind: random_targets
  params: {low: [0.01, 0.01], high: [0.10, 0.10], rate: 1.5, count: 60, seed: 3}
finger_song:
  description: seed 003 ch. 2, the 104-note song (rehab_control config/songs/default.yaml)
  kind: notes
  params: {}
arm_centre_out:
  description: seed 003 ch. 5, 8 targets at 0.15 m around a home 0.35 m in front, 1 s reaches
  kind: centre_out
  params: {home: [0.0, 0.35], radius: 0.15, n_targets: 8, reach_time: 1.0, seed: 5}
lowerlimb_posture:
  description: >-
    seed 004 sec. 4.4-4.5, the fixed posture (hip, knee, ankle) = (0.703, 0.097, 0.0) rad:
    a 2 s minimum-jerk move from where the leg rests (segment 0), then held in four 2 s
    segments (1-4), 10 s in all
  kind: point_to_point
  params: {points: [[0.703, 0.097, 0.0], [0.703, 0.097, 0.0], [0.703, 0.097, 0.0],
                    [0.703, 0.097, 0.0], [0.703, 0.097, 0.0]], move_time: 2.0}
