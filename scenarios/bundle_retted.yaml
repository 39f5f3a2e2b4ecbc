# A technical fibre of seven retted strands side by side, joined by interface
# bonds weaker than the strands; strands break at different places (Weibull
# scatter) and the force falls in steps, like Figure 4c (gradual failure).
# Interface values are illustrative inputs.
name: bundle_retted
seed: 7
fibre:  {length: 25 mm, diameter: 0.10 mm, density: 1480 kg/m^3, strands: 7}
ball:   {modulus: 1.25e7 Pa, stiffness_ratio: 1.0, friction: 1.0}
bond:   {modulus: 1.05e10 Pa, stiffness_ratio: 1.0, tensile_strength: 700 MPa,
         shear_strength: 700 MPa, radius_multiplier: 1.0, weibull_modulus: 4.0}
interface: {modulus: 2.0e9 Pa, tensile_strength: 40 MPa, shear_strength: 40 MPa, radius_multiplier: 0.5}
test:   {kind: tensile, pull_velocity: 2 mm/min, stop: load_drop, load_drop: 0.9}
