# Unretted hemp fibre, Sadek et al. (2014) Table 2, bond modulus as calibrated (Table 3).
name: unretted
description: Unretted hemp fibre, 25 mm gauge, pulled at 2 mm/min until the first bond breaks
fibre:  {length: 25 mm, diameter: 0.34 mm, density: 1480 kg/m^3, direction: [1, 0, 0]}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
solver: {damping: 0.7, timestep_safety: 0.8}
