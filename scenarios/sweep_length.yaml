# Sadek et al. (2014) Figure 8a: elongation against fibre length, unretted
# parameters, E_bar = 1.02e10 Pa, D = 0.30 mm, 2 mm/min.
name: sweep_length
description: Elongation against fibre length (Figure 8a)
fibre:  {length: 25 mm, diameter: 0.30 mm, density: 1480 kg/m^3}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
sweep:
  vary: {fibre.length: [20 mm, 25 mm, 30 mm, 35 mm, 40 mm]}
  outputs: [elongation_mm, strain_percent, max_force_N]
