# Healthy subject asked to relax and not follow the robot (seed 000 section 3.3, Fig. 10
# dashed line): no voluntary effort, no motor noise, no tremor; only the passive tone of
# relaxed muscle acts, so the limb stays near rest or hangs under gravity.
base: healthy
description: Healthy subject who relaxes and does not follow (seed 000 "does not follow")
voluntary: false
tremor_amplitude: 0.0
noise_variance: 0.0
