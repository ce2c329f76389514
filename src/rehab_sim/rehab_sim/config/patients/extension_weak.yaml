# Direction-specific weakness in extension only, the typical pattern of the stroke-impaired
# hand (seed 003 ch. 3: extension deficit from weak extensor activation or co-activation,
# not from passive stiffness).
base: mild
description: Weak in extension, normal flexion
flexion_gain: 1.0
extension_gain: 0.25
impairment_centre: []
impairment_min_weight: 1.0
