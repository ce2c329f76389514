# Direction-specific weakness in flexion only (the viscous field opposing flexion of seed 003
# ch. 3, Table 3.1, as a property of the person): the motor output while flexing and the
# flexor strength are a quarter of the extension side. No impaired region, so the lag is
# due to direction alone.
base: mild
description: Weak in flexion, normal extension
flexion_gain: 0.25
extension_gain: 1.0
impairment_centre: []
impairment_min_weight: 1.0
