# Seed 003 ch. 5 (section 5.2.3) impaired arm: the unimpaired model of arm_healthy multiplied
# by a weight that varies gradually from 0.1 (centre) to 1 (edge) over a region of the
# workspace, plus zero-mean band-limited Gaussian noise of variance 0.001 N*m^2 on the joint
# torques. The region is in task space: hand position in metres, x to the right, y forward,
# origin at the shoulder (the simulator passes task_map = forward kinematics). The seed's
# figure 5.1 shows such a region but gives no coordinates, so the placement is ours: centred
# just in front of home (0.35 m in front of the shoulder), 0.2 m in radius, it weakens the
# start of every reach and the front targets, and leaves the far back-left ones unimpaired.
# Measured without assistance (offline, 8 targets): hand RMS error 22 mm against 0.15 mm for
# arm_healthy, the "clearly visible" impairment of the seed's figure 5.2. A first placement
# around one front-right target (centre (0.1, 0.45), radius 0.15) gave 3.9 mm, and there a
# position-only force field (the non-inertial comparison) could stand in for the missing
# inertia force: an out-and-back reach on one ray needs the same force at each position.
base: arm_healthy
description: Seed 003 ch. 5 arm impaired over a region of the workspace
impairment_space: task
impairment_centre: [0.0, 0.38]  # m
impairment_radius: 0.2          # m
impairment_min_weight: 0.1      # seed 003: weight from 0.1 to 1
impairment_taper: 1.0           # weight rises gradually over the whole radius
noise_variance: 0.001           # (N*m)^2, seed 003 section 5.2.3
noise_bandwidth: 10.0           # Hz (the seed does not give the band)
