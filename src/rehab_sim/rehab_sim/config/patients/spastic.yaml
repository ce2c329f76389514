# Marked spasticity: velocity-dependent resistance to stretch above a low threshold
# (Lance's definition), strongest in the flexors (resists fast extension), with raised
# tone; moderate weakness otherwise.
base: moderate
description: Spastic flexors (velocity-dependent resistance, raised tone)
tone_stiffness: 1.5
tone_damping: 0.1
spasticity_flexors: 4.0
spasticity_extensors: 1.5
spasticity_threshold: 0.3
