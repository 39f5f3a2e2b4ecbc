# A population of unretted fibres: the measured diameter spread of Table 1
# (0.34 +- 0.071 mm, normal, truncated at 0.15 mm), the calibrated bond modulus,
# and per-bond Weibull strength scatter. The Weibull modulus and scale are
# illustrative inputs, not fitted to Table 1 (see the README).
name: population_unretted
seed: 1
fibre:  {length: 25 mm, density: 1480 kg/m^3,
         diameter: {distribution: normal, mean: 0.34 mm, sd: 0.071 mm, min: 0.15 mm}}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.02e10 Pa, stiffness_ratio: 1.0, tensile_strength: 1000 MPa,
         shear_strength: 1000 MPa, radius_multiplier: 1.0, weibull_modulus: 3.0}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
