# The unretted fibre of Sadek et al. (2014) in a cyclic test: loaded to 0.2, 0.4 and 0.6 mm,
# unloaded to zero force after each, then pulled to the first break (about 0.87 mm).
name: cyclic_unretted
description: Unretted hemp fibre, 25 mm gauge, cycled at 2 mm/min to rising extensions, then to the first break
fibre:  {length: 25 mm, diameter: 0.34 mm, density: 1480 kg/m^3, direction: [1, 0, 0]}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: cyclic, pull_velocity: 2 mm/min, cycle_extensions: [0.2 mm, 0.4 mm, 0.6 mm]}
solver: {damping: 0.7, timestep_safety: 0.8}
