id: finger-game
title: Note game with success-rate gain adaptation for 50 / 75 / 99 % targets
seed:
  document: '003'
  section: '2.3.4'
  shows: the success rate converges to alpha / (alpha + 1) for alpha = 1, 3, 99
  published: 'impaired subjects: 47.7 +/- 9.6 %, 73.8 +/- 7.1 %, 97.6 +/- 1.9 %'
robot: finger
mode: active_assist
controller:
  name: success_rate_pd
  gains: {alpha: 3.0}
trajectory:
  exercise: finger_song    # the 104-note song, 160 s; 15 % of the notes blocked
patient:
  profile: moderate
  subjects: 1
  seed: 300
trials:
  duration: 160.0
  settle: 2.0
  conditions:
    - {name: target-50, vars: {alpha: 1}, set: {controller.gains.alpha: 1.0}}
    - {name: target-75, vars: {alpha: 3}, set: {controller.gains.alpha: 3.0}}
    - {name: target-99, vars: {alpha: 99}, set: {controller.gains.alpha: 99.0}}
expect:
  - check: success_rate within 0.15 of alpha / (alpha + 1)
    for_each: alpha
    why: the gain adaptation drives the success rate to alpha/(alpha+1)
  - check: success_rate[alpha=99] > success_rate[alpha=1]
    why: a higher target success rate is reached with more assistance
short:
  trials.conditions:
    - {name: target-50, vars: {alpha: 1}, set: {controller.gains.alpha: 1.0}}
    - {name: target-99, vars: {alpha: 99}, set: {controller.gains.alpha: 99.0}}
  trials.duration: 45.0
