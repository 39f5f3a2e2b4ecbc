# Unretted hemp fibre, Sadek et al. (2014) Tables 1 and 2.
name: calibrate_unretted
description: Calibrate the bond modulus of the unretted fibre against Table 1 (paper section 3.2.2)
# The bond modulus below is only the starting guess of the solve mode.
fibre:  {length: 25 mm, diameter: 0.34 mm, density: 1480 kg/m^3, direction: [1, 0, 0]}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.0e10 Pa, stiffness_ratio: 1.0, tensile_strength: 358 MPa,
         shear_strength: 358 MPa, radius_multiplier: 1.0}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
solver: {damping: 0.7, timestep_safety: 0.8}
calibrate:
  parameter: bond.modulus
  measured: {max_stress: 358 MPa, elongation: 0.88 mm}   # Table 1 means
  grid: [9.0e9 Pa, 9.5e9 Pa, 1.02e10 Pa, 1.05e10 Pa, 1.10e10 Pa]   # Table 3 candidates; --solve ignores them
  tolerance_percent: 0.1
