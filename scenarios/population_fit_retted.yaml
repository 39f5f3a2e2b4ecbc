# A population of retted fibres for the Table 1 fit (fibre calibrate --population): the
# measured diameters of Table 1 (0.30 +- 0.057 mm, normal, truncated at 0.15 mm), held;
# per-bond Weibull strengths with the size effect (the scale is a bond's of 0.30 mm, a bond of
# diameter d has (d / 0.30 mm)^(-3/m) of it: a fibre's strength goes with its volume); a
# lognormal bond modulus; and a share of two-strand bundles (each strand d / sqrt(2)), which
# fail gradually. The Weibull, modulus and bundle values are the fit's (README, Table 1 fit);
# the interface values are illustrative inputs, as in bundle_retted.yaml.
name: population_fit_retted
seed: 1
fibre:  {length: 25 mm, density: 1480 kg/m^3,
         diameter: {distribution: normal, mean: 0.30 mm, sd: 0.057 mm, min: 0.15 mm}}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: {distribution: lognormal, mean: 1.6624e10 Pa, sd: 9.7943e9 Pa}, stiffness_ratio: 1.0,
         tensile_strength: 2414.9 MPa, shear_strength: 2414.9 MPa, radius_multiplier: 1.0,
         weibull_modulus: 2.502, weibull_reference_diameter: 0.30 mm}
interface: {modulus: 2.0e9 Pa, tensile_strength: 40 MPa, shear_strength: 40 MPa, radius_multiplier: 0.5}
population: {bundle_fraction: 0.5, bundle_strands: 2}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: first_break}
