# A population of unretted fibres for the Table 1 fit (fibre calibrate --population): the
# measured diameters of Table 1 (0.34 +- 0.071 mm, normal, truncated at 0.15 mm), held;
# per-bond Weibull strengths with the size effect (the scale is a bond's of 0.34 mm, a bond of
# diameter d has (d / 0.34 mm)^(-3/m) of it: a fibre's strength goes with its volume); a
# lognormal bond modulus; and a share of two-strand bundles (each strand d / sqrt(2)), which
# fail gradually. The Weibull, modulus and bundle values are the fit's (README, Table 1 fit);
# the interface values are illustrative inputs, as in bundle_retted.yaml.
name: population_fit_unretted
seed: 1
fibre:  {length: 25 mm, density: 1480 kg/m^3,
         diameter: {distribution: normal, mean: 0.34 mm, sd: 0.071 mm, min: 0.15 mm}}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: {distribution: lognormal, mean: 1.7004e10 Pa, sd: 9.4075e9 Pa}, stiffness_ratio: 1.0,
         tensile_strength: 2049.4 MPa, shear_strength: 2049.4 MPa, radius_multiplier: 1.0,
         weibull_modulus: 2.6693, weibull_reference_diameter: 0.34 mm}
interface: {modulus: 2.0e9 Pa, tensile_strength: 40 MPa, shear_strength: 40 MPa, radius_multiplier: 0.5}
population: {bundle_fraction: 0.2, bundle_strands: 2}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
